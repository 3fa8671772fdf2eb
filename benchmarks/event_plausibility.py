"""Event plausibility (issue #34): held-out sliding-foot walkers, stepping in place, and the real recordings.

    python benchmarks/event_plausibility.py [--real DIR] [--subjects S4,S6,S7] [--cadences 93,119,140] [--seed 202]

Prints to stdout:

1. Held-out simulated walkers without ``footContacts`` (``gait simulate --no-contacts``; their stance foot
   slides: :mod:`gaitcli.simulate`, the pelvis moves at a constant speed).  The thresholds of
   :mod:`gaitcli.events._plausibility` were looked at on S1 only; the default subjects are three other body
   models (Table VI leg lengths).  Per leg: accepted cycles, and how many start within 3 frames of a true
   initial contact (``heel_strike_frames`` of the ``.truth.json``), or whether the leg was rejected with the
   events reason.  The shares over legs: accepted at true contacts / rejected for its events / accepted at
   wrong times (the acceptance wants the last at 0).
2. Stepping in place built from the same walkers (:func:`gaitcli.simulate.stepping_in_place`): accepted and rejected cycles, and
   the reasons; ``leg``: the leg rejected as a whole (``LegCycles.rejected``).
3. The real recordings (``--real``): per trial and leg, the statistics the thresholds were derived from and the
   accepted cycles with and without the checks; then each kinematic detector's agreement with its second
   detector (``SECOND_DETECTOR``), as found and with its events half a cycle late.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import json
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from gaitcli.dataset import InputFile  # noqa: E402
from gaitcli.events import DETECTORS, SECOND_DETECTOR, forward_foot  # noqa: E402
from gaitcli.events._plausibility import (  # noqa: E402
    agreement_shares, contralateral_shares, stance_frames, stance_shares,
)
from gaitcli.events._velocity import foot_speed  # noqa: E402
from gaitcli.io import mvnx_writer  # noqa: E402
from gaitcli.pipeline import Pipeline  # noqa: E402
from gaitcli.simulate import mvnx_frames, simulate_trial, stepping_in_place, subject_cohort  # noqa: E402

TOLERANCE_FRAMES = 3


def write(trial, path: Path, contacts: bool) -> Path:
    header, frames = mvnx_frames(trial, contacts=contacts)
    mvnx_writer.write_mvnx(path, header, frames)
    return path


def held_out(args, root: Path) -> None:
    pipeline = Pipeline()
    print("## Held-out walkers with sliding stance feet, no footContacts\n")
    print("| trial | side | events | accepted | at a true contact (+-3 frames) | events failed their check |")
    print("|---|---|---|---|---|---|")
    legs = Counter()
    for subject in subject_cohort(args.subjects.split(",")):
        for cadence in (float(c) for c in args.cadences.split(",")):
            trial = simulate_trial(subject, cadence, n_cycles=args.cycles, seed=args.seed)
            path = write(trial, root / f"{trial.name}.mvnx", contacts=False)
            for lc in pipeline.analyse_file(InputFile(path, subject.label)):
                truth = np.asarray(getattr(trial, lc.leg.side).heel_strike_frames)
                rows = np.searchsorted(lc.leg.frame_index, truth)  # truth frames as rows of the leg
                starts = np.asarray([c.start for c in lc.accepted], dtype=int)
                near = np.abs(starts[:, None] - rows[None, :]).min(axis=1) <= TOLERANCE_FRAMES if starts.size else []
                events_rejected = not lc.checked.check.passed
                outcome = ("true" if starts.size and all(near) else "wrong" if starts.size else
                           "rejected" if events_rejected else "none")
                legs[outcome] += 1
                print(f"| {trial.name} | {lc.leg.side} | {lc.events.method} | {starts.size} | {int(np.sum(near))} | "
                      f"{events_rejected} |")
    total = sum(legs.values())
    print(f"\nlegs: {total}; every accepted cycle at a true contact: {legs['true']} ({100 * legs['true'] / total:.0f} %); "
          f"rejected for the events: {legs['rejected']} ({100 * legs['rejected'] / total:.0f} %); "
          f"accepted at wrong times: {legs['wrong']} ({100 * legs['wrong'] / total:.0f} %); "
          f"no cycles for another reason: {legs['none']}\n")


def stepping(args, root: Path) -> None:
    pipeline = Pipeline()
    print("## Stepping in place (simulated)\n")
    print("| trial | contacts | side | accepted | rejected | reasons | leg |")
    print("|---|---|---|---|---|---|---|")
    for subject in subject_cohort(args.subjects.split(",")):
        trial = stepping_in_place(simulate_trial(subject, 110.0, n_cycles=args.cycles, seed=args.seed))
        for contacts in (True, False):
            path = write(trial, root / f"{trial.name}_step_{int(contacts)}.mvnx", contacts=contacts)
            for lc in pipeline.analyse_file(InputFile(path, subject.label)):
                reasons = Counter(c.reason.split(":")[0] for c in lc.cycles if not c.accepted)
                print(f"| {trial.name} | {contacts} | {lc.leg.side} | {len(lc.accepted)} | "
                      f"{len(lc.cycles) - len(lc.accepted)} | {dict(reasons)} | {lc.rejected.split(':')[0] or '-'} |")
    print()


def real_files(args, root: Path) -> list[Path]:
    """The treadmill C3D and the children's walks (decompressed into ``root``) that exist."""
    base = Path(args.real)
    files = [base / "treadmill_si02_gaitalytics.c3d"]
    for gz in sorted(base.glob("biomechzoo_children/*/*.c3d.gz")):
        out = root / gz.name[:-3]
        out.write_bytes(gzip.decompress(gz.read_bytes()))
        files.append(out)
    files = [f for f in files if f.exists()]
    if not files:
        print(f"(no real recordings in {base})")
    return files


def agreement(files: list[Path]) -> None:
    """Per detector and its second detector: the per-leg median distance of the second's nearest contact (share
    of the cycle), the largest single cycle, and the same with every event of the first shifted half a cycle."""
    pipeline = Pipeline()
    medians, largest, shifted = defaultdict(list), defaultdict(float), defaultdict(list)
    for path in files:
        for leg in pipeline.legs(InputFile(path, path.stem), "both"):
            for name, second in SECOND_DETECTOR.items():
                first, other = DETECTORS[name](), DETECTORS[second]()
                if not (first.available(leg) and other.available(leg)):
                    continue
                events, theirs = first.detect(leg), other.detect(leg)
                share = np.abs(agreement_shares(events, theirs))
                if not share.size:
                    continue
                medians[name].append(float(np.median(share)))
                largest[name] = max(largest[name], float(share.max()))
                half = int(np.median(np.diff(events.heel_strikes))) // 2
                late = dataclasses.replace(events, heel_strikes=events.heel_strikes + half)
                shifted[name].append(float(np.median(np.abs(agreement_shares(late, theirs)))))
    print("## Real recordings: agreement with the second detector (share of the cycle)\n")
    print("| detector | second | legs | per-leg median | largest cycle | half a cycle later |")
    print("|---|---|---|---|---|---|")
    for name, values in medians.items():
        print(f"| {name} | {SECOND_DETECTOR[name]} | {len(values)} | {min(values):.3f}-{max(values):.3f} | "
              f"{largest[name]:.3f} | {min(shifted[name]):.3f}-{max(shifted[name]):.3f} |")
    print()


def real(files: list[Path]) -> None:
    if not files:
        return
    pipeline = Pipeline()
    print("## Real recordings: what the thresholds were derived from\n")
    print("| trial | side | events | stance share | stance foot speed | contralateral | excursion m | "
          "accepted before | accepted now | events check |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for path in files:
        item = InputFile(path, path.stem)
        legs = pipeline.legs(item, "both")
        unchecked = {leg.side: pipeline.analyse_leg(item, leg) for leg in legs}
        for lc in pipeline.analyse_file(item):
            leg, ev = lc.leg, lc.events
            other = next(o.events for o in unchecked.values() if o.leg.side != leg.side)
            share, contra = stance_shares(ev), contralateral_shares(ev, other)
            speed = foot_speed(leg)
            stance = stance_frames(ev, leg.n_frames)
            still = float(np.median(speed[stance])) if speed is not None and stance.any() else np.nan
            fwd = forward_foot(leg)
            exc = [float(np.ptp(fwd[c.start:c.end])) for c in lc.cycles]
            print(f"| {path.name} | {leg.side} | {ev.method} | {np.median(share) if share.size else np.nan:.2f} | "
                  f"{still:.3f} | {np.median(contra) if contra.size else np.nan:.2f} | "
                  f"{min(exc, default=np.nan):.2f}-{max(exc, default=np.nan):.2f} | "
                  f"{len(unchecked[leg.side].accepted)} | {len(lc.accepted)} | {lc.events_check()} |")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", default=str(ROOT.parent / "shared" / "data" / "real"))
    parser.add_argument("--subjects", default="S4,S6,S7")
    parser.add_argument("--cadences", default="93,119,140")
    parser.add_argument("--cycles", type=int, default=12)
    parser.add_argument("--seed", type=int, default=202)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        held_out(args, root)
        stepping(args, root)
        files = real_files(args, root)
        real(files)
        if files:
            agreement(files)


if __name__ == "__main__":
    main()
