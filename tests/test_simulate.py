"""Tests of the simulated walker (gaitcli.simulate) and the MVNX writer (gaitcli.io.mvnx_writer)."""

from __future__ import annotations

import gzip
import hashlib
import json

import numpy as np
import pytest
from lxml import etree

from gaitcli import simulate as sm
from gaitcli.io import mvnx_writer as mw

NS = "{http://www.xsens.com/mvn/mvnx}"


@pytest.fixture(scope="module")
def trials():
    """One short trial per policy and constraint type."""
    out = {}
    for policy in ("linear", "limit-cycle", "sinusoid"):
        out[(policy, "joint")] = sm.simulate_trial("S3", 119, n_cycles=4, policy=policy, seed=3)
        out[(policy, "end-effector")] = sm.simulate_trial(
            "S3", 119, n_cycles=4, policy=policy, constraints="end-effector", slope_deg=5.0, seed=3
        )
    return out


def _sides(trial):
    return (trial.left, trial.right)


def test_eq2_decomposition_exact(trials):
    """A u = b and u - A^+ b = N pi(x) on every frame (Eqs. 1-2)."""
    for trial in trials.values():
        for s in _sides(trial):
            A = s.A[:, 0, :]
            b = s.b[:, 0]
            assert np.abs(np.sum(A * s.u, axis=1) - b).max() < 1e-9
            AAt = np.sum(A * A, axis=1)
            u_ts = A * (b / AAt)[:, None]
            N_pi = s.pi - A * (np.sum(A * s.pi, axis=1) / AAt)[:, None]
            assert np.abs(s.u - u_ts - N_pi).max() < 1e-9
            assert np.abs(s.u_ns - N_pi).max() < 1e-9
            assert np.abs(s.u_ts + s.u_ns - s.u).max() < 1e-9


def test_policies_match_their_formulas():
    X = np.deg2rad([[-70.0, -5.0], [-100.0, -60.0]])
    lin = sm.LinearPolicy()
    assert np.allclose(lin(X), np.asarray(lin.gain) * (np.deg2rad(sm.COMFORT_DEG) - X))
    sin = sm.SinusoidPolicy()
    assert np.allclose(sin(X), np.asarray(sin.amplitude) * np.sin(np.deg2rad(sm.COMFORT_DEG) - X))
    lc = sm.LimitCyclePolicy()
    Z = X - np.deg2rad(lc.centre_deg)
    r, th = np.hypot(Z[:, 0], Z[:, 1]), np.arctan2(Z[:, 1], Z[:, 0])
    r_dot, v = r * (lc.rho - r**2), lc(X)
    # radial and angular rates of the polar form (Sec. 3.2.1)
    assert np.allclose(v[:, 0] * np.cos(th) + v[:, 1] * np.sin(th), r_dot)
    assert np.allclose((-v[:, 0] * np.sin(th) + v[:, 1] * np.cos(th)) / r, lc.theta_dot)


def test_constraint_rows(trials):
    joint = trials[("linear", "joint")].left
    for k in (1, 2, 3):
        assert np.array_equal(np.unique(joint.A[joint.phase == k, 0, :], axis=0), sm.TABLE_II_A[k - 1 : k])
    ee = trials[("linear", "end-effector")]
    s, L = ee.left, (ee.subject.upper_leg_m, ee.subject.lower_leg_m)
    st = s.phase == 1
    n = np.array([np.cos(np.deg2rad(5.0)), np.sin(np.deg2rad(5.0))])
    assert np.allclose(s.A[st, 0, :], np.einsum("i,nij->nj", n, sm.foot_jacobian(s.x[st], *L)), atol=1e-12)


def test_every_phase_ends_by_its_condition(trials):
    """Table II end condition holds at each boundary frame and not at the frame before."""
    for trial in trials.values():
        L = (trial.subject.upper_leg_m, trial.subject.lower_leg_m)
        for s in _sides(trial):
            r = sm.foot_position(s.x, *L)
            hs = s.heel_strike_frames
            assert len(hs) >= 3 and np.all(np.diff(s.phase[s.phase != 0].astype(int)) % 3 <= 1)
            for c in range(len(hs) - 1):
                h0, h1 = hs[c], hs[c + 1]
                p2 = s.phase2_frames[(s.phase2_frames > h0) & (s.phase2_frames < h1)]
                p3 = s.phase3_frames[(s.phase3_frames > h0) & (s.phase3_frames < h1)]
                assert len(p2) == 1 and len(p3) == 1 and h0 < p2[0] < p3[0] < h1
                r0 = r[h0]
                stance_end = lambda f: r[f, 0] < -0.8 * r0[0]  # noqa: E731
                assert stance_end(p2[0]) and not stance_end(p2[0] - 1)
                x2min = s.x[p3[0] - 1 : p3[0] + 1, 1]
                # x2 < x2^min first holds at p3: x2 is decreasing through the (per-cycle) threshold
                assert x2min[1] < x2min[0]
                swing_end = lambda f: r[f, 1] < s.ground_height_m  # noqa: E731
                assert swing_end(h1) and not swing_end(h1 - 1)
                assert np.all(s.phase[h0 : p2[0]] == 1) and np.all(s.phase[p2[0] : p3[0]] == 2)
                assert np.all(s.phase[p3[0] : h1] == 3)


def test_knee_threshold_is_the_maximum_flexion(trials):
    """Phase 3 extends the knee, so x2's minimum over a cycle sits at the phase-2/3 boundary."""
    s = trials[("linear", "joint")].left
    for f3 in s.phase3_frames:
        window = s.x[max(0, f3 - 3) : f3 + 4, 1]
        assert np.argmin(window) in (2, 3, 4)


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["linear", "sinusoid", "limit-cycle"])
def test_cycle_durations_track_cadence(policy):
    """Every recorded cycle lasts within 15 % of 120/cadence, without long/short alternation."""
    subjects = sm.subject_cohort(["S1", "S7"])
    omega = sm.calibrate_omega(subjects, sm.CADENCES_SPM, policy=policy)
    assert np.all(np.diff(omega, axis=1) > 0)  # faster cadence, larger speed gain
    for subject in subjects:
        medians = []
        for cadence in sm.CADENCES_SPM:
            trial = sm.simulate_trial(subject, cadence, n_cycles=20, policy=policy, seed=3)
            for d in (trial.left.cycle_durations_s, trial.right.cycle_durations_s):
                nominal = 120 / cadence
                assert np.all(np.abs(d / nominal - 1) < 0.15), (subject.label, cadence, d)
                assert abs(np.median(d) / nominal - 1) < 0.05
                assert 0.005 < np.std(d) / np.mean(d) < 0.05  # human stride-time CV is 2-3 %
                z = d - d.mean()
                assert np.sum(z[1:] * z[:-1]) / np.sum(z * z) > -0.6  # a period-2 orbit gives about -1
            medians.append(np.median(trial.left.cycle_durations_s))
        assert 0.82 < min(medians) and max(medians) < 1.35
        assert np.all(np.diff(medians) < 0)


def test_right_leg_is_half_a_cycle_later():
    trial = sm.simulate_trial("S1", 106, n_cycles=3, seed=2)
    assert trial.right_shift_frames == round(60 / 106 * 120)
    first = trial.right.heel_strike_frames[0]
    assert 0 < first < trial.left.heel_strike_frames[1]
    assert trial.right.cycle[first - 1] == -1 and trial.right.cycle[first] == 0
    assert trial.left.heel_strike_frames[0] == 0 and trial.left.heel_strike_frames[-1] == trial.n_frames - 1


def test_realistic_ranges(trials):
    for key, trial in trials.items():
        for s in _sides(trial):
            assert -25 < s.hip_flexion_deg.min() and s.hip_flexion_deg.max() < 42, key
            assert -10 < s.knee_flexion_deg.min() and s.knee_flexion_deg.max() < 75, key
    assert trials[("linear", "joint")].walking_speed_m_s > 0.3


def test_cohort_and_usage_errors():
    cohort = sm.subject_cohort()
    assert [s.label for s in cohort] == [f"S{i}" for i in range(1, 8)]
    assert (cohort[0].upper_leg_m, cohort[0].lower_leg_m) == (0.377, 0.389)
    with pytest.raises(sm.GaitUsageError):
        sm.subject_cohort(["S9"])
    with pytest.raises(sm.GaitUsageError):
        sm.simulate_trial("S1", 119, n_cycles=2, policy="bogus")
    with pytest.raises(sm.GaitUsageError):
        sm.simulate_trial("S1", 119, n_cycles=2, slope_deg=3.0)


def test_unwalkable_settings_raise_clearly():
    design = sm.WalkerDesign(phase_gain=(0.0, 0.0, 0.0), max_phase_s=0.5)
    with pytest.raises(sm.SimulationError, match="did not reach its end condition|calibration"):
        sm.simulate_trial("S1", 119, n_cycles=2, design=design)


# --------------------------------------------------------------------------- files


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    trial = sm.simulate_trial("S2", 129, n_cycles=3, seed=5)
    path = tmp_path_factory.mktemp("sim") / "S2" / "S2_c129.mvnx"
    mvnx, truth = sm.write_trial(trial, path)
    return trial, mvnx, truth


def _lxml_read(path):
    tree = etree.parse(str(path))
    root = tree.getroot()
    joints = [j.get("label") for j in root.iter(NS + "joint")]
    frames = [f for f in root.iter(NS + "frame") if f.get("type") == "normal"]
    ja = np.array([np.fromstring(f.find(NS + "jointAngle").text, sep=" ") for f in frames]).reshape(len(frames), -1, 3)
    fc = [f.find(NS + "footContacts") for f in frames]
    contacts = None if fc[0] is None else np.array([np.fromstring(e.text, sep=" ", dtype=int) for e in fc])
    return root, joints, frames, ja, contacts


def test_mvnx_structure(written):
    trial, path, _ = written
    root, joints, frames, _, _ = _lxml_read(path)
    assert root.tag == NS + "mvnx" and root.get("version") == "4"
    assert root.find(NS + "mvn").get("version") and root.find(NS + "mvn").get("build")
    subject = root.find(NS + "subject")
    assert subject.get("frameRate") == "120" and subject.get("segmentCount") == "23"
    assert subject.get("configuration") == "FullBody"
    assert [s.get("label") for s in subject.iter(NS + "segment")] == list(mw.SEGMENTS)
    assert joints == list(mw.JOINTS)
    conn = {j.get("label"): j.find(NS + "connector1").text for j in subject.iter(NS + "joint")}
    assert conn["jLeftKnee"] == "LeftUpperLeg/jLeftKnee"
    labels = [c.get("label") for c in subject.iter(NS + "contactDefinition")]
    assert labels == list(mw.CONTACTS)
    kinds = [f.get("type") for f in subject.iter(NS + "frame")]
    assert kinds[:3] == ["identity", "tpose", "tpose-isb"] and set(kinds[3:]) == {"normal"}
    assert all(f.get("index") is None for f in list(subject.iter(NS + "frame"))[:3])
    assert len(frames) == trial.n_frames
    assert [int(f.get("index")) for f in frames] == list(range(trial.n_frames))
    assert frames[12].get("time") == "100"
    upper = [s for s in subject.iter(NS + "segment") if s.get("label") == "LeftUpperLeg"][0]
    knee = [p for p in upper.iter(NS + "point") if p.get("label") == "jLeftKnee"][0]
    assert np.allclose(np.fromstring(knee.find(NS + "pos_b").text, sep=" "), [0, 0, -trial.subject.upper_leg_m])
    quat = np.fromstring(frames[0].find(NS + "orientation").text, sep=" ").reshape(23, 4)
    assert np.allclose(np.linalg.norm(quat, axis=1), 1, atol=1e-5)


def test_mvnx_round_trip_lxml(written):
    trial, path, truth_path = written
    _, joints, _, ja, contacts = _lxml_read(path)
    for side, s in (("Left", trial.left), ("Right", trial.right)):
        assert np.abs(ja[:, joints.index(f"j{side}Hip"), 2] - s.hip_flexion_deg).max() <= 5e-7 + 1e-9
        assert np.abs(ja[:, joints.index(f"j{side}Knee"), 2] - s.knee_flexion_deg).max() <= 5e-7 + 1e-9
        heel = contacts[:, mw.CONTACTS.index(f"{side}Foot_Heel")].astype(bool)
        rise = np.flatnonzero(heel[1:] & ~heel[:-1]) + 1
        expected = s.heel_strike_frames[s.heel_strike_frames > 0]
        assert np.array_equal(rise, expected)
    truth = json.loads(truth_path.read_text())
    assert truth["left"]["heel_strike_frames"] == trial.left.heel_strike_frames.tolist()
    assert np.allclose(truth["right"]["u_ns"], trial.right.u_ns, atol=1e-9)
    assert truth["policy"]["name"] == "linear" and truth["constraints"]["type"] == "joint"


def test_mvnx_round_trip_reader(written):
    mvnx = pytest.importorskip("gaitcli.io.mvnx")
    trial, path, _ = written
    rec = mvnx.read_mvnx(path)
    assert rec.n_frames == trial.n_frames and rec.meta.version == "4"
    for side, s in (("Left", trial.left), ("Right", trial.right)):
        assert np.abs(rec.joint_angle(f"j{side}Hip")[:, 2] - s.hip_flexion_deg).max() <= 5e-7 + 1e-9
        assert np.abs(rec.joint_angle(f"j{side}Knee")[:, 2] - s.knee_flexion_deg).max() <= 5e-7 + 1e-9
        heel = rec.contacts[f"{side}Foot_Heel"].astype(bool)
        rise = np.flatnonzero(heel[1:] & ~heel[:-1]) + 1
        t_sim = s.heel_strike_frames[s.heel_strike_frames > 0] / trial.rate_hz
        assert np.abs(rec.time_s[rise] - t_sim).max() <= 1 / trial.rate_hz + 1e-12


def test_same_seed_same_bytes(tmp_path):
    digests = []
    for k in range(2):
        paths = sm.simulate_dataset(tmp_path / str(k), subjects=["S1"], cadences=(106,), n_cycles=2, seed=7, gz=True,
                                    noise_sd=0.5)  # fmt: skip
        truth = paths[0].with_name("S1_c106.truth.json.gz")
        digests.append([hashlib.sha256(p.read_bytes()).hexdigest() for p in (paths[0], truth)])
    assert digests[0] == digests[1]
    other = sm.simulate_dataset(tmp_path / "o", subjects=["S1"], cadences=(106,), n_cycles=2, seed=8, gz=True)
    assert hashlib.sha256(other[0].read_bytes()).hexdigest() != digests[0][0]
    with gzip.open(paths[0]) as fh:
        assert fh.read(5) == b"<?xml"


def test_dataset_layout_no_contacts_and_noise(tmp_path):
    seen = []
    paths = sm.simulate_dataset(tmp_path, subjects=["S6", "S7"], cadences=(93, 140), n_cycles=2, contacts=False,
                                noise_sd=1.0, progress=lambda d, t: seen.append((d, t)))  # fmt: skip
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == [
        "S6/S6_c93.mvnx", "S6/S6_c140.mvnx", "S7/S7_c93.mvnx", "S7/S7_c140.mvnx"]  # fmt: skip
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    root, joints, frames, ja, contacts = _lxml_read(paths[0])
    assert contacts is None and root.find(f"{NS}subject/{NS}footContactDefinition") is None
    truth = json.loads(paths[0].with_name("S6_c93.truth.json").read_text())
    clean = np.asarray(truth["left"]["phase"])
    assert clean.shape[0] == len(frames)
    # noise is on: other joints are no longer exactly zero
    assert np.std(ja[:, joints.index("jL5S1"), 0]) == pytest.approx(1.0, rel=0.2)


def test_trials_simulated_together_equal_each_alone():
    """simulate_trials advances every leg of the batch at once; each trial is simulate_trial's of its own."""
    specs = [("S1", 93, 1), ("S6", 140, 2)]
    kw = dict(n_cycles=2, policy="sinusoid", constraints="end-effector", slope_deg=5.0)
    together = sm.simulate_trials(specs, **kw)
    assert len(together) == 2
    for (subject, cadence, seed), trial in zip(specs, together, strict=True):
        alone = sm.simulate_trial(subject, cadence, seed=seed, **kw)
        assert (trial.name, trial.omega, trial.walking_speed_m_s) == (alone.name, alone.omega, alone.walking_speed_m_s)
        for a, b in zip(_sides(trial), _sides(alone)):
            for field in ("x", "u", "u_ts", "u_ns", "pi", "phase", "cycle", "heel_strike_frames", "toe_off_frames"):
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
