"""``gait live`` benchmark: CPU at 240 Hz full-body streaming, latency to the JSON line, and a lossy network.

Five parts, the first four on simulated walkers without foot contacts and a tiny reference trained in the
same run (3 subjects x 2 cadences x 8 cycles, ``--events zeni --phases contacts --rbf-step1 20``):

1. **CPU, in process.**  A 240 Hz full-body trial (23 segments, 22 joints) is encoded as MVN
   datagrams (types 02, 20, 25) and fed to a :class:`gaitcli.stream.LiveSession`.  Process CPU
   time is split into stream handling (parse, reassemble, reorder, gap filling, the history
   window's events, cycles and phases every 0.2 s) and scoring (Algorithm 2 after each cycle),
   and divided by the stream's duration: the share of one core a live session needs (scored with
   ``--window`` cycles per leg, by default ``gait live``'s 10, so the 30-cycle trial shows the
   steady state).  The
   baseline, measured in the same run, is parsing alone (``parse_datagram`` of every datagram).
   The same session is then fed again with each frame's datagrams handed over at the stream's rate
   (sleeping between frames, no socket or threads): the CPU of the same work done in 1/240 s
   pieces, which is what the real-time process of part 3 does besides reading the socket.
2. **Latency, in process.**  For each cycle row: from the moment the datagram that completed it is
   handed to the session to the JSON line written, scoring inline.  The look-ahead (stream time
   from the cycle's closing heel strike to the frame that completes it) is printed beside it.
3. **Real time over UDP.**  A ``gait live`` process fed the 240 Hz trial over loopback in real time
   by :func:`gaitcli.stream.send` (what ``gait stream --speed 1`` runs; here in the benchmark's
   process, which knows when it sent each frame).  The CPU of the process per thread while the
   stream runs, from ``/proc`` (Linux), against a baseline measured the same way in the same run:
   a process running the receive loop of ``gait live`` that throws every datagram away.  Latency
   end to end: for each cycle row, from sending the frame that completes it (which frame, from
   part 1's session) to the benchmark reading its JSON line from the process's stdout (loopback,
   the receive loop's 10 ms batches, handling, the scoring thread, the pipe).
4. **Loss** (``--loss-seeds N``): the 120 Hz trial with 30 % of datagrams dropped and 5 % reordered,
   final APD per leg against the lossless stream's, the frames whose joint angles were lost, and of
   those how many got their hip and knee flexion from the pose and how many were interpolated.

5. **Sample data** (``--sample-seeds N``): the reference of the README walk-through (``gait train
   gaitcli/sample_data/reference --events zeni --phases contacts``); every test recording of
   ``gaitcli/sample_data/test`` streamed in process with ``--window 0``: the final APD and label per
   leg against ``gait score`` of the file, then N lossy runs (30 % drop, 5 % reorder, loss seeds
   0..N-1) against the lossless stream, per kind of subject (normal / abnormal), with the dev seeds
   (0-74, looked at while choosing ``LiveOptions.max_turn_deg``, ``max_event_effect``,
   ``gap_clearance_s`` and ``max_angles_gap_s``) and the held-out seeds (75+) reported apart.

Run: ``python benchmarks/live.py [--cycles 30] [--loss-seeds 3] [--udp-runs 2] [--window 10] [--sample-seeds 3]`` (about 5 minutes on 2 cores);
``python benchmarks/live.py --only-sample-data --sample-seeds 95`` runs part 5 alone (about 25 minutes).
Goals (#21): the real-time process under 10 % of one core at 240 Hz; latency under 50 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from typer.testing import CliRunner  # noqa: E402

from gaitcli.cli import app  # noqa: E402
from gaitcli.simulate import simulate_trial, write_trial  # noqa: E402
from gaitcli.stream import LiveOptions, LiveSession, frame_datagrams, impair, load_pipeline, read_for_stream  # noqa: E402
from gaitcli.stream import _live  # noqa: E402
from gaitcli.stream import _pipeline as pipe  # noqa: E402
from gaitcli.modelfile import jsonable  # noqa: E402
from gaitcli.io.mvnx_writer import JOINTS  # noqa: E402
from gaitcli.stream._buffer import FILLED_FLEXION, interpolate  # noqa: E402
from gaitcli.stream._frames import FLEXION_JOINTS  # noqa: E402
from gaitcli.stream._protocol import parse_datagram  # noqa: E402


def cli(*args: str) -> None:
    result = CliRunner().invoke(app, list(args))
    if result.exit_code:
        raise SystemExit(result.output)


def train(tmp: Path) -> Path:
    cli("simulate", str(tmp / "ref"), "--subjects", "S1,S2,S3", "--cadences", "93,119", "--cycles", "8",
        "--no-contacts", "--seed", "1")
    model = tmp / "m.gaitref"
    cli("train", str(tmp / "ref"), "-o", str(model), "--events", "zeni", "--phases", "contacts", "--rbf-step1", "20",
        "--jobs", "1")
    return model


def trial(tmp: Path, rate: float, cycles: int) -> Path:
    path = tmp / "live" / f"S4_{int(rate)}hz.mvnx"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_trial(simulate_trial("S4", 106, n_cycles=cycles, seed=2, rate_hz=rate), path, contacts=False)
    return path


class ScoreClock:
    """Wraps the session's scoring call to add up its CPU and wall time."""

    def __init__(self):
        self.cpu = self.wall = 0.0
        self._score = _live.pipe.score

    def __enter__(self):
        def timed(*args, **kwargs):
            c, w = time.process_time(), time.perf_counter()
            try:
                return self._score(*args, **kwargs)
            finally:
                self.cpu += time.process_time() - c
                self.wall += time.perf_counter() - w

        _live.pipe.score = timed
        return self

    def __exit__(self, *exc):
        _live.pipe.score = self._score


def in_process(model: Path, path: Path, paced: bool = False, window: int = 10) -> dict:
    """One in-process session fed every datagram of ``path``; ``paced``: each frame's datagrams handed over at
    the stream's own rate (a frame every 1/rate s, as ``gait stream --speed 1`` sends them), without socket or
    threads."""
    rec = read_for_stream(path)
    frames = list(frame_datagrams(rec))
    datagrams = [d for f in frames for d in f]
    duration = rec.n_frames / rec.meta.frame_rate_hz
    c = time.process_time()
    for d in datagrams:
        parse_datagram(d)
    parse_cpu = time.process_time() - c
    session = LiveSession(load_pipeline(model), LiveOptions(window=window))
    sink = open(os.devnull, "w")
    latencies, lookahead, score_ms, completing = [], [], [], {}
    with ScoreClock() as clock:
        c, start = time.process_time(), time.perf_counter()
        for f_index, f in enumerate(frames):
            if paced and (delay := start + f_index / rec.meta.frame_rate_hz - time.perf_counter()) > 0:
                time.sleep(delay)
            for d in f:
                t0 = time.perf_counter()
                before = clock.wall
                rows = session.feed(d)
                for r in rows:
                    sink.write(json.dumps(jsonable(r)) + "\n")
                    sink.flush()
                if rows:
                    latencies.append(time.perf_counter() - t0)
                    score_ms.append(clock.wall - before)
                    lookahead += [f_index / rec.meta.frame_rate_hz - r["end_s"] for r in rows]
                    completing.update({(r["side"], r["cycle"]): f_index for r in rows})
        session.finish()
        total_cpu = time.process_time() - c
    return {"duration_s": duration, "datagrams": len(datagrams), "parse_cpu": parse_cpu, "total_cpu": total_cpu,
            "score_cpu": clock.cpu, "latency_s": np.array(latencies), "score_s": np.array(score_ms),
            "lookahead_s": np.array(lookahead), "cycles": sum(st.cycles for st in session.legs.values()),
            "completing": completing}


def thread_cpu(pid: int) -> dict[int, float]:
    """CPU seconds of each thread of process ``pid`` (Linux ``/proc``)."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except FileNotFoundError:  # the thread ended
            continue
        out[int(tid)] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return out


def receive_only(port: int) -> None:
    """The baseline of part 3 (``--receive-only PORT``): ``gait live``'s receive loop (wait, read everything
    waiting, gather for ``BATCH_S``) with every datagram thrown away; ends 1 s after the last datagram."""
    import select

    from gaitcli.stream._receive import BATCH_S, _drain, open_socket

    with open_socket("127.0.0.1", port) as sock:
        print("listening", file=sys.stderr, flush=True)
        got, latest = deque(), None
        while latest is None or time.perf_counter() - latest < 1.0:
            if select.select([sock], [], [], 0.05)[0]:
                latest = time.perf_counter()
                _drain(sock, got, 1 << 30)
                got.clear()
                time.sleep(BATCH_S)


def over_udp(model: Path | None, path: Path, port: int, completing: dict | None = None, window: int = 10) -> dict:
    """``gait live`` (or, without ``model``, the receive-only baseline) in a process of its own, fed ``path`` in
    real time over loopback by :func:`gaitcli.stream.send` (what ``gait stream --speed 1`` runs).  Its CPU per
    thread while the stream runs, and per cycle row the time from sending the frame that completes it
    (``completing``: (side, cycle) -> frame index, from an in-process session) to reading its JSON line."""
    from gaitcli.stream import send

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = ([sys.executable, "-m", "gaitcli", "live", str(model), "--port", str(port), "--idle-timeout", "1",
            "--window", str(window)] if model
           else [sys.executable, __file__, "--receive-only", str(port)])
    live = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    live.stderr.readline()  # listening
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(target=lambda: lines.extend((time.perf_counter(), x) for x in live.stdout), daemon=True)
    reader.start()
    rec = read_for_stream(path)
    frames = list(frame_datagrams(rec))
    sent = np.zeros(len(frames))

    def timed():  # send() asks for frame i right after sending frame i - 1
        for i, f in enumerate(frames):
            if i:
                sent[i - 1] = time.perf_counter()
            yield f

    cpu0, t0 = thread_cpu(live.pid), time.perf_counter()
    result = send(timed(), ("127.0.0.1", port), rate_hz=rec.meta.frame_rate_hz)
    sent[-1] = t1 = time.perf_counter()
    cpu1 = thread_cpu(live.pid)
    live.wait(timeout=600)
    reader.join()
    wall = t1 - t0
    main = cpu1.get(live.pid, 0.0) - cpu0.get(live.pid, 0.0)
    total = sum(cpu1.values()) - sum(cpu0.get(t, 0.0) for t in cpu1)
    out = {"cpu_s": total, "main_cpu_s": main, "wall_s": wall, "datagrams": result.datagrams}
    if model is None:
        return out
    rows = [(t, json.loads(x)) for t, x in lines]
    cycles = [(t, r) for t, r in rows if r["type"] == "cycle"]
    latency = [t - sent[completing[(r["side"], r["cycle"])]] for t, r in cycles if (r["side"], r["cycle"]) in completing]
    return {**out, "summary": rows[-1][1], "rows": len(cycles), "scored": sum(bool(r["assessable"]) for _, r in cycles),
            "coalesced": sum("scored together" in r["note"] for _, r in cycles), "latency_s": np.array(latency),
            "matched": len(latency), "lag_s": max(t for t, _ in cycles) - t1}


def lossy(model: Path, path: Path, seeds: int) -> list[dict]:
    pipeline = load_pipeline(model)
    rec = read_for_stream(path)

    def run(frames):
        s = LiveSession(pipeline, LiveOptions())
        rows = [r for f in frames for d in f for r in s.feed(d)] + s.finish()
        last = {side: [r for r in rows if r["side"] == side and r["assessable"]] for side in s.legs}
        return {side: (v[-1]["apd"] if v else None) for side, v in last.items()}, s

    clean, _ = run(frame_datagrams(rec))
    out = []
    for seed in range(seeds):
        apd, s = run(impair(frame_datagrams(rec), loss=0.3, reorder=0.05, seed=seed))
        out.append({"seed": seed, "clean": clean, "lossy": apd, "lost": s.assembler.stats.lost_frames,
                    "filled": s.buffer.stats.filled_angles, "from_pose": s.buffer.stats.flexion_from_pose,
                    "interpolated": s.buffer.stats.filled_flexion, "frames": rec.n_frames})
    return out


def session_result(pipeline, frames, rec=None) -> dict:
    """Per leg of a session fed ``frames``: the last assessable row (None if none), each scored cycle's
    samples by its first sample counter, and why the other cycles were not scored; with ``rec`` (the
    streamed recording) also the session's interpolated flexion against the file (:func:`fill_errors`)."""
    s = LiveSession(pipeline, LiveOptions())
    rows = [r for f in frames for d in f for r in s.feed(d)] + s.finish()
    if rec is not None:
        return {"legs": session_legs(s, rows), "fill": fill_errors(s, rec)}
    return session_legs(s, rows)


def fill_errors(session, rec) -> tuple[np.ndarray, np.ndarray]:
    """|interpolated - recorded| hip and knee flexion (degrees) at every value the session interpolated: the
    buffer's fill (:func:`gaitcli.stream._buffer.eno_fill`), and as the baseline the parabola through the two
    received frames before each gap and the one after it (the fill before issue 21's last change)."""
    w = session.buffer.window()
    cols = [list(JOINTS).index(j) for j in FLEXION_JOINTS]
    flex = w["angles"][:, cols, 2].astype(np.float64)
    lost = (w["filled"] & FILLED_FLEXION) > 0
    truth = np.column_stack([rec.joint_angle(j)[:, 2] for j in FLEXION_JOINTS])
    rows = np.searchsorted(rec.frame_index, w["index"] + session.buffer.first_sample)
    known = np.flatnonzero(~lost)
    base = []
    for t in np.flatnonzero(lost):
        k = np.searchsorted(known, t)
        if k < 2 or k >= known.size:
            base.append(np.full(len(cols), np.nan))
            continue
        pts = [(w["index"][j], flex[j]) for j in known[k - 2:k + 1]]
        base.append(interpolate(w["index"][t], *pts))
    base = np.array(base).reshape(-1, len(cols))
    return np.abs(flex[lost] - truth[rows[lost]]).ravel(), np.abs(base - truth[rows[lost]]).ravel()


def session_legs(s, rows) -> dict:
    first = s.buffer.first_sample if s.buffer else 0
    out = {}
    for side, st in s.legs.items():
        mine = [r for r in rows if r["side"] == side]
        out[side] = {"final": ([r for r in mine if r["assessable"]] or [None])[-1],
                     "cycles": {start + first: smp for start, smp in zip(st.starts, st.samples)},
                     "rejected": [r["reason"] for r in mine if not r["accepted"]]}
    return out


def same_cycles(lossy: dict, clean: dict, tolerance: int = 2) -> list | None:
    """The lossless samples of the lossy session's scored cycles (start within ``tolerance`` frames)."""
    out = []
    for start in lossy:
        near = [k for k in clean if abs(k - start) <= tolerance]
        if not near:
            return None
        out.append(clean[near[0]])
    return out


#: Loss seeds of the sample-data check: 0-74 were looked at while choosing ``LiveOptions.max_turn_deg``,
#: ``max_event_effect``, ``gap_clearance_s`` and ``max_angles_gap_s`` (dev), 75-94 are held out.
DEV_SEEDS, HELD_OUT_SEEDS = range(0, 75), range(75, 95)
#: Reasons a lossy session gives for a cycle it does not score because of what its lost frames may have taken.
TURN, EVENTS, NEAR_GAP = "lost at a sharp turn", "events depend on the lost frames", "frames lost too long to bridge"


def sample_data(tmp: Path, seeds: range) -> None:
    """Part 5: the README model and every test recording of the sample data, lossless and lossy.

    Per leg and loss seed: when the lossy session scored the same cycles as the lossless one (starts
    within 2 frames), its final APD against the lossless one's (M1: the criterion of #21).  When it
    marked some of them not assessable (each row says why: a frame lost at a sharp turn, events that
    depend on the lost frames, a gap too long to bridge, ...), the final APD of the cycles it scored
    against the lossless APD of the same cycles (M2: what was scored, scored right), and M1 for information.  A leg fails when the
    same cycles were scored and M1 > 10 % (scored from gapped data silently), or M2 > 10 %.
    """
    data = ROOT / "gaitcli" / "sample_data"
    model = tmp / "zeni.gaitref"
    cli("train", str(data / "reference"), "-o", str(model), "--events", "zeni", "--phases", "contacts", "--jobs", "1")
    pipeline = load_pipeline(model)
    rel, labels, legs, both_na = [], 0, 0, 0
    stats, fills, misses = {}, {}, []
    for path in sorted((data / "test").glob("*/*.mvnx.gz")):
        kind = path.parent.name.split("_")[1]
        result = CliRunner().invoke(app, ["score", str(model), str(path), "--format", "json", "--jobs", "1"])
        if result.exit_code:
            raise SystemExit(result.output)
        ref = {r["side"]: r for r in map(json.loads, result.stdout.splitlines())}
        rec = read_for_stream(path)
        clean = session_result(pipeline, frame_datagrams(rec))
        for side, leg in clean.items():
            legs += 1
            if leg["final"] is None or "apd" not in ref[side]:
                # not assessable (gaitcli.scoring.assessment_problem): both must say so
                labels += leg["final"] is None and ref[side]["label"] == "not assessable"
                both_na += 1
                continue
            rel.append(abs(leg["final"]["apd"] / ref[side]["apd"] - 1))
            labels += leg["final"]["label"] == ref[side]["label"]
        for seed in seeds:
            split = "dev" if seed in DEV_SEEDS else "held-out"
            got = session_result(pipeline, impair(frame_datagrams(rec), loss=0.3, reorder=0.05, seed=seed), rec)
            lossy = got["legs"]
            for which, err in zip(("eno", "base"), got["fill"]):
                fills.setdefault((split, which), []).append(err)
            for side, leg in lossy.items():
                st = stats.setdefault((split, kind), {"legs": 0, "na": 0, "m1_same": [], "m1_marked": [], "m2": [],
                                                      "turn": 0, "events": 0, "near_gap": 0, "other": 0, "flips": 0,
                                                      "na_lossless": 0,
                                                      "only_lossy": 0})
                st["legs"] += 1
                st["turn"] += sum(TURN in r for r in leg["rejected"])
                st["events"] += sum(EVENTS in r for r in leg["rejected"])
                st["near_gap"] += sum(NEAR_GAP in r for r in leg["rejected"])
                st["other"] += sum(all(k not in r for k in (TURN, EVENTS, NEAR_GAP)) for r in leg["rejected"])
                base = clean[side]["final"]
                if base is None:  # lossless not assessable either (or scored only when lossy)
                    st["na_lossless" if leg["final"] is None else "only_lossy"] += 1
                    st["na"] += leg["final"] is None
                    continue
                if leg["final"] is None:
                    st["na"] += 1
                    continue
                m1 = abs(leg["final"]["apd"] / base["apd"] - 1)
                st["flips"] += leg["final"]["label"] != base["label"]
                if leg["final"]["label"] != base["label"]:
                    misses.append(f"{path.name} {side} seed {seed}: label {base['label']} -> {leg['final']['label']} "
                                  f"(APD {base['apd']:.4g} -> {leg['final']['apd']:.4g}, limit "
                                  f"{base['threshold']:.4g} -> {leg['final']['threshold']:.4g})")
                same = same_cycles(leg["cycles"], clean[side]["cycles"])
                if same is not None and len(same) == len(clean[side]["cycles"]):
                    st["m1_same"].append(m1)
                    if m1 > 0.1:
                        misses.append(f"{path.name} {side} seed {seed}: M1 {100 * m1:+.1f} %")
                    continue
                st["m1_marked"].append(m1)
                if same is not None:
                    apd = pipe.score(pipeline, pipe.join_samples(same, "live"), subject="live", side=side,
                                     files=("stream",)).apd
                    st["m2"].append(abs(leg["final"]["apd"] / apd - 1))
                    if st["m2"][-1] > 0.1:
                        misses.append(f"{path.name} {side} seed {seed}: M2 {100 * st['m2'][-1]:.1f} % "
                                      f"({len(same)} of {len(clean[side]['cycles'])} cycles scored; not scored: "
                                      f"{'; '.join(leg['rejected'])})")
    print(f"sample data, {legs} legs of {legs // 2} test recordings, live (--window 0) against gait score of the file:")
    print(f"  APD relative difference: max {max(rel):.1e}, median {np.median(rel):.1e} (goal < 1 %); "
          f"labels equal on {labels} of {legs} ({both_na} legs not assessable, APD left out of the difference)")
    if stats:
        print(f"  30 % loss + 5 % reorder, seeds {seeds.start}-{seeds.stop - 1} (seeds {DEV_SEEDS.start}-"
              f"{DEV_SEEDS.stop - 1} chose the lost-frame rules, the rest are held out); "
              "M1 = |lossy / lossless final APD - 1| "
              "when the same cycles were scored; M2 = against the lossless APD of the same cycles when the lossy "
              "session marked some not assessable")

    def pct(v):
        v = np.asarray(v)
        return f"{np.sum(v <= 0.1)} of {v.size} within 10 %" + (f" (max {100 * v.max():.1f} %)" if v.size else "")

    for split in ("dev", "held-out"):
        if (split, "eno") not in fills:
            continue
        e, b = (np.concatenate(fills[split, k]) for k in ("eno", "base"))
        ok = np.isfinite(b)
        print(f"  {split:8s} interpolated hip and knee flexion against the file ({ok.sum()} values): the buffer's "
              f"fill RMS {np.sqrt(np.mean(e[ok] ** 2)):.2f} deg, 99th percentile {np.percentile(e[ok], 99):.2f}, max "
              f"{e[ok].max():.1f}; baseline (the parabola through the frames before each gap) RMS "
              f"{np.sqrt(np.mean(b[ok] ** 2)):.2f}, 99th percentile {np.percentile(b[ok], 99):.2f}, max {b[ok].max():.1f}")
    for (split, kind), st in sorted(stats.items()):
        print(f"  {split:8s} {kind:8s}: {st['legs']} legs, {st['na']} not assessable (fewer than 3 cycles "
              f"left; {st['na_lossless']} of them lossless too); cycles not scored: {st['turn']} a frame lost at a "
              f"sharp turn, {st['events']} events depend on the lost frames, {st['near_gap']} an event next to a gap "
              f"too long to bridge, {st['other']} other "
              f"reasons; same cycles as lossless: {len(st['m1_same'])} legs, M1 {pct(st['m1_same'])}; cycles marked: "
              f"{len(st['m1_marked'])} legs, M2 {pct(st['m2'])}, M1 {pct(st['m1_marked'])}; labels changed {st['flips']}; "
              f"scored lossy but not lossless {st['only_lossy']}")
    for miss in misses:
        print(f"  more than 10 % off, or label changed: {miss}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=30, help="gait cycles of the 240 Hz trial")
    parser.add_argument("--loss-seeds", type=int, default=3, help="lossy runs (0 skips part 4)")
    parser.add_argument("--port", type=int, default=9799, help="first of the loopback ports part 3 uses (2 per run)")
    parser.add_argument("--udp-runs", type=int, default=2, help="part 3: real-time runs (the machine's noise)")
    parser.add_argument("--window", type=int, default=10, help="parts 1-3: cycles per leg in each score (gait live's "
                        "--window; its default)")
    parser.add_argument("--sample-seeds", type=int, default=-1,
                        help="part 5: lossy runs per sample recording, seeds 0..N-1 (0-74 dev, 75+ held out; "
                             "-1 skips part 5, 0 runs only the lossless one)")
    parser.add_argument("--sample-first-seed", type=int, default=0, help="part 5: first loss seed")
    parser.add_argument("--only-sample-data", action="store_true", help="run part 5 alone")
    parser.add_argument("--receive-only", type=int, metavar="PORT", help=argparse.SUPPRESS)  # part 3's baseline
    args = parser.parse_args()
    if args.receive_only:
        receive_only(args.receive_only)
        return
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        extra = f" --sample-seeds {args.sample_seeds}" if args.sample_seeds >= 0 else ""
        extra += f" --sample-first-seed {args.sample_first_seed}" if args.sample_first_seed else ""
        if args.only_sample_data:
            print(f"command: python benchmarks/live.py --only-sample-data{extra}")
            sample_data(tmp, range(args.sample_first_seed, args.sample_first_seed + max(args.sample_seeds, 0)))
            return
        print("training the tiny reference ...", file=sys.stderr)
        model = train(tmp)
        fast = trial(tmp, 240.0, args.cycles)
        r = in_process(model, fast, window=args.window)
        d = r["duration_s"]
        handling = r["total_cpu"] - r["score_cpu"]
        print(f"command: python benchmarks/live.py --cycles {args.cycles} --loss-seeds {args.loss_seeds} "
              f"--udp-runs {args.udp_runs} --window {args.window}{extra}")
        print(f"240 Hz full body: {d:.1f} s of walking, {r['datagrams']} datagrams, {r['cycles']} cycles")
        print(f"  baseline, parsing only:         {100 * r['parse_cpu'] / d:6.2f} % of one core")
        print(f"  stream handling (no scoring):   {100 * handling / d:6.2f} % of one core  "
              f"({handling / max(r['parse_cpu'], 1e-9):.1f} x the baseline)")
        print(f"  scoring (Algorithm 2 per cycle): {100 * r['score_cpu'] / d:6.2f} % of one core")
        print(f"  total:                           {100 * r['total_cpu'] / d:6.2f} % of one core")
        paced = in_process(model, fast, paced=True, window=args.window)["total_cpu"]
        print(f"  the same, datagrams handed over at the stream's rate (no socket, no threads): {100 * paced / d:6.2f} % "
              f"of one core ({paced / r['total_cpu']:.2f} x the total above: the same work in 1/240 s pieces)")
        lat, sc, la = r["latency_s"] * 1e3, r["score_s"] * 1e3, r["lookahead_s"] * 1e3
        print(f"latency in process, datagram completing a cycle -> its JSON line: median {np.median(lat):.1f} ms, "
              f"max {lat.max():.1f} ms; of which scoring median {np.median(sc):.1f} ms; "
              f"without scoring median {np.median(lat - sc):.1f} ms, max {(lat - sc).max():.1f} ms")
        print(f"look-ahead, closing heel strike -> completing frame (stream time): median {np.median(la):.0f} ms, "
              f"max {la.max():.0f} ms")
        print(f"real time over UDP (gaitcli.stream.send at 240 Hz, as gait stream --speed 1, -> a process on loopback; "
              f"{r['datagrams']} datagrams in {d:.1f} s), {args.udp_runs} runs, each with its baseline:")
        pooled, cpus = [], []
        for run in range(args.udp_runs):
            base = over_udp(None, fast, args.port + 2 * run)
            u = over_udp(model, fast, args.port + 2 * run + 1, r["completing"], args.window)
            s = u["summary"]["stream"]
            base_pct, pct = 100 * base["cpu_s"] / base["wall_s"], 100 * u["cpu_s"] / u["wall_s"]
            ul = u["latency_s"] * 1e3
            pooled.append(ul)
            cpus.append(pct)
            print(f"  run {run + 1}: baseline (gait live's receive loop alone, datagrams thrown away) {base_pct:.2f} %; "
                  f"gait live {pct:.2f} % of one core ({pct / base_pct:.1f} x the baseline): main thread (receive, "
                  f"handling) {100 * u['main_cpu_s'] / u['wall_s']:.2f} %, scoring thread "
                  f"{100 * (u['cpu_s'] - u['main_cpu_s']) / u['wall_s']:.2f} %; frames {s['frames']}, lost "
                  f"{s['lost_frames']}; latency (frame completing a cycle sent -> its JSON line read, {u['matched']} "
                  f"rows) median {np.median(ul):.1f} ms, 90th percentile {np.percentile(ul, 90):.1f} ms, max "
                  f"{ul.max():.1f} ms; {u['scored']} of {u['rows']} rows scored, {u['coalesced']} scored together, "
                  f"the last {u['lag_s']:.2f} s after the stream ended")
        pooled = np.concatenate(pooled)
        print(f"  gait live CPU {min(cpus):.2f}-{max(cpus):.2f} % of one core (goal < 10 %); latency over all runs: "
              f"median {np.median(pooled):.1f} ms, 90th percentile {np.percentile(pooled, 90):.1f} ms, max "
              f"{pooled.max():.1f} ms, {np.count_nonzero(pooled >= 50)} of {pooled.size} rows at 50 ms or more "
              f"(goal < 50 ms)")
        if args.loss_seeds:
            slow = trial(tmp, 120.0, 10)
            print("30 % loss + 5 % reorder at 120 Hz (final APD per leg, lossless -> lossy):")
            within = legs = 0
            for row in lossy(model, slow, args.loss_seeds):
                parts = []
                for side, a in row["clean"].items():
                    b = row["lossy"][side]
                    legs += 1
                    within += bool(a and b and abs(b / a - 1) <= 0.1)
                    parts.append(f"{side} {a:.4g} -> {b:.4g} ({100 * (b / a - 1):+.1f} %)" if a and b
                                 else f"{side} {a} -> {b}")
                print(f"  seed {row['seed']}: {'; '.join(parts)}; lost {row['lost']} of {row['frames']} frames, "
                      f"{row['filled']} without joint angles: flexion from the pose {row['from_pose']}, "
                      f"interpolated {row['interpolated']}")
            print(f"  {within} of {legs} legs within 10 % of the lossless APD (goal: all)")
        if args.sample_seeds >= 0:
            sample_data(tmp, range(args.sample_first_seed, args.sample_first_seed + args.sample_seeds))


if __name__ == "__main__":
    main()
