"""Scale-out benchmark: ``gait ingest`` and ``gait train`` serially, on 2 worker processes and on Dask.

Simulates a cohort of ``--subjects`` walkers (default 40; leg lengths drawn
deterministically in 0.37-0.46 m) at the five cadences of the paper with
``--cycles`` cycles per trial, then times, each in a fresh ``python -m gaitcli``
process:

* ``gait ingest DATA -o frames.csv`` and ``gait train DATA -o model.gaitref --side left``
  with ``--jobs 1`` and ``--jobs 2``;
* the same with ``--scheduler`` on a local Dask cluster of 2 worker processes
  (1 thread each) started by this script on the loopback interface (its start-up
  is timed separately, as a cluster would already be running);

and checks that every run's output is byte-identical to the serial one.  It
also reports how much of the machine other processes took meanwhile (from
``/proc/stat``), since a busy core caps the speedup.  Then
it measures the peak RSS of ``gait train --jobs 1`` (every task in one
process) on the first 10 subjects and on all of them: it should grow with the
number of subjects only through the per-subject models, not with the samples.

Run: ``python benchmarks/scale.py [--subjects 40] [--cycles 20] [--keep DIR]``.
Trials of 20 cycles are ``gait simulate``'s default (about 20 s of walking; a one-minute treadmill
trial has about 50).  Each worker process pays a fixed start-up (imports of numpy, pandas, lxml and
``scipy.signal``, about 1.4 s of CPU) that a serial run pays once, so shorter files give a lower
speedup: with 8 cycles, ingest reaches about 1.68x.
Target: a speedup of at least 1.7 with 2 jobs for ingest and train on 2 cores.
Needs ``gaitcli[dask]`` for the Dask rows (skipped without it).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gaitcli.simulate import Subject, simulate_dataset  # noqa: E402

CADENCES = (93, 106, 119, 129, 140)
#: Runs a command and prints its peak RSS in kB (``RUSAGE_CHILDREN`` of this small parent is the child's).
_RSS_WRAPPER = ("import resource, subprocess, sys; rc = subprocess.call(sys.argv[1:]); "
                "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr); sys.exit(rc)")


def cohort(n: int) -> list[Subject]:
    """``n`` subjects with thigh and shank lengths spread deterministically over 0.37-0.46 m."""
    golden = (5 ** 0.5 - 1) / 2
    return [Subject(f"P{i + 1:03d}", round(0.37 + 0.09 * ((i * golden) % 1), 3),
                    round(0.37 + 0.09 * ((i * golden * golden + 0.5) % 1), 3)) for i in range(n)]


def busy_cpu_s() -> float:
    """CPU seconds all processes have used since boot (Linux ``/proc/stat``; nan elsewhere)."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return float("nan")
    user, nice, system, _idle, _iowait, irq, softirq, steal = fields[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def own_cpu_s() -> float:
    """CPU seconds of this process and its finished children (the timed commands, Dask's workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def gait(*args: str, rss: bool = False) -> tuple[float, int | None]:
    """Run ``python -m gaitcli ARGS``; wall time in s and, with ``rss``, its peak RSS in kB."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "gaitcli", *args]
    if rss:
        cmd = [sys.executable, "-c", _RSS_WRAPPER, *cmd]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, cwd=str(REPO), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        sys.exit(f"scale: {' '.join(args)} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    return wall, int(res.stderr.strip().splitlines()[-1]) if rss else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=40)
    ap.add_argument("--cycles", type=int, default=20, help="gait cycles per trial")
    ap.add_argument("--memory-subjects", type=int, default=10, help="the smaller cohort of the memory check")
    ap.add_argument("--keep", type=Path, help="keep the data and outputs in this folder")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="gait-scale-"))
    data = work / "data"
    t0 = time.perf_counter()
    simulate_dataset(data, subjects=cohort(args.subjects), cadences=CADENCES, n_cycles=args.cycles, seed=1)
    sim_s = time.perf_counter() - t0
    files = sorted(data.rglob("*.mvnx"))
    size_mb = sum(f.stat().st_size for f in files) / 1e6
    train_opts = ("--side", "left")
    commands = {
        "ingest": lambda out, *extra: gait("ingest", str(data), "-o", str(out), *extra),
        "train": lambda out, *extra: gait("train", str(data), "-o", str(out), *train_opts, *extra),
    }
    suffix = {"ingest": ".csv", "train": ".gaitref"}
    busy_before, mine_before, t_before = busy_cpu_s(), own_cpu_s(), time.perf_counter()
    times: dict[tuple[str, str], float] = {}
    outputs: dict[tuple[str, str], Path] = {}
    for name, run in commands.items():
        for jobs in ("1", "2"):
            out = work / f"{name}-jobs{jobs}{suffix[name]}"
            times[(name, jobs)], _ = run(out, "--jobs", jobs)
            outputs[(name, jobs)] = out
    cluster_s = None
    try:
        from distributed import LocalCluster
    except ImportError:
        LocalCluster = None
    if LocalCluster is not None:
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            cluster_s = time.perf_counter() - t0
            for name, run in commands.items():
                out = work / f"{name}-dask{suffix[name]}"
                times[(name, "dask")], _ = run(out, "--scheduler", cluster.scheduler_address)
                outputs[(name, "dask")] = out
    others = (busy_cpu_s() - busy_before - (own_cpu_s() - mine_before)) / (time.perf_counter() - t_before)
    subjects = sorted(p.name for p in data.iterdir() if p.is_dir())
    small = [str(data / s) for s in subjects[: args.memory_subjects]]
    mem = {}
    for label, inputs in ((args.memory_subjects, small), (len(subjects), [str(data)])):
        out = work / f"memory-{label}.gaitref"
        wall, kb = gait("train", *inputs, "-o", str(out), *train_opts, "--jobs", "1", rss=True)
        with zipfile.ZipFile(out) as zf:
            cohort_meta = json.loads(zf.read("meta.json"))["cohort"]
        mem[label] = (kb / 1024, cohort_meta["n_samples"], cohort_meta["n_cycles"], wall)

    print(f"{len(subjects)} subjects x {len(CADENCES)} cadences x {args.cycles} cycles: {len(files)} MVNX files, "
          f"{size_mb:.0f} MB, simulated in {sim_s:.0f} s; {os.cpu_count()} cores; train on the left leg")
    print(f"other processes used {others:.2f} of the {os.cpu_count()} cores on average during the timed runs")
    print(f"{'command':<8} {'jobs 1 s':>9} {'jobs 2 s':>9} {'speedup':>8} {'dask 2w s':>10} {'speedup':>8}  identical")
    verdicts = []
    for name in commands:
        serial = times[(name, "1")]
        ref = outputs[(name, "1")].read_bytes()
        same = all(outputs[(name, b)].read_bytes() == ref for b in ("2", "dask") if (name, b) in outputs)
        two = serial / times[(name, "2")]
        dask = f"{times[(name, 'dask')]:>10.1f} {serial / times[(name, 'dask')]:>8.2f}" if (name, "dask") in times \
            else f"{'-':>10} {'-':>8}"
        print(f"{name:<8} {serial:>9.1f} {times[(name, '2')]:>9.1f} {two:>8.2f} {dask}  {'yes' if same else 'NO'}")
        verdicts.append((two >= 1.7, f"{name}: {two:.2f}x with 2 jobs (target >= 1.7x)"))
        verdicts.append((same, f"{name}: output byte-identical for --jobs 1, --jobs 2" + (", dask" if cluster_s else "")))
    if cluster_s is not None:
        print(f"local Dask cluster (2 workers, 1 thread each, 127.0.0.1) started in {cluster_s:.1f} s (not counted)")
    print("peak RSS of gait train --jobs 1 (all tasks in one process):")
    for label, (mb, n, cyc, wall) in mem.items():
        print(f"  {label:>3} subjects: {mb:7.1f} MB  {n:>8d} samples  {cyc:>5d} cycles  {wall:6.1f} s")
    (a_mb, a_n, *_), (b_mb, b_n, *_) = mem.values()
    print(f"  growth: samples x{b_n / a_n:.2f}, peak RSS x{b_mb / a_mb:.2f}")
    for ok, text in verdicts:
        print(f"{'PASS' if ok else 'FAIL'}  {text}")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
