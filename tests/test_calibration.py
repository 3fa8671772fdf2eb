"""Prediction limit and cycle/speed-matched calibration (gaitcli.calibration, issue 18)."""

import numpy as np
import pytest
from scipy import stats

from gaitcli.calibration import CycleTable, false_alarm_interval, limit_factor, matched_reference, prediction_limit


@pytest.mark.parametrize("n, alpha", [(5, 0.05), (10, 0.05), (25, 0.10)])
def test_false_alarm_rate_on_lognormal_draws_is_nominal(n, alpha):
    # healthy APDs log-normal; each repetition: a limit from n reference values, one new healthy value
    rng = np.random.default_rng(n)
    reps = 4000
    hits = 0
    for _ in range(reps):
        ref = np.exp(rng.normal(-2.5, 0.7, n))
        lim = prediction_limit(ref, alpha=alpha)
        hits += np.exp(rng.normal(-2.5, 0.7)) > lim.threshold
    assert abs(hits / reps - alpha) <= 0.02


def test_mean_plus_two_sd_is_not_nominal_for_five_values():
    # the rule replaced: exp(mean + 2 SD) of 5 values has a false-alarm rate of P(t_4 > 2 / sqrt(1.2)) = 7.1 %
    assert stats.t.sf(2 / np.sqrt(1 + 1 / 5), 4) == pytest.approx(0.0713, abs=5e-4)
    assert limit_factor(5, 0.05) == pytest.approx(stats.t.ppf(0.95, 4) * np.sqrt(1.2))


def test_limit_formula_and_units():
    v = np.exp(np.array([-1.0, -0.5, 0.0, 0.5, 1.0]))
    lim = prediction_limit(v, alpha=0.05, n=3)  # 5 values from 3 subjects
    sd = np.std(np.log(v), ddof=1)
    assert lim.threshold == pytest.approx(np.exp(stats.t.ppf(0.95, 2) * sd * np.sqrt(1 + 1 / 3)))
    assert (lim.n, lim.n_values) == (3, 5)
    assert lim.label(lim.threshold * 1.01) == "abnormal" and lim.label(lim.threshold * 0.99) == "normal"
    with pytest.raises(ValueError):
        prediction_limit([0.1])
    with pytest.raises(ValueError):
        prediction_limit([0.1, 0.2], n=1)


def test_false_alarm_interval_brackets_nominal_and_narrows():
    lo5, hi5 = false_alarm_interval(5, 0.05)
    lo50, hi50 = false_alarm_interval(50, 0.05)
    assert lo5 < 0.05 < hi5 and lo50 < 0.05 < hi50
    assert hi50 - lo50 < 0.5 * (hi5 - lo5)
    # brute force: the actual rate of limits from 5 standard normal draws
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20000, 5))
    fa = stats.norm.sf(x.mean(1) + limit_factor(5, 0.05) * x.std(1, ddof=1))
    assert np.quantile(fa, 0.95) == pytest.approx(hi5, rel=0.05)


def _table():
    # group 0: cycles with durations 10, 10, 20, 20 samples (two speeds); group 1: 10, 10, 10, 10
    rows = []
    for g, durs in ((0, (10, 10, 20, 20)), (1, (10, 10, 10, 10))):
        for c, d in enumerate(durs):
            for k, share in ((1, 0.5), (2, 0.5)):
                n = int(d * share)
                rows.append((g, k, c, n, n * (1.0 + g + c) * k))  # mean term per sample (1 + g + c) k
    return CycleTable.from_array(np.array(rows, float))


def test_matched_reference_matches_the_scored_cycles_by_duration():
    tab = _table()
    w = {1: 0.5, 2: 0.5}
    # one speed, two 20-sample cycles: group 0 gives its cycles 2, 3; group 1 (only 10-sample cycles) 0, 1
    vals = matched_reference(tab, np.array([20, 20]), w)
    assert vals.size == 2  # one per group
    np.testing.assert_allclose(vals, [1.5 * np.mean([3, 4]), 1.5 * np.mean([2, 3])])
    # two speeds 10 + 20 samples: group 0 gives cycles 2 (20) and 0 (10), weighted by their samples
    vals = matched_reference(tab, np.array([10, 20]), w, sigma2=2.0)
    np.testing.assert_allclose(vals[0], 1.5 * np.average([1, 3], weights=[10, 20]) / 2.0)
    # more scored cycles than a group has: cycles are reused (each counted as often as matched)
    vals = matched_reference(tab, np.full(6, 10), w)
    np.testing.assert_allclose(vals[1], 1.5 * np.average([2, 3, 4, 5], weights=[2, 2, 1, 1]))


def test_cycle_table_round_trip():
    tab = _table()
    back = CycleTable.from_array(tab.to_array())
    np.testing.assert_array_equal(back.cycle, tab.cycle)
    np.testing.assert_array_equal(back.sq_sum, tab.sq_sum)


