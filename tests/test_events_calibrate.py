"""Issue #20: ``gait calibrate-events`` measures a detector's bias per side; the model stores and uses it.

The synthetic trial is a treadmill walker (C3D, 100 Hz) whose heel and toe rest on the belt in
contact and swing forward with a half-sine velocity.  Its file events are the ``velocity``
detector's own events shifted by planted offsets (plus a planted jitter on the left heel strikes),
so the bias, SD and MAE a calibration must find are known by construction, to the C3D's float32
event times.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from gaitcli.cli import app
from gaitcli.cycles import CycleBounds
from gaitcli.events import (
    AutoEvents, CalibratedEvents, EventCalibration, EventOffset, FootVelocityEvents, ZeniEvents, describe_method,
)
from gaitcli.io.c3d import read_c3d
from gaitcli.kinematics import DerivativeFilter, leg_kinematics
from gaitcli.pipeline import Pipeline, check_consistent
from gaitcli.errors import GaitUsageError

ezc3d = pytest.importorskip("ezc3d")
runner = CliRunner()

RATE = 100.0
STRIDE_S = 1.1
N_STRIDES = 9
BELT = 1.2
#: Planted error of the detector against the file events, seconds (detected minus file; negative = early).
PLANTED = {("left", "heel_strike"): -0.030, ("right", "heel_strike"): 0.020,
           ("left", "toe_off"): 0.010, ("right", "toe_off"): -0.050}
#: Extra lateness of the left file heel strikes, seconds (repeated over the strikes).
JITTER = np.array([0.010, -0.010, 0.0])


def point_track(t, lands, lifts, stride_m):
    """Forward position of a point moving with the belt from each land to the next lift, half-sine swing between."""
    v = np.full(t.size, -BELT)
    for lift, land in zip(lifts, lands[1:]):
        swing = (t >= lift) & (t < land)
        v[swing] += np.pi / 2 * stride_m / (land - lift) * np.sin(np.pi * (t[swing] - lift) / (land - lift))
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / RATE)])
    return x - x.mean()


def write_trial(path, events=()):
    """A treadmill C3D trial (markers in mm, PiG angle outputs) with ``events`` = (time, context, label)."""
    n = int(round((N_STRIDES + 1) * STRIDE_S * RATE))
    t = np.arange(n) / RATE
    markers = {}
    for side, y, phase in (("L", 0.1, 0.0), ("R", -0.1, 0.5)):
        strikes = 0.3 + STRIDE_S * (np.arange(-1, N_STRIDES + 2) + phase)
        heel = point_track(t, strikes, strikes + 0.44, BELT * STRIDE_S)
        toe = point_track(t, strikes + 0.06, strikes + 0.66, BELT * STRIDE_S)
        markers[f"{side}HEE"] = np.column_stack([heel, np.full(n, y), np.full(n, 0.06)])
        markers[f"{side}TOE"] = np.column_stack([toe + 0.2, np.full(n, y), np.full(n, 0.04)])
        markers[f"{side}ASI"] = np.column_stack([np.full(n, 0.15), np.full(n, y + 0.02), np.full(n, 1.0)])
        markers[f"{side}PSI"] = np.column_stack([np.full(n, -0.05), np.full(n, y / 2), np.full(n, 1.0)])
    angles = [np.column_stack([20 + 25 * np.sin(2 * np.pi * t / STRIDE_S + k), np.zeros(n), np.zeros(n)])
              for k in range(4)]
    labels = [*markers, "LHipAngles", "LKneeAngles", "RHipAngles", "RKneeAngles"]
    data = np.ones((4, len(labels), n))
    for i, xyz in enumerate([m * 1000.0 for m in markers.values()] + angles):
        data[:3, i, :] = xyz.T
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = np.array([RATE])
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["data"]["points"] = data
    c3d.add_parameter("POINT", "UNITS", ["mm"])
    for time, context, label in events:
        c3d.add_event([time // 60, time % 60], context=context, label=label)
    c3d.write(str(path))


def detected_times(path):
    rec = read_c3d(path)
    out = {}
    for side in ("left", "right"):
        leg = leg_kinematics(rec, side)
        ev = FootVelocityEvents().detect(leg)
        out[(side, "heel_strike")] = leg.time_s[ev.heel_strikes]
        out[(side, "toe_off")] = leg.time_s[ev.toe_offs]
    return out


def jitter(n):
    return np.resize(JITTER, n)


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """The trial with planted file events, the detector's times, and the plain trial (no events)."""
    root = tmp_path_factory.mktemp("cal")
    plain = root / "plain.c3d"
    write_trial(plain)
    det = detected_times(plain)
    reference = {key: times - PLANTED[key] for key, times in det.items()}
    reference[("left", "heel_strike")] = reference[("left", "heel_strike")] + jitter(det[("left", "heel_strike")].size)
    labels = {"heel_strike": "Foot Strike", "toe_off": "Foot Off"}
    events = [(float(t), side.title(), labels[kind]) for (side, kind), times in reference.items() for t in times]
    path = root / "plates.c3d"
    write_trial(path, events)
    return root, path, plain, det, reference


def test_synthetic_trial_has_a_stride_of_events_per_side(trial):
    _, _, _, det, _ = trial
    for key, times in det.items():
        assert times.size >= 9, key
        np.testing.assert_allclose(np.diff(times), STRIDE_S, atol=1e-9)


def test_calibrate_events_recovers_the_planted_bias_per_side(trial):
    root, path, _, det, _ = trial
    out = root / "cal.json"
    res = runner.invoke(app, ["calibrate-events", str(path), "--events", "velocity", "-o", str(out)])
    assert res.exit_code == 0, res.output
    cal = EventCalibration.from_dict(json.loads(out.read_text()))
    n_left = det[("left", "heel_strike")].size
    j = jitter(n_left)
    left = cal.offsets["left"]
    # errors of the left heel strikes: planted -30 ms minus the jitter
    assert left.heel_strike_s == pytest.approx(0.030 + j.mean(), abs=1e-5)
    assert left.sd_heel_strike_s == pytest.approx(j.std(ddof=1), abs=1e-5)
    assert left.mae_heel_strike_s == pytest.approx(np.abs(-0.030 - j).mean(), abs=1e-5)
    assert left.n_heel_strikes == n_left
    assert left.toe_off_s == pytest.approx(-0.010, abs=1e-5) and left.sd_toe_off_s == pytest.approx(0.0, abs=1e-5)
    right = cal.offsets["right"]
    assert right.heel_strike_s == pytest.approx(-0.020, abs=1e-5)
    assert right.toe_off_s == pytest.approx(0.050, abs=1e-5)
    assert right.mae_toe_off_s == pytest.approx(0.050, abs=1e-5)
    assert cal.detector == "velocity" and cal.params == {
        "cutoff_hz": 10.0, "strike_fraction": 0.5, "off_fraction": 0.8, "min_phase_s": 0.15, "min_speed_m_s": 0.1,
        "ground_bin_m_s": 0.05}
    assert cal.reference == "file" and cal.window_s is None
    from gaitcli.dataset import sha256_file

    assert cal.files == ((str(path), sha256_file(path)),)
    # stdout: one CSV row per side and event, in ms
    lines = res.stdout.strip().splitlines()
    assert lines[0] == ("detector,calibrated,side,event,n_reference,n_matched,mean_ms,sd_ms,mae_ms,max_abs_ms,"
                        "offset_ms")
    row = dict(zip(lines[0].split(","), lines[[ln.split(",")[2:4] for ln in lines].index(["right", "toe_off"])]
                   .split(",")))
    assert float(row["mean_ms"]) == pytest.approx(-50.0, abs=0.01)
    assert float(row["offset_ms"]) == pytest.approx(50.0, abs=0.01)
    assert "toe-offs 10.0 ms late on the left" in res.stderr


def test_window_counts_only_the_reference_events_inside_it(trial):
    root, path, _, det, _ = trial
    out = root / "first.json"
    res = runner.invoke(app, ["calibrate-events", str(path), "--window-s", ":3.5", "-o", str(out)])
    assert res.exit_code == 1  # 3 heel strikes per side: fewer than --min-events 5
    assert "reference events matched" in res.stderr and "at least 5" in res.stderr
    res = runner.invoke(app, ["calibrate-events", str(path), "--window-s", ":3.5", "--min-events", "3", "-o", str(out)])
    assert res.exit_code == 0, res.output
    cal = EventCalibration.from_dict(json.loads(out.read_text()))
    first = det[("left", "heel_strike")][:3]
    assert (first < 3.5).all() and cal.offsets["left"].n_heel_strikes == 3
    assert cal.offsets["left"].heel_strike_s == pytest.approx(0.030 + JITTER.mean(), abs=1e-5)
    assert json.loads(out.read_text())["window_s"] == [None, 3.5]


def test_cycles_with_the_calibration_start_at_the_reference_events(trial):
    root, path, plain, det, reference = trial
    cal = root / "cal.json"
    assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(cal)]).exit_code == 0
    plain_rows = runner.invoke(app, ["cycles", str(plain), "--events", "velocity"])
    fixed = runner.invoke(app, ["cycles", str(plain), "--event-calibration", str(cal)])
    assert plain_rows.exit_code == 0 and fixed.exit_code == 0, fixed.output
    assert "calibrated on the file events of 1 trial" in fixed.stderr

    def starts(res, side):
        import io

        import pandas as pd

        df = pd.read_csv(io.StringIO(res.stdout))
        assert set(df.events) == {"velocity"}
        return df[df.side == side].start_s.to_numpy()

    # right heel strikes: planted +20 ms late -> shifted 2 frames earlier, exactly onto the file events
    right = starts(fixed, "right")
    np.testing.assert_allclose(right, starts(plain_rows, "right") - 0.02, atol=1e-9)
    np.testing.assert_allclose(right, reference[("right", "heel_strike")][: right.size], atol=1e-5)
    # left: offset 30 ms + mean jitter, rounded to 3 frames
    offset = round((0.030 + jitter(det[("left", "heel_strike")].size).mean()) * RATE) / RATE
    np.testing.assert_allclose(starts(fixed, "left"), starts(plain_rows, "left") + offset, atol=1e-9)


def test_check_measures_what_a_calibration_leaves(trial):
    root, path, _, _, _ = trial
    cal = root / "cal.json"
    assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(cal)]).exit_code == 0
    res = runner.invoke(app, ["calibrate-events", str(path), "--check", str(cal)])
    assert res.exit_code == 0, res.output
    rows = [ln.split(",") for ln in res.stdout.strip().splitlines()[1:]]
    by = {(r[2], r[3]): r for r in rows}
    assert all(r[1] == "True" and r[-1] == "" for r in rows)  # calibrated, no new offset
    assert float(by[("right", "heel_strike")][6]) == pytest.approx(0.0, abs=0.01)  # bias removed exactly
    assert float(by[("right", "toe_off")][8]) == pytest.approx(0.0, abs=0.01)  # MAE 0
    assert abs(float(by[("left", "heel_strike")][6])) <= 5.0  # less than half a frame left
    assert not list(root.glob("*.part*"))


def test_pipeline_round_trips_the_calibration_and_refuses_a_bad_one(trial):
    root, path, _, _, _ = trial
    cal_file = root / "cal.json"
    assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(cal_file)]).exit_code == 0
    cal = EventCalibration.from_dict(json.loads(cal_file.read_text()))
    p = Pipeline(DerivativeFilter(0.1, 3), CalibratedEvents(FootVelocityEvents(), cal), 0, CycleBounds(0.6, 2.5))
    d = json.loads(json.dumps(p.to_dict()))
    assert d["events"]["name"] == "velocity" and d["events"]["calibration"] == json.loads(cal_file.read_text())
    back = Pipeline.from_dict(d)
    assert back == p and back.calibration == cal
    assert Pipeline.from_dict(Pipeline().to_dict()).calibration is None
    assert "calibration" not in Pipeline().to_dict()["events"]  # uncalibrated pipelines serialise as before
    bad = [
        {**d["events"], "params": {**d["events"]["params"], "cutoff_hz": 8.0}},  # not the calibrated parameters
        {**d["events"], "name": "zeni", "params": {}},  # another detector
        {**d["events"], "name": "auto", "params": {}},  # auto merges several sources
        {**d["events"], "extra": 1},
        {**d["events"], "calibration": {**d["events"]["calibration"], "reference": "contacts"}},
        {**d["events"], "calibration": {**d["events"]["calibration"],
                                        "sides": {"left": d["events"]["calibration"]["sides"]["left"]}}},
        {**d["events"], "calibration": {**d["events"]["calibration"], "sides": {
            "left": {**d["events"]["calibration"]["sides"]["left"], "heel_strike_s": 0.5},
            "right": d["events"]["calibration"]["sides"]["right"]}}},
        {**d["events"], "calibration": {**d["events"]["calibration"], "files": []}},
    ]
    for events in bad:
        with pytest.raises(ValueError):
            Pipeline.from_dict({**d, "events": events})
    with pytest.raises(ValueError, match="set by hand"):
        Pipeline.from_dict({**d, "event_offset_frames": 2})
    # score-time consistency: the same calibration passes, another is refused in one line
    check_consistent(back, {"--event-calibration": cal}, source="m.gaitref")
    other = EventCalibration.from_dict({**cal.to_dict(), "sides": {**cal.to_dict()["sides"], "right": {
        **cal.to_dict()["sides"]["right"], "heel_strike_s": 0.0}}})
    with pytest.raises(GaitUsageError, match=r"^m.gaitref: --event-calibration \(velocity offsets heel strike"):
        check_consistent(back, {"--event-calibration": other}, source="m.gaitref")
    with pytest.raises(GaitUsageError, match="the model's \\(no calibration\\)"):
        check_consistent(Pipeline(), {"--event-calibration": cal}, source="m.gaitref")


def test_describe_states_the_detector_and_its_bias(trial):
    root, path, _, _, _ = trial
    cal_file = root / "cal.json"
    assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(cal_file)]).exit_code == 0
    cal = EventCalibration.from_dict(json.loads(cal_file.read_text()))
    text = Pipeline(events=CalibratedEvents(FootVelocityEvents(), cal)).describe_events()
    assert text.startswith("Gait events by the foot-velocity detector (velocity; O'Connor et al. 2007 family) "
                           "from kinematics, calibrated on the file events of 1 trial: before correction its heel "
                           "strikes")
    assert "20.0 ms late on the right (SD 0.0 ms" in text and "toe-offs 10.0 ms late on the left" in text
    assert "not calibrated: its bias in this laboratory is unknown" in describe_method(ZeniEvents())
    assert "-39.2 to -27.0 ms" in describe_method(ZeniEvents())
    assert "not calibrated" in describe_method(AutoEvents())
    manual = Pipeline(event_offset_frames=3).describe_events()
    assert manual.endswith("Every event is shifted by +3 frames set by hand (--event-offset), not by a measured bias.")


def test_bad_inputs_are_one_line_errors(trial, tmp_path, mvnx_factory):
    root, path, plain, _, _ = trial
    cal = root / "cal.json"
    assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(cal)]).exit_code == 0

    def run(*args):
        res = runner.invoke(app, [str(a) for a in args])
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("gait: error: "), res.output
        return res.exit_code, lines[0]

    code, line = run("calibrate-events", plain, "-o", tmp_path / "x.json")
    assert code == 1 and str(plain) in line and "no file or force-plate events" in line
    code, line = run("calibrate-events", plain, "--check", cal)
    assert code == 1 and str(plain) in line and "no file or force-plate events" in line
    mvnx, _ = mvnx_factory("t.mvnx")
    code, line = run("calibrate-events", mvnx, "--reference", "forceplate", "-o", tmp_path / "x.json")
    assert code == 1 and "no force-plate events" in line
    code, line = run("calibrate-events", path, "--min-events", "50", "-o", tmp_path / "x.json")
    assert code == 1 and "left heel strike:" in line and "at least 50" in line
    for args, words in [
        (("--events", "auto", "-o", tmp_path / "y.json"), "expected a kinematic detector"),
        (("--events", "forceplate", "-o", tmp_path / "y.json"), "expected a kinematic detector"),
        (("--events", "nope", "-o", tmp_path / "y.json"), "unknown event detector"),
        ((), "expected -o CALIBRATION.json"),
        (("-o", tmp_path / "y.json", "--check", cal), "not both"),
        (("--window-s", "5:1", "-o", tmp_path / "y.json"), "START < END"),
        (("--window-s", "abc", "-o", tmp_path / "y.json"), "START:END"),
        (("--check", cal, "--events", "zeni"), "the calibration is of velocity"),
    ]:
        code, line = run("calibrate-events", path, *args)
        assert code == 2 and words in line, line
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "y.json").exists()
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    a_list = tmp_path / "list.json"
    a_list.write_text("[]")
    huge = tmp_path / "huge.json"
    huge.write_text(" " * (2 << 20))
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps({**json.loads(cal.read_text()), "max_lag_s": 0}))
    for args, code_expected, words in [
        (("--event-calibration", tmp_path / "missing.json"), 2, "no such event calibration file"),
        (("--event-calibration", broken), 1, "not JSON"),
        (("--event-calibration", a_list), 1, "expected a JSON object"),
        (("--event-calibration", huge), 1, "at most 1 MiB"),
        (("--event-calibration", tmp_path), 2, "is a directory"),
        (("--event-calibration", edited), 1, "max_lag_s 0"),
        (("--event-calibration", cal, "--events", "zeni"), 2, "the calibration is of velocity"),
        (("--event-calibration", cal, "--events", "velocity:cutoff_hz=8"), 2, "not of velocity:cutoff_hz=8"),
        (("--event-calibration", cal, "--events", "auto"), 2, "a calibration corrects one kinematic detector"),
        (("--event-calibration", cal, "--event-offset", "2"), 2, "--event-offset with --event-calibration"),
    ]:
        code, line = run("cycles", plain, *args)
        assert code == code_expected and words in line, line


def test_help_has_examples():
    for command in ("calibrate-events", "cycles", "train"):
        res = runner.invoke(app, [command, "--help"])
        assert res.exit_code == 0 and "Example: gait " in res.stdout
    assert "--event-calibration" in runner.invoke(app, ["score", "--help"]).stdout


# ------------------------------------------------------------------ the model stores it, score uses it
@pytest.fixture(scope="module")
def calibrated_model(tmp_path_factory):
    """A small model trained with --events zeni corrected by a stored calibration, and a subject to score."""
    from gaitcli.simulate import simulate_dataset

    root = tmp_path_factory.mktemp("calmodel")
    simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(95, 125), n_cycles=6, seed=2)
    simulate_dataset(root / "new", subjects=["S6"], cadences=(110,), n_cycles=6, seed=7)
    offsets = {"left": EventOffset(0.03, -0.01, 12, 12, 0.004, 0.006, 0.03, 0.012),
               "right": EventOffset(0.02, 0.0, 11, 11, 0.005, 0.004, 0.021, 0.003)}
    cal = EventCalibration("zeni", {"cutoff_hz": 6.0, "min_stride_s": 0.5}, offsets, "forceplate", 0.15, None,
                           (("plates/a.c3d", "0" * 64),))
    cal_file = root / "zeni-cal.json"
    cal_file.write_text(json.dumps(cal.to_dict()))
    model = root / "m.gaitref"
    res = runner.invoke(app, ["train", str(root / "ref"), "-o", str(model), "--side", "left", "--rbf-step1", "10",
                              "--rbf-step2", "20", "--event-calibration", str(cal_file), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    assert "gait: note: Gait events by the foot-position detector (zeni; Zeni et al. 2008)" in res.stderr
    return root, model, cal, cal_file


@pytest.mark.slow
def test_model_stores_the_calibration_and_score_uses_it(calibrated_model, tmp_path):
    from gaitcli.scoring import load_model

    root, model, cal, cal_file = calibrated_model
    loaded = load_model(model)
    assert loaded.pipeline.calibration == cal and loaded.pipeline.events.detector == ZeniEvents()
    res = runner.invoke(app, ["score", str(model), str(root / "new"), "--format", "json", "--jobs", "1"])
    assert res.exit_code == 0, res.output
    (row,) = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    assert row["pipeline"]["events"] == {"name": "zeni", "params": {"cutoff_hz": 6.0, "min_stride_s": 0.5},
                                         "calibration": cal.to_dict()}
    ok = runner.invoke(app, ["score", str(model), str(root / "new"), "--event-calibration", str(cal_file),
                             "--format", "json", "--jobs", "1"])
    assert ok.exit_code == 0, ok.output
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**cal.to_dict(), "reference": "file"}))
    res = runner.invoke(app, ["score", str(model), str(root / "new"), "--event-calibration", str(other), "--jobs", "1"])
    assert res.exit_code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"gait: error: {model}: --event-calibration (zeni offsets")
    scores = tmp_path / "s.jsonl"
    scores.write_text(res_stdout := ok.stdout)
    assert res_stdout
    out = tmp_path / "r.md"
    rep = runner.invoke(app, ["report", str(scores), "--model", str(model), "-o", str(out)])
    assert rep.exit_code == 0, rep.output
    text = " ".join(out.read_text().split())
    assert ("Gait events by the foot-position detector (zeni; Zeni et al. 2008) from kinematics, calibrated on the "
            "force-plate events of 1 trial: before correction its heel strikes 30.0 ms early on the left (SD 4.0 ms, "
            "12 events) and 20.0 ms early on the right (SD 5.0 ms, 11 events)") in text


@pytest.mark.slow
def test_an_edited_calibration_in_a_model_file_is_refused(calibrated_model, tmp_path):
    from gaitcli.errors import GaitDataError
    from gaitcli.model import ReferenceModel
    from gaitcli.modelfile import read_model, write_model

    _, model, _, _ = calibrated_model
    meta, arrays = read_model(model)
    meta["params"]["pipeline"]["events"]["calibration"]["sides"]["left"]["heel_strike_s"] = 5.0
    path = tmp_path / "edited.gaitref"
    write_model(path, meta, arrays)
    with pytest.raises(GaitDataError, match="sides.left: heel_strike_s 5.0; expected at most 0.2 s") as info:
        ReferenceModel.load(path)
    assert "\n" not in str(info.value)


def test_same_trials_same_calibration_bytes(trial, tmp_path):
    _, path, _, _, _ = trial
    outs = [tmp_path / "a.json", tmp_path / "b.json"]
    for out in outs:
        assert runner.invoke(app, ["calibrate-events", str(path), "-o", str(out)]).exit_code == 0
    assert outs[0].read_bytes() == outs[1].read_bytes()
    assert EventCalibration.from_dict(json.loads(outs[0].read_text())).to_dict() == json.loads(outs[0].read_text())
