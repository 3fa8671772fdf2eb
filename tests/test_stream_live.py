"""`gait stream` -> `gait live` over loopback UDP, the record file, the joint mapping, and a lossy network.

One tiny reference is trained per module (3 subjects x 2 cadences x 8 cycles, no foot contacts,
``--events zeni --phases contacts --rbf-step1 20``): streams carry no contacts, so both ``gait
live`` and ``gait score`` find heel strikes and toe-offs with Zeni's rule; the Table II phases do
not work with Zeni's early heel strikes on simulated files (README, simulator notes).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from gaitcli.cli import app
from gaitcli.dataset import InputFile
from gaitcli.events import ZeniEvents
from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.modelfile import jsonable
from gaitcli.pipeline import Pipeline
from gaitcli.samples import collect_samples
from gaitcli.stream import LiveOptions, LiveSession, frame_datagrams, impair, load_pipeline, parse_datagram, read_for_stream
from gaitcli.stream._frames import joint_angle_array, pose_arrays
from gaitcli.stream import _pipeline as pipe
from gaitcli.stream._protocol import JOINT_ANGLES, POSE, Items

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str) -> str:
    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == 0, result.output
    return result.output


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    root = tmp_path_factory.mktemp("live")
    cli("simulate", str(root / "test"), "--subjects", "S4", "--cadences", "106", "--cycles", "8", "--no-contacts",
        "--seed", "2")
    return root / "test" / "S4" / "S4_c106.mvnx"


@pytest.fixture(scope="module")
def setup(trial):
    root = trial.parents[2]
    cli("simulate", str(root / "ref"), "--subjects", "S1,S2,S3", "--cadences", "93,119", "--cycles", "8",
        "--no-contacts", "--seed", "1")
    model = root / "m.gaitref"
    cli("train", str(root / "ref"), "-o", str(model), "--events", "zeni", "--phases", "contacts", "--rbf-step1", "20",
        "--jobs", "1")
    return root, model, trial


def frame(sample: int) -> list[bytes]:
    """One frame's datagrams: walking-sized hip/knee flexion, unit quaternions."""
    from gaitcli.stream import encode_items
    from gaitcli.stream._frames import joint_point_ids

    ja = np.zeros((22, 3))
    ja[:, 2] = 20.0
    pose = np.zeros((23, 7))
    pose[:, 3] = 1.0
    return (encode_items(POSE, sample, sample * 8, np.arange(1, 24), pose)
            + encode_items(JOINT_ANGLES, sample, sample * 8, joint_point_ids(), ja))


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stream_to_live(model: Path, path: Path, *live_args: str) -> list[dict]:
    """``gait stream --speed 8`` of ``path`` to a ``gait live MODEL --subject S4 LIVE_ARGS`` process; its rows."""
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    live = subprocess.Popen(
        [sys.executable, "-m", "gaitcli", "live", str(model), "--port", str(port), "--idle-timeout", "2",
         "--subject", "S4", *live_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = live.stderr.readline()
        assert "listening on 127.0.0.1" in line, line
        sender = subprocess.run([sys.executable, "-m", "gaitcli", "stream", str(path), "--to", f"127.0.0.1:{port}",
                                 "--speed", "8"], capture_output=True, text=True, env=env, timeout=60)
        assert sender.returncode == 0, sender.stderr
        out, err = live.communicate(timeout=120)
    finally:
        live.kill()
    assert live.returncode == 0, err
    return [json.loads(x) for x in out.splitlines()]


def score_rows(model: Path, path: Path) -> dict:
    result = CliRunner().invoke(app, ["score", str(model), str(path), "--format", "json", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    return {r["side"]: r for r in map(json.loads, result.stdout.splitlines())}  # stderr has the event-check notes


def test_replay_carries_the_mvnx_joint_angles_and_pose(trial):
    """Type 20 decoded by segment pair gives back every jointAngle triple (hip/knee flexion = 3rd, about Z)."""
    path = trial
    rec = read_for_stream(path)
    cols = [rec.meta.joints.index(j) for j in JOINTS]
    seg = [SEGMENTS.index(s) for s in SEGMENTS]
    for i, datagrams in enumerate(frame_datagrams(rec)):
        parsed = [parse_datagram(d) for d in datagrams]
        items = {p.header.message_type: p for p in parsed if isinstance(p, Items)}
        angles = joint_angle_array(items[JOINT_ANGLES])
        np.testing.assert_array_equal(angles, rec.joint_angles[i, cols].astype(np.float32))
        pos, quat = pose_arrays(items[POSE])
        np.testing.assert_array_equal(pos[seg], np.stack([rec.positions[s][i] for s in SEGMENTS]).astype(np.float32))
        np.testing.assert_array_equal(quat[seg], np.stack([rec.orientations[s][i] for s in SEGMENTS]).astype(np.float32))
    hip = rec.joint_angle("jRightHip")[:, 2]
    assert hip.max() > 15 and hip.min() < -5  # flexion is the walking-sized component


@pytest.mark.slow
def test_loopback_live_equals_score_of_the_record_and_samples_of_the_file(setup, tmp_path):
    root, model, path = setup
    record = tmp_path / "session" / "S4.mvnx"
    rows = stream_to_live(model, path, "--record", str(record), "--window", "0")
    summary = rows[-1]
    assert summary["type"] == "summary" and summary["stream"]["lost_frames"] == 0
    n = read_for_stream(path).n_frames
    assert summary["stream"]["rejected"] == {"queue_overflow": 0} and summary["stream"]["frames"] == n
    assert summary["record"]["frames"] == n
    cycles = [r for r in rows if r["type"] == "cycle"]
    from_record, from_file = score_rows(model, record), score_rows(model, path)
    for side in ("left", "right"):
        last = [r for r in cycles if r["side"] == side][-1]
        assert last["window_cycles"] == from_record[side]["n_cycles"] == from_file[side]["n_cycles"]
        # the record holds exactly what the session analysed: the same score to the last bit
        for key in ("apd", "apd_ci", "apd_phase", "z", "threshold", "false_alarm_rate", "constraint_ci_deg"):
            assert last[key] == pytest.approx(from_record[side][key], rel=1e-12), key
        assert last["label"] == from_record[side]["label"] and last["identifiable"] == from_record[side]["identifiable"]
        # the acceptance of #21: the streamed file's own score within 1 % (float32 stream values), same label
        assert last["apd"] == pytest.approx(from_file[side]["apd"], rel=0.01)
        assert last["label"] == from_file[side]["label"]
    # and it is the streamed file up to float32: same cycles, phases and samples as gait score of the file
    pipeline = load_pipeline(model).pipeline
    for a, b in zip(pipeline.analyse_file(InputFile(record, "S4"), "both"),
                    pipeline.analyse_file(InputFile(path, "S4"), "both")):
        assert [(c.start, c.end, c.accepted) for c in a.cycles] == [(c.start, c.end, c.accepted) for c in b.cycles]
        sa, sb = collect_samples([a]), collect_samples([b])
        np.testing.assert_array_equal(sa.phase, sb.phase)
        assert np.abs(sa.X - sb.X).max() < 1e-6 and np.abs(sa.U - sb.U).max() < 1e-4


@pytest.mark.slow
def test_lossy_stream_completes_reports_losses_and_gaps(setup):
    """30 % of datagrams dropped, 5 % reordered, plus junk and a second avatar."""
    _, model, path = setup
    pipeline = load_pipeline(model)
    rec = read_for_stream(path)
    sent = list(impair(frame_datagrams(rec), loss=0.3, reorder=0.05, seed=5))
    other = [d for f in frame_datagrams(rec, avatar=2) for d in f][:300]
    rng = np.random.default_rng(0)
    junk = [bytes(rng.integers(0, 256, size=int(rng.integers(0, 900)), dtype=np.uint8)) for _ in range(300)]
    stream = [d for f in sent for d in f]
    for extra in (other, junk):
        for d in extra:
            stream.insert(int(rng.integers(len(stream))), d)
    delivered = {p.header.sample for p in map(parse_datagram, (d for f in sent for d in f))
                 if isinstance(p, Items)}
    session = LiveSession(pipeline, LiveOptions())
    rows = [r for d in stream for r in session.feed(d)] + session.finish()
    st = session.assembler.stats
    assert st.lost_frames == (max(delivered) - min(delivered) + 1) - len(delivered) > 50
    assert st.other_avatars[2] == 300 and sum(st.rejected.values()) >= 250 and st.late == 0
    clean = LiveSession(pipeline, LiveOptions())
    ref = [r for f in frame_datagrams(rec) for d in f for r in clean.feed(d)] + clean.finish()
    starts = {(r["side"], round(r["start_s"] * 120)) for r in ref}
    for r in rows:
        assert r["filled_frames"] >= 0
        if r["accepted"]:  # same cycle as the lossless stream, within 2 frames
            assert any((r["side"], round(r["start_s"] * 120) + k) in starts for k in range(-2, 3)), r
        else:
            assert r["reason"]
        assert r["assessable"] == (r["apd"] is not None) or not r["accepted"]
    assert sum(r["filled_frames"] for r in rows) > 100
    assert all(r["lost_frames"] <= st.lost_frames for r in rows)
    # #21: the final APD within 10 % of the lossless stream's, or the affected cycles marked not assessable
    # (then what was scored within 10 % of the lossless APD of the same cycles); LiveOptions.max_turn_deg and
    # max_event_effect were chosen on the sample data, not on this recording
    assert st.frames > 0 and session.buffer.stats.flexion_from_pose > 100  # lost type 20, pose arrived
    for side in ("left", "right"):
        final = [r for r in rows if r["side"] == side and r["assessable"]][-1]
        lossless = [r for r in ref if r["side"] == side and r["assessable"]][-1]
        mine, theirs = session.legs[side], clean.legs[side]
        shift = session.buffer.first_sample - clean.buffer.first_sample
        same = [next((s for k, s in zip(theirs.starts, theirs.samples) if abs(k - start - shift) <= 2), None)
                for start in mine.starts]
        assert all(s is not None for s in same)  # every scored cycle is one the lossless stream scored
        if len(same) == len(theirs.samples):
            assert final["apd"] == pytest.approx(lossless["apd"], rel=0.10)
        else:
            skipped = [r for r in rows if r["side"] == side and not r["accepted"]]
            assert len(skipped) >= len(theirs.samples) - len(same) and all(r["reason"] for r in skipped)
            scored_right = pipe.score(pipeline, pipe.join_samples(same, "S4"), subject="S4", side=side,
                                      files=("stream",)).apd
            assert final["apd"] == pytest.approx(scored_right, rel=0.10)


@pytest.mark.slow
def test_lost_frame_rules_recompute_the_pipeline_and_mark_what_they_flag(setup, monkeypatch):
    """Refilled with the buffer's own values, the window's events are the pipeline's (every shift and effect
    exactly 0) and no frame is off its turn; refilled 6 frames late (every event 6 frames later, so the cycle's
    phases move), or with every interpolated frame 10 deg off its turn, each checked cycle is marked with its
    reason and left out of the score."""
    from gaitcli.stream import _live

    _, model, path = setup
    pipeline = load_pipeline(model)
    rec = read_for_stream(path)
    frames = list(impair(frame_datagrams(rec), loss=0.3, reorder=0.05, seed=9))

    def run():
        session = LiveSession(pipeline, LiveOptions())
        rows = [r for f in frames for d in f for r in session.feed(d)] + session.finish()
        assert sum(len(leg.samples) for leg in session.legs.values()) == sum(r["accepted"] for r in rows)
        return rows

    monkeypatch.setattr(_live, "one_sided_refill", lambda values, filled, index: values)
    monkeypatch.setattr(_live, "turn_distance", lambda values, filled, index: np.zeros(len(values)))
    rows = run()
    shifts = [r["event_shift_frames"] for r in rows if r["event_shift_frames"] is not None]
    assert len(shifts) >= 8 and max(shifts) == 0
    assert [r["event_effect"] for r in rows if r["event_effect"] is not None] == [0.0] * len(shifts)
    assert [r["turn_deg"] for r in rows if r["turn_deg"] is not None] == [0.0] * len(shifts)
    assert sum(r["filled_frames"] > 0 for r in rows if r["accepted"]) >= 8  # the checks ran on gapped cycles

    monkeypatch.setattr(_live, "one_sided_refill", lambda values, filled, index: np.roll(values, 6, axis=0))
    rows = run()
    marked = [r for r in rows if "events depend on the lost frames" in (r["reason"] or "")]
    assert len(marked) >= 8 and all(r["event_shift_frames"] >= 6 and r["event_effect"] > 0.1 and not r["accepted"]
                                    for r in marked)

    monkeypatch.setattr(_live, "one_sided_refill", lambda values, filled, index: values)
    monkeypatch.setattr(_live, "turn_distance", lambda values, filled, index: 10.0 * filled)
    rows = run()
    marked = [r for r in rows if "lost at a sharp turn" in (r["reason"] or "")]
    assert len(marked) >= 8 and all(r["turn_deg"] == 10.0 and not r["accepted"] for r in marked)
    assert not [r for r in rows if r["accepted"] and r["filled_frames"]]  # interpolated flexion: all marked


def test_gap_distance_measures_events_to_frames_lost_too_long_to_bridge():
    """Frames 10-16 dropped (the window jumps from index 9 to 17): the cycle's events at rows 2, 12 and 20
    (stream frames 2, 19, 27) lie 7, 2 and 10 frames from the frames next to the jump (9 and 17)."""
    from types import SimpleNamespace

    from gaitcli.stream._live import _gap_distance

    index = np.r_[0:10, 17:40]
    events = SimpleNamespace(heel_strikes=np.array([2, 20]), toe_offs=np.array([12]))
    lc = SimpleNamespace(events=events)
    assert _gap_distance(lc, SimpleNamespace(start=2, end=20), index) == 2
    assert _gap_distance(lc, SimpleNamespace(start=2, end=10), index) == 7  # the toe-off is outside this cycle
    assert _gap_distance(lc, SimpleNamespace(start=2, end=20), np.arange(40)) is None


@pytest.mark.slow
def test_deferred_scoring_coalesces_cycles_and_ends_with_the_same_score(setup):
    """When scoring is busy the whole walk, each leg's cycles are scored together at the end, with the same result."""
    from gaitcli.stream._receive import Scorer

    _, model, path = setup
    pipeline = load_pipeline(model)
    rec = read_for_stream(path)
    sync = LiveSession(pipeline, LiveOptions())
    ref = [r for f in frame_datagrams(rec) for d in f for r in sync.feed(d)] + sync.finish()
    deferred = LiveSession(pipeline, LiveOptions(defer_scoring=True))
    assert [r for f in frame_datagrams(rec) for d in f for r in deferred.feed(d)] + deferred.finish() == []
    rows = Scorer(deferred).drain()
    assert len(rows) == len(ref)
    for side in ("left", "right"):
        mine = [r for r in rows if r["side"] == side]
        theirs = [r for r in ref if r["side"] == side]
        assert [r["start_s"] for r in mine] == [r["start_s"] for r in theirs]
        assert all(r["apd"] is None and "scored together with cycle" in r["note"] for r in mine[:-1])
        assert mine[-1]["apd"] == theirs[-1]["apd"] and mine[-1]["label"] == theirs[-1]["label"]


def test_single_jobs_score_each_cycle_with_its_own_window(setup):
    """``take_job(single=True)`` (``gait live --every-cycle``): every row as the inline session scores it."""
    _, model, path = setup
    pipeline = load_pipeline(model)
    datagrams = [d for f in frame_datagrams(read_for_stream(path)) for d in f]
    inline = LiveSession(pipeline, LiveOptions())
    ref = [r for d in datagrams for r in inline.feed(d)] + inline.finish()
    deferred = LiveSession(pipeline, LiveOptions(defer_scoring=True))

    def scored():
        out = []
        while (job := deferred.take_job(single=True)) is not None:
            assert len(job.rows) == 1 and not deferred.take_job(single=True)  # that leg is busy, the other waits
            out += deferred.finish_job(job, deferred.run_job(job))
        return out

    rows = []
    for d in datagrams:
        assert deferred.feed(d) == []
        rows += scored()
    assert deferred.finish() == []
    rows += scored()
    assert len(ref) > 10 and sum(r["assessable"] for r in ref) > 4
    assert rows == ref


@pytest.mark.slow
def test_analyses_wait_until_a_cycle_can_be_final_and_find_the_same_rows(setup, monkeypatch):
    """``LiveOptions.min_stride_share``: fewer analyses, the same rows as analysing every leg every 0.2 s."""
    _, model, path = setup
    pipeline = load_pipeline(model)
    datagrams = [d for f in frame_datagrams(read_for_stream(path)) for d in f]
    calls = []
    analyse = pipe.analyse
    monkeypatch.setattr(pipe, "analyse", lambda *a: (calls.extend(a[2]), analyse(*a))[1])  # legs analysed

    def run(share):
        calls.clear()
        s = LiveSession(pipeline, LiveOptions(min_stride_share=share))
        return [r for d in datagrams for r in s.feed(d)] + s.finish(), len(calls)

    every, n_every = run(0.0)
    rows, n = run(0.8)
    assert rows == every and len(rows) > 10
    assert n < 0.75 * n_every, (n, n_every)


@pytest.mark.slow
def test_every_cycle_over_udp_gives_the_rows_of_the_inline_session(setup):
    """``gait live --every-cycle`` at 8 x real time: the datagrams wait while a cycle is scored on the worker
    thread; every row equals the in-process session's that scores each cycle before the next datagram."""
    _, model, path = setup
    rows = stream_to_live(model, path, "--every-cycle")
    assert rows[-1]["stream"]["lost_frames"] == 0 and rows[-1]["stream"]["rejected"] == {"queue_overflow": 0}
    inline = LiveSession(load_pipeline(model), LiveOptions(subject="S4"))
    ref = [r for f in frame_datagrams(read_for_stream(path)) for d in f for r in inline.feed(d)] + inline.finish()
    ref = json.loads(json.dumps(jsonable(ref)))
    keys = ("side", "cycle", "start_s", "end_s", "accepted", "assessable", "window_cycles", "apd", "apd_ci", "label",
            "note", "identifiable")
    assert [[r[k] for k in keys] for r in rows[:-1]] == [[r[k] for k in keys] for r in ref]
    assert not any("scored together" in r["note"] for r in rows[:-1])


@pytest.mark.slow
def test_ctrl_c_ends_with_a_summary_and_a_complete_record(setup, tmp_path):
    import signal

    from gaitcli.io import read_recording

    _, model, path = setup
    port = free_port()
    record = tmp_path / "s.mvnx"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    live = subprocess.Popen([sys.executable, "-m", "gaitcli", "live", str(model), "--port", str(port),
                             "--record", str(record), "--duration", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    sender = None
    try:
        assert "listening" in live.stderr.readline()
        # half speed (about 18 s for the trial), so Ctrl-C lands mid-stream even on a loaded machine
        sender = subprocess.Popen([sys.executable, "-m", "gaitcli", "stream", str(path), "--to", f"127.0.0.1:{port}",
                                   "--speed", "0.5"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            spools = list(record.parent.glob(".s.mvnx.*.spool"))
            if spools and spools[0].stat().st_size > 100_000:  # a second or two of frames
                break
            time.sleep(0.2)
        live.send_signal(signal.SIGINT)
        out, err = live.communicate(timeout=120)
    finally:
        live.kill()
        if sender is not None:
            sender.kill()
    assert live.returncode == 0, err
    assert "interrupted; session" in err
    summary = json.loads(out.splitlines()[-1])
    n = summary["record"]["frames"]
    assert 0 < n < read_for_stream(path).n_frames
    assert read_recording(record).n_frames == n
    assert [p.name for p in record.parent.iterdir()] == ["s.mvnx"]  # no spool or partial file left


def test_terminal_view_shows_legs_and_stream_health():
    from types import SimpleNamespace

    from rich.console import Console

    from gaitcli.stream._pipeline import LivePipeline
    from gaitcli.stream._receive import render, sparkline

    fake = LivePipeline(SimpleNamespace(side="both"), Pipeline(events=ZeniEvents()), "0" * 64)
    session = LiveSession(fake, LiveOptions(subject="P1", rate_hz=120.0, step_s=1e9))
    for s in [k for k in range(30) if k not in (3, 4)]:
        for d in frame(s):
            session.feed(d)
    console = Console(record=True, width=140, force_terminal=False)
    console.print(render(session))
    text = console.export_text()
    assert "gait live: P1" in text and "left" in text and "right" in text and "waiting" in text
    assert "lost 2" in text  # samples 3 and 4
    assert sparkline([0.1, 1.0, 10.0]) == "▁▅█"


@pytest.mark.slow
def test_session_fuzz_10000_mutated_datagrams_in_a_real_stream(setup):
    """The whole session (analysis and scoring included) takes mutated datagrams without an exception.

    Most mutations keep a valid header, so the stream is flooded 3:1 with copies of other samples'
    datagrams; the session need not find cycles in that, only survive it with flat memory.
    """
    import tracemalloc

    from test_stream_protocol import mutate

    _, model, path = setup
    rec = read_for_stream(path)
    stream = [d for f in frame_datagrams(rec) for d in f]
    rng = np.random.default_rng(3)
    session = LiveSession(load_pipeline(model), LiveOptions(window=3))
    tracemalloc.start()
    try:
        marks, fed = [], 0
        for i, d in enumerate(stream):
            session.feed(d)
            for _ in range(-(-10_000 // len(stream))):  # 10,000 mutated datagrams spread over the trial
                if fed < 10_000:
                    session.feed(mutate(stream[int(rng.integers(len(stream)))], rng))
                    fed += 1
            if i in (len(stream) // 3, len(stream) - 1):
                marks.append(tracemalloc.get_traced_memory()[0])
        session.finish()
    finally:
        tracemalloc.stop()
    assert fed == 10_000
    st = session.assembler.stats
    assert st.datagrams == len(stream) + 10_000 and sum(st.rejected.values()) > 2_000
    assert st.frames > 0 and st.late + st.out_of_range > 1_000
    assert marks[1] - marks[0] < 5_000_000, marks  # bytes; the scored window is 3 cycles


def test_a_stream_without_pose_says_so():
    from types import SimpleNamespace

    from gaitcli.stream import encode_items
    from gaitcli.stream._frames import joint_point_ids
    from gaitcli.stream._pipeline import LivePipeline

    fake = LivePipeline(SimpleNamespace(side="both"), Pipeline(events=ZeniEvents()), "0" * 64)
    session = LiveSession(fake, LiveOptions(rate_hz=120.0, step_s=1e9))
    ja = np.zeros((22, 3))
    ja[:, 2] = 20.0
    for s in range(30):
        for d in encode_items(JOINT_ANGLES, s, s * 8, joint_point_ids(), ja):
            session.feed(d)
    assert any("no segment pose (type 02" in n for n in session.notes)
    assert session.buffer.stats.frames == 0  # Zeni's events need the pose; nothing is analysed without it


def test_live_checks_the_events_as_score_does(setup):
    """The test walker has no foot contacts and a sliding stance foot (issue #34): with ``--events auto`` every
    detector's events fail their check, so ``gait score`` accepts no cycle of the file and neither does the live
    session, each row saying why; the model's named zeni keeps its cycles, marked as failing in ``events_check``."""
    import dataclasses

    from gaitcli.events import AutoEvents

    _, model, path = setup
    named = load_pipeline(model)
    auto = dataclasses.replace(named, pipeline=dataclasses.replace(named.pipeline, events=AutoEvents()))
    assert not any(lc.accepted for lc in auto.pipeline.analyse_file(InputFile(path, "S4")))
    datagrams = [d for f in frame_datagrams(read_for_stream(path)) for d in f]
    session = LiveSession(auto, LiveOptions(subject="S4"))
    rows = [r for d in datagrams for r in session.feed(d)] + session.finish()
    assert len(rows) >= 10 and not any(r["accepted"] for r in rows)
    implausible = [r for r in rows if r["reason"].startswith("events implausible (velocity: ")]
    assert len(implausible) >= 5 and all(r in implausible or r["reason"].startswith("too short for walking")
                                         for r in rows)  # as gait score rejects this file's cycles
    assert all("source velocity; failed: " in r["events_check"] for r in rows)
    session = LiveSession(named, LiveOptions(subject="S4"))
    rows = [r for d in datagrams for r in session.feed(d)] + session.finish()
    assert len(rows) >= 10 and all(r["accepted"] for r in rows)
    assert all(r["events_check"].startswith("events checked: stance share, still foot, alternation, agreement; "
                                            "source zeni; failed: stance share 8") for r in rows)
