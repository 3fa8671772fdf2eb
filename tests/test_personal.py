"""Issue #22: the personal healthy reference (gaitcli.personal), its score-row block, report section and command.

The integrator is checked against an independent ODE solution (scipy's
solve_ivp at tight tolerance) and against the simulator's ground truth; one
tiny model (3 subjects x 2 cadences x 6 cycles, 10 / 20 RBFs) is trained for
the module, as in tests/test_pipeline.py.
"""

from __future__ import annotations

import json
import re

import lxml.html
import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from gaitcli.apd import cohort_policy_difference
from gaitcli.cli import app
from gaitcli.dataset import InputFile
from gaitcli.kinematics import flexion_from_state
from gaitcli.model import ReferenceModel
from gaitcli.personal import PersonalReference, personal_trajectory, template_rms
from gaitcli.samples import Samples, collect_samples
from gaitcli.scoring import SubjectScore, score_legs
from gaitcli.sim_patterns import parse_pattern
from gaitcli.simulate import TABLE_II_A, LinearPolicy, simulate_dataset

runner = CliRunner()
RATE = 120.0


# --------------------------------------------------------------------------- the integrator


def _linear(gain, target):
    G, t = np.asarray(gain, float), np.asarray(target, float)
    return lambda X: G * (t - X)


def _synthetic(policy, rows, n_cycles=2, per_phase=(40, 30)):
    """Samples of x' = a_k b(t) + N_k policy(x), b(t) = cos(3 t), solved by solve_ivp phase by phase."""
    X, phase, cycle = [], [], []
    x = np.array([-1.4, -0.3])
    t0 = 0.0
    for c in range(n_cycles):
        for k, n in enumerate(per_phase, start=1):
            a = rows[k] / np.linalg.norm(rows[k])
            N = np.eye(2) - np.outer(a, a)
            t = t0 + np.arange(n) / RATE
            sol = solve_ivp(lambda tt, y: a * np.cos(3 * tt) + N @ policy(y[None])[0], (t[0], t[-1] + 1 / RATE),
                            x, t_eval=np.append(t, t[-1] + 1 / RATE), rtol=1e-11, atol=1e-12, method="DOP853")
            X.append(sol.y.T[:-1])
            x = sol.y.T[-1]
            t0 = t[-1] + 1 / RATE
            phase.append(np.full(n, k))
            cycle.append(np.full(n, c))
    X = np.concatenate(X)
    n = X.shape[0]
    return Samples(X, np.zeros_like(X), np.zeros(n, int), np.full(n, "left"), np.concatenate(phase),
                   np.concatenate(cycle), ("S",))


ROWS = {1: np.array([-0.6, 0.8]), 2: np.array([0.1, 0.99])}
PATIENT = _linear((2.5, 8.0), (-1.57, -0.44))
HEALTHY = _linear((2.5, 4.0), (-1.57, -0.44))


def test_own_policy_reproduces_the_motion_and_the_task_part_is_kept_exactly():
    s = _synthetic(PATIENT, ROWS)
    own = personal_trajectory(s, ROWS, PATIENT, 1 / RATE)
    assert np.abs(own - s.X).max() < 2e-5  # rad (0.001 deg): the task is held at its step mean, O(dt^2)
    healthy = personal_trajectory(s, ROWS, HEALTHY, 1 / RATE)
    assert np.abs(healthy - s.X).max() > 1e-3  # the policy matters
    for k, a in ROWS.items():  # a_k . x of the personal trajectory is the patient's, exactly (a_k N_k = 0)
        m = s.phase == k
        a = a / np.linalg.norm(a)
        np.testing.assert_allclose((healthy[m] - s.X[m]) @ a, 0.0, atol=1e-12)


def test_personal_trajectory_matches_an_independent_ode_solution():
    """Restart at each phase start; then x' = a b(t) + N pi_ref(x) solved by DOP853 gives the same states."""
    s = _synthetic(PATIENT, ROWS)
    got = personal_trajectory(s, ROWS, HEALTHY, 1 / RATE)
    starts = np.flatnonzero(np.r_[True, (np.diff(s.phase) != 0) | (np.diff(s.cycle) != 0)])
    ends = np.r_[starts[1:], s.n]
    for lo, hi in zip(starts, ends):
        k = int(s.phase[lo])
        a = ROWS[k] / np.linalg.norm(ROWS[k])
        N = np.eye(2) - np.outer(a, a)
        t = lo / RATE + np.arange(hi - lo) / RATE  # the synthetic time of these frames
        sol = solve_ivp(lambda tt, y: a * np.cos(3 * tt) + N @ HEALTHY(y[None])[0], (t[0], t[-1]), s.X[lo],
                        t_eval=t, rtol=1e-11, atol=1e-12, method="DOP853")
        np.testing.assert_allclose(got[lo:hi], sol.y.T, atol=2e-5)
        assert np.array_equal(got[lo], s.X[lo])


def test_carrying_the_state_restarts_only_at_initial_contact():
    s = _synthetic(PATIENT, ROWS)
    carried = personal_trajectory(s, ROWS, HEALTHY, 1 / RATE, restart=False)
    restarted = personal_trajectory(s, ROWS, HEALTHY, 1 / RATE)
    cycle_starts = np.flatnonzero(np.r_[True, np.diff(s.cycle) != 0])
    phase2 = np.flatnonzero(np.r_[False, (np.diff(s.phase) == 1)])
    assert np.array_equal(carried[cycle_starts], s.X[cycle_starts])
    assert np.array_equal(restarted[phase2], s.X[phase2])
    assert np.abs(carried[phase2] - s.X[phase2]).min() > 1e-4
    first = slice(0, 40)  # phase 1 of cycle 0: both start from the same state with the same equation
    np.testing.assert_allclose(carried[first], restarted[first], atol=1e-14)


def test_template_rms_by_hand():
    curves = np.zeros((2, 5, 2))
    curves[0, :, 0] = [1, 1, 2, 2, 2]  # hip; the template is 0
    curves[1, :, 1] = [0, 0, 0, 4, 4]  # knee
    starts = np.array([[0.0, 50.0], [0.0, 75.0]])  # pct grid 0, 25, 50, 75, 100
    (h1, k1), (h2, k2) = template_rms(curves, starts, np.zeros((5, 2)))
    # cycle 0: phase 1 = points 0, 1; cycle 1: phase 1 = points 0, 1, 2
    assert h1 == pytest.approx(np.sqrt((1 + 1) / 5)) and k1 == 0.0
    assert h2 == pytest.approx(np.sqrt((4 * 3) / 5)) and k2 == pytest.approx(np.sqrt(32 / 5))


def _block(**kw):
    base = dict(phases=(1, 2, 3), rms_deg=((1.04, 0.3), (3.0, 18.26), (0.5, 0.2)),
                mean_diff_deg=((0.2, 0.1), (1.0, -17.96), (0.0, 0.0)),
                end_diff_deg=((-2.04, 0.0), (0.5, -25.06), (0.0, 0.3)),
                template_rms_deg=((2.0, 3.0), (4.0, 20.0), (1.0, 14.0)),
                curve_deg=np.zeros((101, 2)))
    return PersonalReference(**(base | kw))


def test_sentence_says_the_largest_difference_with_the_rounded_numbers():
    b = _block()
    assert b.sentence() == ("In phase 2 the knee is 18.0 deg less flexed on average than a healthy walker's would be "
                            "at this speed and step, and 25.1 deg less flexed at the end of the phase (18.3 deg RMS "
                            "difference).")
    back = PersonalReference.from_json(json.loads(json.dumps(b.to_json())))
    assert back.sentence() == b.sentence() and back.rms_deg[1] == (3.0, 18.3)
    out = _block(extrapolated=(2,))
    assert out.sentence().startswith("In phase 1 the hip") and "phase 2 left out: outside the postures" in out.sentence()
    assert PersonalReference.from_json(json.loads(json.dumps(out.to_json()))).extrapolated == (2,)
    assert "no difference is given in words" in _block(extrapolated=(1, 2, 3)).sentence()
    small = _block(rms_deg=((1.04, 0.3), (0.2, 0.1), (0.5, 0.2)))
    assert small.sentence() == ("In phase 1 the hip is as flexed on average but with a different shape than a "
                                "healthy walker's would be at this speed and step, and 2.0 deg less flexed at the end "
                                "of the phase (1.0 deg RMS difference).")
    assert _block(rms_deg=((0.4, 0.3),) * 3).sentence().startswith("In every phase hip and knee move within 1.0")
    tampered = b.to_json() | {"sentence": "In phase 2 the knee is fine."}
    with pytest.raises(ValueError, match="sentence"):
        PersonalReference.from_json(tampered)
    with pytest.raises(ValueError, match="rms_deg"):
        PersonalReference.from_json(b.to_json() | {"rms_deg": [[1, 2]]})


def test_a_phase_is_extrapolated_when_its_trajectory_leaves_the_policy_basis():
    from gaitcli.personal import _extrapolated
    from gaitcli.rbf import RBFBasis

    basis = RBFBasis(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.04)  # width 0.2
    Xp = np.array([[0.1, 0.1], [0.9, -0.15], [1.0, 0.25], [0.5, 0.0]])
    phase = np.array([1, 1, 2, 3])
    # distances in widths: 0.71, 0.90 (phase 1, within 1); 1.25 (phase 2, out); 2.5 (phase 3, out)
    assert _extrapolated(Xp, phase, (1, 2, 3), basis) == (2, 3)


# --------------------------------------------------------------------------- simulated subjects


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("personal")
    simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(85, 135), n_cycles=6, seed=2)
    path = root / "m.gaitref"
    res = runner.invoke(app, ["train", str(root / "ref"), "-o", str(path), "--side", "left", "--rbf-step1", "10",
                              "--rbf-step2", "20", "--jobs", "1"])
    assert res.exit_code == 0, res.output
    return root, path, ReferenceModel.load(path)


def _subject(root, model, name, cadence, pattern="healthy"):
    d = root / f"{pattern}_{cadence}"
    if not d.exists():
        simulate_dataset(d, subjects=["S6"], cadences=(cadence,), n_cycles=6, seed=7,
                         pattern=parse_pattern(pattern, 1.0))
    legs = [lc for f in sorted(d.rglob("*.mvnx")) for lc in model.pipeline.analyse_file(InputFile(f, "S6"), "left")]
    return d, legs


@pytest.fixture(scope="module")
def rows(trained):
    root, path, model = trained
    out = {}
    for key in (("healthy", 85), ("healthy", 135), ("stiff-knee", 120)):
        _, legs = _subject(root, model, "S6", key[1], key[0])
        (row,) = score_legs(model, legs, model_sha256="0" * 64)
        out[key] = (row, legs)
    return out


@pytest.mark.slow
def test_healthy_slow_subject_matches_their_personal_reference_better_than_the_template(rows):
    row = rows[("healthy", 85)][0]
    p = row.personal
    personal, template = np.asarray(p.rms_deg), np.asarray(p.template_rms_deg)
    assert personal.max() < 2.0  # deg, every phase and joint
    assert (np.linalg.norm(personal, axis=1) < np.linalg.norm(template, axis=1)).all()
    assert template[:, 1].max() > 10.0  # the cohort's average knee misses by far more at 85 spm


@pytest.mark.slow
def test_healthy_fast_subject_matches_their_personal_reference_better_than_the_template(rows):
    """At 135 spm too (the cohort constraint, not a 6-cycle Eq. (10) estimate, which missed phase 2 by 17-45 deg)."""
    p = rows[("healthy", 135)][0].personal
    personal, template = np.asarray(p.rms_deg), np.asarray(p.template_rms_deg)
    print("135 spm personal", personal.round(2).tolist(), "template", template.round(2).tolist())
    assert personal.max() < 2.0
    assert (np.linalg.norm(personal, axis=1) < np.linalg.norm(template, axis=1)).all()


@pytest.mark.slow
def test_stiff_knee_ground_truth_sign_and_where_the_learned_reference_differs(rows):
    """With the simulator's true constraints and healthy policy the personal reference says: in swing (phase 2)
    the stiff knee is less flexed and the hip more; the learned reference finds the largest difference there too."""
    row, legs = rows[("stiff-knee", 120)]
    s = collect_samples(legs)
    truth = personal_trajectory(s, {k + 1: TABLE_II_A[k] for k in range(3)}, LinearPolicy(), 1 / legs[0].leg.rate_hz)
    hip, knee = flexion_from_state(s.X)
    ht, kt = flexion_from_state(truth)
    d = np.column_stack([hip - ht, knee - kt])
    rms = np.array([np.sqrt((d[s.phase == k] ** 2).mean(axis=0)) for k in (1, 2, 3)])
    mean = np.array([d[s.phase == k].mean(axis=0) for k in (1, 2, 3)])
    assert np.unravel_index(rms.argmax(), rms.shape) == (1, 0) and rms[1, 1] == rms[:, 1].max()
    assert mean[1, 0] > 1.0 and mean[1, 1] < -0.5  # deg: hip more flexed, knee less flexed in swing
    last = np.r_[(np.diff(s.phase) != 0) | (np.diff(s.cycle) != 0), True]
    assert d[last & (s.phase == 2), 1].mean() < -2.0  # at the peak knee flexion of swing: less flexed
    own = personal_trajectory(s, {k + 1: TABLE_II_A[k] for k in range(3)}, LinearPolicy(gain=(2.5039, 8.0024)),
                              1 / legs[0].leg.rate_hz)
    assert np.abs(flexion_from_state(own)[1] - knee).max() < 0.05  # the patient's own policy reproduces them
    p = row.personal
    assert p.largest()[0] == 1  # phase 2 (the tiny model's sign there is not the truth's: docs/validation.md)


@pytest.mark.slow
def test_apd_and_label_do_not_change(rows, trained):
    _, _, model = trained
    row, legs = rows[("healthy", 85)]
    s = collect_samples(legs)
    interior = s.interior_samples()
    scored = interior.select(model.within_speeds(interior))  # the cycles at the reference's speeds (issue #18)
    assert row.cycles_outside_reference == interior.n_cycles() - scored.n_cycles()
    apd = cohort_policy_difference(scored, model.policy_.predict, model.constraint_, model.sigma2_ref_,
                                   model.smoothing_frames(s.rate_hz))
    assert model.smoothing_frames(s.rate_hz) == 12  # 0.1 s at 120 Hz
    assert row.apd == apd.value and row.apd_phase == apd.phase_values
    assert row.label == model.healthy_limit(scored).label(apd.value)
    line = row.to_json()
    old = {k: v for k, v in line.items() if k != "personal"}  # a row written before issue #22
    back = SubjectScore.from_json(json.loads(json.dumps(old)), file="t", line=1)
    assert back.personal is None and back.apd == row.apd and back.label == row.label
    again = SubjectScore.from_json(json.loads(json.dumps(line)), file="t", line=1)
    assert again.personal.to_json() == line["personal"]


@pytest.mark.slow
def test_report_shows_the_personal_curve_and_the_sentence_with_the_rows_numbers(rows, trained, tmp_path):
    root, path, model = trained
    data, _ = _subject(root, model, "S6", 120, "stiff-knee")
    scores = tmp_path / "s.jsonl"
    res = runner.invoke(app, ["score", str(path), str(data), "--format", "json", "-o", str(scores), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    (line,) = [json.loads(x) for x in scores.read_text().splitlines()]
    block = line["personal"]
    for fmt in ("html", "md"):
        out = tmp_path / f"r.{fmt}"
        res = runner.invoke(app, ["report", str(scores), "--model", str(path), "-o", str(out)])
        assert res.exit_code == 0, res.output
        text = out.read_text()
        assert block["sentence"].replace("'", "&#x27;" if fmt == "html" else "'") in text
    doc = lxml.html.fromstring((tmp_path / "r.html").read_bytes())
    (section,) = doc.xpath('//section[@data-section="personal"]')
    assert section.xpath('.//figure[@data-plot="personal"]/img')
    sentence = section.xpath('.//p[@data-field="personal_sentence"]')[0].text_content()
    assert sentence == block["sentence"]
    phase = int(re.search(r"In phase (\d+) the (hip|knee)", sentence).group(1))
    joint = 0 if "the hip" in sentence else 1
    numbers = [float(x) for x in re.findall(r"(\d+\.\d) deg", sentence)]
    i = block["phases"].index(phase)
    assert numbers == [abs(block["mean_diff_deg"][i][joint]), abs(block["end_diff_deg"][i][joint]),
                       block["rms_deg"][i][joint]]
    cells = {c.get("data-field"): c.text_content() for c in section.xpath(f".//tbody/tr[{i + 1}]/td")}
    assert float(cells[("hip", "knee")[joint] + "_rms"]) == block["rms_deg"][i][joint]


@pytest.mark.slow
def test_gait_personal_writes_the_trajectories(rows, trained, tmp_path):
    root, path, model = trained
    data, legs = _subject(root, model, "S6", 85)
    out = tmp_path / "traj.csv"
    res = runner.invoke(app, ["personal", str(path), str(data), "-o", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out)
    s = collect_samples(legs)
    assert len(df) == s.n and list(df.columns[:6]) == ["subject", "side", "file", "cycle", "frame", "phase"]
    hip, knee = flexion_from_state(s.X)
    np.testing.assert_allclose(df.knee_deg, knee, atol=1e-9)
    rms = np.sqrt(((df.hip_deg - df.personal_hip_deg)[df.phase == 1] ** 2).mean())
    assert rms == pytest.approx(rows[("healthy", 85)][0].personal.rms_deg[0][0], abs=0.051)
    lc = legs[0]
    first = lc.phased[0].cycle.frames.start
    assert df.frame.iloc[0] == first and np.rad2deg(lc.leg.x[first, 0]) + 90 == pytest.approx(df.hip_deg.iloc[0])
    res = runner.invoke(app, ["personal", str(path), str(tmp_path / "nothing.mvnx"), "-o", str(out)])
    assert res.exit_code in (1, 2) and "Traceback" not in res.output
