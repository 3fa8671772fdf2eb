"""Held-out accuracy of ``gait calibrate-events`` calibrations on the real C3D trials.

    python scripts/event_calibration_heldout.py [--real ../shared/data/real] [--max-lag-ms 150]

What ``gait calibrate-events FILES -o CAL`` and ``--check CAL`` compute (:func:`gaitcli.events.calibrate`,
:class:`gaitcli.events.CalibratedEvents`), pooled over folds where the calibration never saw the
evaluated events:

* treadmill SI02: split fixed at the middle of the trial (``--window-s :MID`` / ``MID:``); calibrate on
  the file events (and, separately, the force-plate events) of one half, evaluate on the other, both
  ways (the detector always sees the whole trial);
* the six children (biomechzoo): leave one subject out, (a) the six straight walks (one per child, so
  also leave-one-file-out), (b) every trial with events (straight and turn; HC036A23 has none).

Errors are detected minus reference (the children: file events), ms; negative = early.  Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from gaitcli.dataset import InputFile  # noqa: E402
from gaitcli.errors import GaitError  # noqa: E402
from gaitcli.events import DETECTORS, KINEMATIC, CalibratedEvents, calibrate  # noqa: E402
from gaitcli.events._calibrate import KINDS, SIDES, reference_times, side_errors  # noqa: E402
from gaitcli.pipeline import Pipeline  # noqa: E402


def legs_of(path: Path):
    return Pipeline().legs(InputFile(path, path.parent.name), "both")


def pooled_errors(legs, detector, lag, window=None, source="file"):
    """:func:`gaitcli.events._calibrate.side_errors` as lists (so held-out halves can be added up)."""
    return {key: list(v) for key, v in side_errors(legs, detector, reference=source, max_lag_s=lag,
                                                    window_s=window).items()}


def add(into, errors):
    for key, e in errors.items():
        into[key].extend(e)


def table(title, results):
    lines = [f"#### {title}", "", "| detector | side | event | matched | bias (ms) | SD (ms) | MAE (ms) | max (ms) | "
             "uncalibrated bias / MAE (ms) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, (cal, raw) in results.items():
        for side in SIDES:
            for kind in KINDS:
                e = np.asarray(cal[(side, kind)], dtype=float) * 1000
                r = np.asarray(raw[(side, kind)], dtype=float) * 1000
                m, rm = e[np.isfinite(e)], r[np.isfinite(r)]
                lines.append(f"| {name} | {side} | {kind.replace('_', ' ')} | {m.size}/{e.size} | {m.mean():+.1f} | "
                             f"{m.std(ddof=1):.1f} | {np.abs(m).mean():.1f} | {np.abs(m).max():.0f} | "
                             f"{rm.mean():+.1f} / {np.abs(rm).mean():.1f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "data" / "real")
    ap.add_argument("--max-lag-ms", type=float, default=150.0)
    args = ap.parse_args()
    lag = args.max_lag_ms / 1000
    dets = {name: DETECTORS[name]() for name in KINEMATIC}

    legs = legs_of(args.real / "treadmill_si02_gaitalytics.c3d")
    t = legs[0].time_s
    mid = 0.5 * (t[0] + t[-1])
    halves = ((-np.inf, mid), (mid, np.inf))
    for source, least in (("file", 5), ("forceplate", 4)):
        results = {}
        for name, det in dets.items():
            cal_e, raw_e = {(s, k): [] for s in SIDES for k in KINDS}, {(s, k): [] for s in SIDES for k in KINDS}
            for fit, held in (halves, halves[::-1]):
                cal, _ = calibrate(legs, name, det, reference=source, max_lag_s=lag, window_s=fit, min_events=least)
                add(cal_e, pooled_errors(legs, CalibratedEvents(det, cal), lag, held, source))
                add(raw_e, pooled_errors(legs, det, lag, held, source))
            results[name] = (cal_e, raw_e)
        print(table(f"Treadmill SI02 against its {source} events: calibrated on one half (split at {mid:.3f} s), "
                    "evaluated on the other, both ways", results))

    kids = sorted((args.real / "biomechzoo_children").glob("*/*.c3d.gz"))
    trials = {p: legs_of(p) for p in kids}
    with open(args.real / "biomechzoo_children" / "manifest.csv", newline="") as fh:
        condition = {Path(r["path"]).name: r["condition"] for r in csv.DictReader(fh)}
    straight = {p for p in kids if condition.get(p.name[: -len(".gz")]) == "Straight"}
    with_events = {p for p, ls in trials.items() if any(reference_times(leg, "file") for leg in ls)}
    for title, pool in (("six straight walks, leave one child (= file) out", straight & with_events),
                        ("every trial with events (straight and turn), leave one child out", with_events)):
        results = {}
        for name, det in dets.items():
            cal_e, raw_e = {(s, k): [] for s in SIDES for k in KINDS}, {(s, k): [] for s in SIDES for k in KINDS}
            for child in sorted({p.parent.name for p in pool}):
                fit = [leg for p in sorted(pool) if p.parent.name != child for leg in trials[p]]
                held = [leg for p in sorted(pool) if p.parent.name == child for leg in trials[p]]
                try:
                    cal, _ = calibrate(fit, name, det, reference="file", max_lag_s=lag)
                except GaitError as exc:
                    print(f"{name} without {child}: {exc.one_line()}", file=sys.stderr)
                    continue
                add(cal_e, pooled_errors(held, CalibratedEvents(det, cal), lag))
                add(raw_e, pooled_errors(held, det, lag))
            results[name] = (cal_e, raw_e)
        print(table(f"Children: {title}", results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
