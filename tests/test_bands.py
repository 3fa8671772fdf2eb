"""Speed-matched kinematic deviation (gaitcli.bands) and the combined label (gaitcli.labels), issue #33."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from gaitcli.bands import (KinematicReference, deviation_from_json, deviation_to_json, feature_names, features,
                           limit_factor)
from gaitcli.labels import findings, label_of

P = 101


def _cohort(rng, n_subjects=6, cycles=5, slope=0.3, cadences=(100.0, 130.0), sd_subject=3.0):
    """Knee-like curves whose level rises by ``slope`` deg per step/min; one random offset per subject."""
    grid = np.linspace(0, 1, P)
    base = np.stack([20 * np.cos(2 * np.pi * grid), 30 + 30 * np.sin(2 * np.pi * grid)], axis=1)
    curves, starts, cad, leg, legs = [], [], [], [], []
    for s in range(n_subjects):
        offset = rng.normal(0, sd_subject, 2)
        for side in ("left", "right"):
            legs.append((f"S{s}", side))
            for _ in range(cycles):
                c = rng.uniform(*cadences)
                curves.append(base + offset + slope * (c - 115.0) + rng.normal(0, 0.5, (P, 2)))
                starts.append([0.0, 60.0, 80.0])
                cad.append(c)
                leg.append(len(legs) - 1)
    return np.array(curves), np.array(starts), np.array(cad), np.array(leg), legs, base


def test_features_against_hand_computation():
    rng = np.random.default_rng(0)
    curves = rng.normal(size=(3, P, 2))
    starts = np.array([[0.0, 60.0, 80.0], [0.0, 55.0, 75.0], [0.0, 62.0, 90.0]])
    got = features(curves, starts)
    grid = np.linspace(0, 100, P)
    for i in range(3):
        edges = [*starts[i], np.inf]
        want = []
        for j in range(2):
            want += [curves[i, (grid >= edges[k]) & (grid < edges[k + 1]), j].mean() for k in range(3)]
            want.append(curves[i, :, j].max() - curves[i, :, j].min())
        np.testing.assert_allclose(got[i], want, rtol=1e-12)
    assert feature_names(3) == ("hip phase 1", "hip phase 2", "hip phase 3", "hip excursion",
                                "knee phase 1", "knee phase 2", "knee phase 3", "knee excursion")


def test_matched_expectation_is_the_weighted_line_and_jackknife():
    """The expectation equals a brute-force weighted least-squares line; SE^2 = s^2 + jackknife variance
    (+ no within term for a leg with as many cycles as the training legs)."""
    rng = np.random.default_rng(1)
    curves, starts, cad, leg, legs, _ = _cohort(rng)
    ref = KinematicReference().fit(curves, starts, cad, leg, legs)
    F = features(curves, starts)
    w = np.array([1.0 / (2 * 5)] * len(cad))  # each subject 1: 2 legs x 5 cycles
    subj = np.array([legs[g][0] for g in leg])

    def line(rows):
        A = np.stack([np.ones(rows.sum()), cad[rows]], axis=1) * np.sqrt(w[rows])[:, None]
        coef = np.linalg.lstsq(A, F[rows] * np.sqrt(w[rows])[:, None], rcond=None)[0]
        return lambda c: coef[0] + coef[1] * c

    c_star = 112.0
    full = line(np.ones(len(cad), bool))
    band = ref.matched(np.full(5, c_star))
    np.testing.assert_allclose(band.feature_mean, full(c_star), rtol=1e-10)
    leg_mean = np.array([F[leg == g].mean(0) for g in range(len(legs))])
    leg_c = np.array([cad[leg == g].mean() for g in range(len(legs))])
    s2 = ((leg_mean - full(leg_c[:, None])) ** 2).sum(0) / (len(legs) - 1)
    preds = np.array([line(subj != s)(c_star) for s in sorted(set(subj))])
    var_jack = (6 - 1) / 6 * ((preds - preds.mean(0)) ** 2).sum(0)
    np.testing.assert_allclose(band.feature_se, np.sqrt(s2 + var_jack), rtol=1e-10)


def test_speed_alone_is_not_deviation_but_one_cohort_mean_is():
    """A healthy leg at the edge of the cohort's cadences: normal when matched, flagged by the plain template."""
    rng = np.random.default_rng(2)
    curves, starts, cad, leg, legs, base = _cohort(rng, n_subjects=8, cycles=20, slope=1.0, cadences=(100.0, 130.0),
                                                   sd_subject=1.0)
    matched = KinematicReference().fit(curves, starts, cad, leg, legs)
    plain = KinematicReference(speed_matched=False).fit(curves, starts, cad, leg, legs)
    fast = np.array([base + 1.0 * (130.0 - 115.0) + rng.normal(0, 0.5, (P, 2)) for _ in range(8)])
    st, c = np.tile([0.0, 60.0, 80.0], (8, 1)), np.full(8, 130.0)
    assert not matched.deviation(fast, st, c).flagged.any()
    assert plain.deviation(fast, st, c).flagged.any()


def test_known_deviation_is_flagged_with_its_size():
    rng = np.random.default_rng(3)
    curves, starts, cad, leg, legs, base = _cohort(rng, n_subjects=10)
    ref = KinematicReference().fit(curves, starts, cad, leg, legs)
    walk = np.array([base + rng.normal(0, 0.5, (P, 2)) for _ in range(6)])
    walk[:, :, 1] += 25.0  # knee flexed 25 deg more through the cycle
    kd = ref.deviation(walk, np.tile([0.0, 60.0, 80.0], (6, 1)), np.full(6, 115.0))
    names = dict(zip(kd.names, kd.deviation_deg))
    assert all(abs(names[f"knee phase {k}"] - 25.0) < 3.5 for k in (1, 2, 3))
    assert kd.flagged[[kd.names.index(f"knee phase {k}") for k in (1, 2, 3)]].all()
    assert not kd.flagged[[kd.names.index(n) for n in ("hip phase 1", "knee excursion")]].any()
    (first, *_) = findings(0.1, 1.0, [0.1, 0.1, 0.1], [1, 1, 1], [1, 2, 3], kd, ("stance", "early swing", "late swing"))
    assert first.text.startswith("knee flexion in ") and "deg above healthy at 115 steps/min" in first.text
    assert label_of(findings(0.1, 1.0, [0.1], [1.0], [1], kd))[0] == "abnormal"


def test_limit_factor_is_bonferroni_t():
    assert limit_factor(5, 8, 0.025) == pytest.approx(stats.t.ppf(1 - 0.025 / 16, 4))
    assert limit_factor(40, 8, 0.025) < limit_factor(5, 8, 0.025)


def test_false_alarm_rate_under_the_null_is_at_most_alpha():
    """Healthy legs drawn like the training legs: the share flagged is at most alpha (5 and 12 subjects)."""
    rng = np.random.default_rng(4)
    for n_subjects in (5, 12):
        flagged = 0
        trials = 80
        for t in range(trials):
            curves, starts, cad, leg, legs, base = _cohort(rng, n_subjects=n_subjects + 1, cycles=3)
            held = leg >= 2 * n_subjects  # the last subject's legs are the new healthy walker
            ref = KinematicReference().fit(curves[~held], starts[~held], cad[~held], leg[~held],
                                           legs[: 2 * n_subjects])
            m = leg == 2 * n_subjects
            flagged += ref.deviation(curves[m], starts[m], cad[m]).flagged.any()
        assert flagged / trials <= 0.025 + 2 * np.sqrt(0.025 * 0.975 / trials)


def test_json_round_trip_and_refusals():
    rng = np.random.default_rng(5)
    curves, starts, cad, leg, legs, base = _cohort(rng)
    ref = KinematicReference().fit(curves, starts, cad, leg, legs)
    kd = ref.deviation(curves[:5], starts[:5], cad[:5])
    back = deviation_from_json(deviation_to_json(kd))
    np.testing.assert_array_equal(back.z, kd.z)
    assert back.limit == kd.limit and back.names == kd.names
    np.testing.assert_allclose(back.band.mean, kd.band.mean, atol=5e-4)
    bad = deviation_to_json(kd) | {"limit": 1.0}
    with pytest.raises(ValueError, match="limit"):
        deviation_from_json(bad)
    bad = deviation_to_json(kd)
    bad["z"] = [v + 1 for v in bad["z"]]
    with pytest.raises(ValueError, match="z does not equal"):
        deviation_from_json(bad)


def test_state_round_trip():
    rng = np.random.default_rng(6)
    ref = KinematicReference().fit(*_cohort(rng)[:5])
    again = KinematicReference.from_state(*ref.to_state())
    a, b = ref.matched(np.full(3, 120.0)), again.matched(np.full(3, 120.0))
    np.testing.assert_array_equal(a.feature_mean, b.feature_mean)
    np.testing.assert_array_equal(a.sd, b.sd)


def test_each_cycle_is_matched_at_its_own_cadence_and_far_cadences_are_left_out():
    """A walk at two speeds is compared with the average of the expectations at both; a cycle far outside
    the reference's cadences is counted, not compared."""
    rng = np.random.default_rng(7)
    curves, starts, cad, leg, legs, base = _cohort(rng, n_subjects=8, slope=0.5, cadences=(95.0, 135.0))
    ref = KinematicReference().fit(curves, starts, cad, leg, legs)
    two = ref.matched(np.array([100.0, 100.0, 130.0, 130.0]))
    slow, fast = ref.matched(np.full(2, 100.0)), ref.matched(np.full(2, 130.0))
    np.testing.assert_allclose(two.feature_mean, 0.5 * (slow.feature_mean + fast.feature_mean), rtol=1e-12)
    walk = np.array([base + 0.5 * (c - 115.0) for c in (100.0, 130.0, 200.0)])
    kd = ref.deviation(walk, np.tile([0.0, 60.0, 80.0], (3, 1)), np.array([100.0, 130.0, 200.0]))
    assert (kd.n_cycles, kd.cycles_outside) == (2, 1)
    assert not kd.flagged.any()
    lo, hi = ref.cadence_range
    assert lo == pytest.approx(cad.min() * 0.95) and hi == pytest.approx(cad.max() * 1.05)
    assert ref.deviation(walk[2:], np.tile([0.0, 60.0, 80.0], (1, 1)), np.array([200.0])) is None
