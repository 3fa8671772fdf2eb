"""Accuracy of every kinematic event detector against force plates, file events and simulated truth.

    python benchmarks/events.py [--real DIR] [--sim-seed 101] [--sim-cycles 10] [--max-lag-ms 150] [--swing-scan]

Prints Markdown tables (the "Event detection" section of docs/validation.md) to stdout, progress to stderr.

Data
----
* Real C3D (``--real``, default ``../shared/data/real``): ``treadmill_si02_gaitalytics.c3d`` and every
  ``biomechzoo_children/*/*.c3d.gz`` (unpacked to a temporary folder).  The detectors see kinematics
  only: :func:`gaitcli.io.c3d.read_c3d` -> :func:`gaitcli.kinematics.leg_kinematics`; the reference
  events are read independently here: the ``EVENT`` section with ezc3d (times = 60 * minutes +
  seconds), and the force-plate events of :meth:`gaitcli.events.ForcePlateEvents.recording_events`
  (20 N, on the plates' 1 kHz time axis).
* Simulated MVNX without ``footContacts`` (as ``gait simulate DIR --no-contacts --subjects S6,S7
  --cadences 93,119,140 --cycles N --policy P --seed S [--pattern NAME --severity X]``) for each policy
  (linear = healthy, limit-cycle, sinusoid = abnormal) and every pattern of :mod:`gaitcli.sim_patterns`
  (linear policy, ``--sim-severity``, default 0.5); truth = ``heel_strike_frames`` / ``toe_off_frames``
  of the ``.truth.json`` beside each trial.  The seed (default 101) is not one the detectors were looked
  at on.  A table (:func:`swing_table`) shows, from the walker's own truth, why its contacts are
  hard to find, and ``--swing-scan`` (:func:`design_scan`) whether re-tuning the walker's terminal swing
  within Table II's model could place its contact at the foot's most forward point.

Metrics (per data set, reference, detector, side, event kind): each reference event is matched with
the nearest detected event within ``--max-lag-ms``; error = detected minus reference (negative =
early).  matched/total, mean, SD, mean absolute error (MAE), max |error| in ms, and % of the
reference events (unmatched count as misses) within 1 and 2 frames (10 ms steps at 100 Hz).

Calibration (acceptance on the treadmill trial): the split is fixed in advance at the middle of the
trial (half = reference events before / after the mid time); detectors always run on the whole
trial; offsets (:func:`gaitcli.events.calibrate_offsets`, per detector and side, heel strike and
toe-off separately) are estimated on one half and applied (:class:`gaitcli.events.OffsetEvents`,
rounded to frames) to the events of the other half, both ways.  For the children: leave one subject
out (offsets from the other five subjects' trials).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from gaitcli.errors import GaitError  # noqa: E402
from gaitcli.events import DETECTORS, KINEMATIC, OffsetEvents, calibrate_offsets, match_errors  # noqa: E402
from gaitcli.events._velocity import ground_velocity  # noqa: E402
from gaitcli.io.c3d import read_c3d  # noqa: E402
from gaitcli.io.mvnx import read_mvnx  # noqa: E402
from gaitcli.kinematics import leg_kinematics  # noqa: E402
from gaitcli.recording import SIDES  # noqa: E402

KINDS = (("heel_strike", "heel strike"), ("toe_off", "toe-off"))
POLICIES = ("linear", "limit-cycle", "sinusoid")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def ezc3d_file_events(path: Path) -> dict[tuple[str, str], np.ndarray]:
    """``Foot Strike``/``Foot Off`` times (s) of the C3D ``EVENT`` section, read with ezc3d directly."""
    import ezc3d

    params = ezc3d.c3d(str(path))["parameters"].get("EVENT", {})
    labels = list(params.get("LABELS", {}).get("value", []) or [])
    contexts = list(params.get("CONTEXTS", {}).get("value", []) or [])
    raw = np.asarray(params.get("TIMES", {}).get("value", []), dtype=float)
    if not labels:
        return {}
    pairs = raw.reshape(2, -1) if raw.ndim == 2 else raw.reshape(-1, 2).T  # flat: (minutes, seconds) pairs
    seconds = 60.0 * pairs[0] + pairs[1]
    kinds = {"foot strike": "heel_strike", "foot off": "toe_off"}
    out: dict[tuple[str, str], list] = {}
    for label, context, t in zip(labels, contexts, seconds):
        kind, side = kinds.get(label.strip().lower()), context.strip().lower()
        if kind and side in SIDES:
            out.setdefault((side, kind), []).append(t)
    return {k: np.sort(np.asarray(v)) for k, v in out.items()}


def real_trials(real: Path, tmp: Path) -> list[dict]:
    """Real C3D trials: {"name", "group", "subject", "legs", "reference": {source: events}}."""
    files = [(real / "treadmill_si02_gaitalytics.c3d", "treadmill", "SI02", "treadmill")]
    manifest = real / "biomechzoo_children" / "manifest.csv"
    conditions = {}
    if manifest.exists():
        with open(manifest, newline="") as fh:
            conditions = {Path(r["path"]).name: r["condition"] for r in csv.DictReader(fh)}
    for gz in sorted((real / "biomechzoo_children").glob("*/*.c3d.gz")):
        out = tmp / gz.name[: -len(".gz")]
        with gzip.open(gz, "rb") as src, open(out, "wb") as dst:
            shutil.copyfileobj(src, dst)
        files.append((out, "children", gz.parent.name, conditions.get(out.name, "")))
    trials = []
    for path, group, subject, condition in files:
        if not path.exists():
            log(f"skip {path}: not found")
            continue
        try:
            rec = read_c3d(path)
            legs = {side: leg_kinematics(rec, side) for side in SIDES}
        except GaitError as exc:
            log(f"skip {path.name}: {exc.one_line()}")
            continue
        reference = {"file": ezc3d_file_events(path), "forceplate": DETECTORS["forceplate"]().recording_events(rec)}
        trials.append({"name": path.name, "group": group, "subject": subject, "condition": condition, "legs": legs,
                       "reference": {k: v for k, v in reference.items() if v}, "rate": rec.meta.frame_rate_hz})
    return trials


def sim_groups(severity: float) -> list[tuple[str, str, object]]:
    """(group label, policy, pattern) of the simulated data: the three policies, then every pattern."""
    from gaitcli.sim_patterns import PATTERNS, parse_pattern

    groups = [(policy, policy, parse_pattern("healthy", 0.0)) for policy in POLICIES]
    return groups + [(f"{name} {severity:g}", "linear", parse_pattern(name, severity)) for name in PATTERNS[1:]]


def sim_trials(tmp: Path, seed: int, cycles: int, severity: float) -> list[dict]:
    from gaitcli.simulate import simulate_dataset

    trials = []
    for label, policy, pattern in sim_groups(severity):
        paths = simulate_dataset(tmp / label.replace(" ", "_"), subjects=["S6", "S7"], cadences=[93, 119, 140],
                                 n_cycles=cycles, policy=policy, contacts=False, seed=seed, pattern=pattern)
        for path in paths:
            rec = read_mvnx(path)
            truth = json.loads(Path(str(path).replace(".mvnx", ".truth.json")).read_text())
            legs = {side: leg_kinematics(rec, side) for side in SIDES}
            ref = {(side, kind): legs[side].time_s[np.asarray(truth[side][f"{kind}_frames"], dtype=int)]
                   for side in SIDES for kind, _ in KINDS}
            trials.append({"name": path.name, "group": label, "subject": truth["subject"], "legs": legs,
                           "reference": {"truth": ref}, "rate": rec.meta.frame_rate_hz})
        log(f"simulated {label}: {len(paths)} trials")
    return trials


def swing_table(seed: int, cycles: int, severity: float) -> list[str]:
    """Why the simulated contacts are hard: the walker's terminal swing and leg alternation, from its own truth.

    Per group (the trials of :func:`sim_trials`, simulated again in memory), over the Table II cycles of both
    legs (phase-1 start to phase-1 start, the truth's heel strikes): where in the cycle the ankle is furthest
    forward of the hip (after the phase-3 start), how long before the contact that is, how fast the knee
    extends (60 -> 10 deg), how much the hip extends between that point and the contact, the ankle's height
    above the walker's ground ``r2^0`` at that point and its lowest height during the knee extension before
    it (a floor the foot reached at its most forward point would be crossed there first), and where the
    right leg's contact falls in the left's cycle (50 % in walking).  Also the knee flexion at contact, the
    ankle's descent over the 2 frames after its most forward point (near the contact posture the ankle moves
    almost only forward and back relative to the hip, so a contact within 2 frames of that point needs the
    ankle within about this distance of ``r2^0`` there) and the share of contacts that come within 2 frames
    of it (a ceiling for detectors of the most forward point, ``zeni`` and ``height``).  Median (min-max).
    """
    lines = ["| data | ankle most forward, % of cycle | most forward -> contact (ms) | contacts <= 2 frames after the "
             "most forward point (%) | knee extension 60 -> 10 deg (ms) | knee flexion at contact (deg) | hip "
             "extension after most forward (deg) | ankle above ground at most forward (cm) | its descent over the "
             "next 2 frames (mm) | lowest ankle during the knee extension before it (cm) | right contact, % of the "
             "left cycle |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, policy, pattern in sim_groups(severity):
        vals = _swing_values(policy, pattern, seed, cycles)

        def cell(key: str, fmt: str = ".0f") -> str:
            v = vals[key]
            return f"{np.median(v):{fmt}} ({np.min(v):{fmt}}-{np.max(v):{fmt}})" if v else "-"

        near = 100.0 * np.mean(np.asarray(vals["lead_frames"]) <= 2)
        lines.append(f"| {label} | {cell('pos')} | {cell('lead')} | {near:.0f} | {cell('ext')} | {cell('knee_ic', '.1f')} "
                     f"| {cell('hip')} | {cell('top', '.1f')} | {cell('drop', '.1f')} | {cell('dip', '.1f')} "
                     f"| {cell('alt')} |")
    return lines


def _swing_values(policy, pattern, seed: int, cycles: int, design=None, cadences=(93, 119, 140)) -> dict[str, list]:
    """Per-cycle terminal-swing values of :func:`swing_table` for S6 and S7 (both legs), from the truth."""
    from gaitcli.simulate import DESIGN, foot_position, simulate_trial

    vals: dict[str, list] = {k: [] for k in ("pos", "lead", "lead_frames", "ext", "knee_ic", "hip", "top", "drop",
                                             "dip", "alt", "hip_peak")}
    for subject in ("S6", "S7"):
        for cadence in cadences:
            trial = simulate_trial(subject, cadence, n_cycles=cycles, policy=policy, seed=seed, pattern=pattern,
                                   design=design or DESIGN)
            links = (trial.subject.upper_leg_m, trial.subject.lower_leg_m)
            for s in (trial.left, trial.right):
                r, ground, p3 = foot_position(s.x, *links), s.ground_height_m, s.phase3_frames
                for a, b in zip(s.heel_strike_frames[:-1], s.heel_strike_frames[1:]):
                    start = p3[(p3 > a) & (p3 < b)]
                    if not start.size:
                        continue
                    f3 = int(start[0])
                    top = f3 + int(np.argmax(r[f3:b + 1, 0]))
                    knee = s.knee_flexion_deg[f3:b + 1]
                    below60, below10 = np.flatnonzero(knee < 60), np.flatnonzero(knee < 10)
                    if below60.size and below10.size:
                        vals["ext"].append(1000.0 * (below10[0] - below60[0]) / trial.rate_hz)
                    vals["pos"].append(100.0 * (top - a) / (b - a))
                    vals["lead"].append(1000.0 * (b - top) / trial.rate_hz)
                    vals["lead_frames"].append(b - top)
                    vals["knee_ic"].append(s.knee_flexion_deg[b])
                    vals["drop"].append(1000.0 * (r[top, 1] - r[min(top + 2, b), 1]))
                    vals["hip_peak"].append(100.0 * int(np.argmax(s.hip_flexion_deg[a:b + 1])) / (b - a))
                    vals["hip"].append(s.hip_flexion_deg[top] - s.hip_flexion_deg[b])
                    vals["top"].append(100.0 * (r[top, 1] - ground))
                    vals["dip"].append(100.0 * (r[f3:top + 1, 1].min() - ground))
            lh, rh = trial.left.heel_strike_frames, trial.right.heel_strike_frames
            for a, b in zip(lh[:-1], lh[1:]):
                inside = rh[(rh >= a) & (rh < b)]
                if inside.size:
                    vals["alt"].append(100.0 * (inside[0] - a) / (b - a))
    return vals


#: Terminal-swing designs of :func:`design_scan`: (phase-3 gain factor c_3, phase-3 knee target q2*_3 in deg
#: (minus the knee flexion; Table II: 0), maximum knee flexion x2^min in deg).  The first is the default.
SCAN_DESIGNS = ((5.6923, -5.0, 65.0), (5.6923, 0.0, 65.0), (4.0, -5.0, 65.0), (4.0, -10.0, 65.0), (3.0, -5.0, 65.0),
                (3.0, 0.0, 65.0), (3.5, -7.5, 70.0), (3.0, -10.0, 72.0), (2.0, -5.0, 65.0))


def design_scan(seed: int, cycles: int) -> list[str]:
    """Can the walker's own terminal swing put its contact at the foot's most forward point?

    The healthy walker (linear policy) with phase 3 changed as in :data:`SCAN_DESIGNS` (everything else,
    Table II's rows and end conditions, the policy and the cadence calibration, as in the default), S6 and
    S7 at 93, 119 and 140 spm, both legs: the share of cycles whose contact comes within 2 frames of the
    ankle's most forward point, with the knee 0-5 deg flexed at contact (normal gait), and with it more
    than 10 deg flexed (the ankle crossed ``r2^0`` during the knee extension: a trip).
    """
    from dataclasses import replace

    from gaitcli.simulate import DESIGN, HEALTHY, SimulationError

    def pct(mask: np.ndarray) -> str:
        return f"{100.0 * np.mean(mask):.0f}"

    lines = ["| c_3 | knee target q2*_3 (deg) | x2^min (deg) | cycles | most forward <= 2 frames before contact (%) "
             "| knee 0-5 deg at contact (%) | both (%) | knee > 10 deg at contact (%) | knee flexion at contact (deg) "
             "| most forward -> contact (frames) | hip flexion peak, % of cycle |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c3, knee, kmax in SCAN_DESIGNS:
        design = replace(DESIGN, phase_gain=(*DESIGN.phase_gain[:2], c3), knee_max_flexion_deg=kmax,
                         target_deg=(*DESIGN.target_deg[:2], (DESIGN.target_deg[2][0], knee)))
        head = f"| {c3:g} | {knee:g} | {kmax:g} |"
        try:
            vals = _swing_values("linear", HEALTHY, seed, cycles, design=design)
        except SimulationError as exc:
            reason = exc.message.split(": ")[-1].split(";")[0]  # e.g. "cycle 1 phase 1 ends on its first frame (...)"
            lines.append(f"{head} does not walk: {reason} |" + " - |" * 7)
            continue
        lead, kic = np.asarray(vals["lead_frames"]), np.asarray(vals["knee_ic"])
        near, normal = lead <= 2, (kic >= 0.0) & (kic <= 5.0)
        lines.append(f"{head} {lead.size} | {pct(near)} | {pct(normal)} | {pct(near & normal)} | {pct(kic > 10.0)} | "
                     f"{np.median(kic):.1f} ({kic.min():.1f}-{kic.max():.1f}) | {np.median(lead):.0f} "
                     f"({lead.min()}-{lead.max()}) | {np.median(vals['hip_peak']):.0f} |")
    return lines


def detectors() -> dict[str, object]:
    return {name: DETECTORS[name]() for name in KINEMATIC}


def errors_of(trials, detector, source, side, kind, max_lag_s, window=None):
    """(errors in s of matched events, number of reference events, frame period) over trials."""
    errs, total, period = [], 0, None
    for trial in trials:
        leg = trial["legs"][side]
        ref = trial["reference"].get(source, {}).get((side, kind))
        if ref is None or not detector.available(leg):
            continue
        if window is not None:
            lo, hi = window(trial)
            ref = ref[(ref >= lo) & (ref < hi)]
        events = detector.detect(leg)
        detected = leg.time_s[events.heel_strikes if kind == "heel_strike" else events.toe_offs]
        e = match_errors(detected, ref, max_lag_s)
        errs.extend(e)
        total += ref.size
        period = 1.0 / trial["rate"]
    return np.asarray(errs, dtype=float), total, period


def row(label: str, errs: np.ndarray, total: int, period: float | None) -> str:
    ok = errs[np.isfinite(errs)]
    if ok.size == 0 or period is None:
        return f"| {label} | 0/{total} | - | - | - | - | - | - |"
    ms = 1000.0 * ok
    tol = 1e-6
    w1 = 100.0 * np.sum(np.abs(ok) <= period + tol) / total
    w2 = 100.0 * np.sum(np.abs(ok) <= 2 * period + tol) / total
    return (f"| {label} | {ok.size}/{total} | {ms.mean():.1f} | {ms.std(ddof=1) if ms.size > 1 else 0.0:.1f} | "
            f"{np.abs(ms).mean():.1f} | {np.abs(ms).max():.1f} | {w1:.0f} | {w2:.0f} |")


HEADER = ("| detector, side, event | matched | mean (ms) | SD (ms) | MAE (ms) | max abs (ms) | within 1 frame (%) "
          "| within 2 frames (%) |\n|---|---|---|---|---|---|---|---|")


def accuracy_table(trials, source, max_lag_s, dets, window=None) -> list[str]:
    lines = [HEADER]
    for name, det in dets.items():
        for side in SIDES:
            for kind, label in KINDS:
                errs, total, period = errors_of(trials, det, source, side, kind, max_lag_s, window)
                if total:
                    lines.append(row(f"{name}, {side}, {label}", errs, total, period))
    return lines


def treadmill_calibration(trial, max_lag_s, dets) -> tuple[list[str], dict]:
    """Calibrate on one half of the trial, evaluate on the other, both ways (file events)."""
    times = trial["legs"]["left"].time_s
    mid = 0.5 * (times[0] + times[-1])
    halves = {"first": (times[0] - 1.0, mid), "second": (mid, times[-1] + 1.0)}
    lines = ["| detector, side, event | calibrated on | offset (ms) | evaluated on | matched | mean (ms) | SD (ms) | "
             "MAE (ms) | max abs (ms) | within 1 frame (%) | within 2 frames (%) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    summary: dict = {}
    for name, det in dets.items():
        for cal, other in (("first", "second"), ("second", "first")):
            offsets = calibrate_offsets(trial["legs"].values(), {name: det}, max_lag_s=max_lag_s, source="file",
                                        window_s=halves[cal])
            corrected = OffsetEvents(det, {side: offsets[(name, side)] for side in SIDES if (name, side) in offsets})
            for side in SIDES:
                for kind, label in KINDS:
                    errs, total, period = errors_of([trial], corrected, "file", side, kind, max_lag_s,
                                                    window=lambda _t, w=halves[other]: w)
                    off = offsets.get((name, side))
                    off_ms = 1000.0 * (off.heel_strike_s if kind == "heel_strike" else off.toe_off_s) if off else 0.0
                    body = row("x", errs, total, period).split("|")[2:-1]
                    lines.append(f"| {name}, {side}, {label} | {cal} half | {off_ms:.1f} | {other} half |"
                                 + "|".join(body) + "|")
                    ok = errs[np.isfinite(errs)] * 1000.0
                    summary[(name, side, kind, cal)] = (np.abs(ok).mean() if ok.size else np.nan,
                                                        ok.mean() if ok.size else np.nan, ok.size, total)
    return lines, summary


def children_loso(trials, max_lag_s, dets) -> list[str]:
    """Leave one subject out: offsets from the other subjects' file events, errors on the held-out subject."""
    lines = [HEADER]
    subjects = sorted({t["subject"] for t in trials})
    for name, det in dets.items():
        for side in SIDES:
            for kind, label in KINDS:
                errs, total, period = [], 0, None
                for held in subjects:
                    train = [leg for t in trials if t["subject"] != held for leg in t["legs"].values()]
                    test = [t for t in trials if t["subject"] == held]
                    offsets = calibrate_offsets(train, {name: det}, max_lag_s=max_lag_s, source="file")
                    corrected = OffsetEvents(det, {s: offsets[(name, s)] for s in SIDES if (name, s) in offsets})
                    e, n, p = errors_of(test, corrected, "file", side, kind, max_lag_s)
                    errs.extend(e)
                    total += n
                    period = p or period
                if total:
                    lines.append(row(f"{name}, {side}, {label}", np.asarray(errs), total, period))
    return lines


def foot_physics(trials, source) -> tuple[float, float, float]:
    """Why detectors succeed or fail: median and 90th percentile over stance frames of the forward speed
    relative to the ground of the slower of heel and toe (fraction of walking speed; ground = 0 overground,
    the belt (:func:`ground_velocity`) on the treadmill), its median over the 100 ms before each heel
    strike (a foot still in the air should be fast), and the median lead (ms) of the foot's most
    forward position relative to the pelvis over the reference heel strike (Zeni's event)."""
    slip, lead, before = [], [], []
    for trial in trials:
        for side, leg in trial["legs"].items():
            ref = trial["reference"].get(source, {})
            hs, to = ref.get((side, "heel_strike")), ref.get((side, "toe_off"))
            if hs is None or to is None or leg.foot_rel is None or leg.pelvis_fwd is None:
                continue
            points = [leg.foot_rel[:, 0]] + ([leg.toe_rel[:, 0]] if leg.toe_rel is not None else [])
            vs = np.stack([np.gradient(leg.pelvis_fwd + p, 1.0 / leg.rate_hz) for p in points])
            ground = ground_velocity(vs) if trial["group"] == "treadmill" else 0.0  # the belt, or the floor at rest
            walk = abs(np.median(np.gradient(leg.pelvis_fwd, 1.0 / leg.rate_hz)) - ground)
            v = np.abs(vs - ground).min(axis=0)  # the slower of heel and toe: the one on the ground
            rows_hs = np.round((hs - leg.time_s[0]) * leg.rate_hz).astype(int)
            rows_to = np.round((to - leg.time_s[0]) * leg.rate_hz).astype(int)
            for h in rows_hs:
                later = rows_to[rows_to > h]
                if later.size and 0 < h and later[0] < leg.n_frames:
                    slip.extend(v[h:later[0]] / walk)
                lo = h - int(0.5 * leg.rate_hz)
                if lo >= 0 and h < leg.n_frames:
                    lead.append((np.argmax(leg.foot_rel[lo:h + 1, 0]) - (h - lo)) / leg.rate_hz)
                    before.extend(v[h - int(round(0.1 * leg.rate_hz)):h] / walk)
    slip = np.asarray(slip)
    return (float(np.median(slip)), float(np.percentile(slip, 90)), float(np.median(before)),
            1000.0 * float(np.median(lead)))


def sim_summary(sims, labels, dets) -> list[str]:
    """% of the simulated initial contacts within 1 and 2 frames of the truth, per group, detector and side."""
    out = []
    for frames in (2, 1):
        out += [f"#### Simulated initial contacts within {frames} frame{'s' if frames > 1 else ''} of the truth "
                "(% of contacts: both sides, left / right)", "",
                "| data | " + " | ".join(dets) + " |", "|---|" + "---|" * len(dets)]
        for label in labels:
            group = [t for t in sims if t["group"] == label]
            cells = []
            for det in dets.values():
                hits, totals = [], []
                for side in SIDES:
                    errs, n, period = errors_of(group, det, "truth", side, "heel_strike", 0.4)
                    ok = errs[np.isfinite(errs)]
                    hits.append(int(np.sum(np.abs(ok) <= frames * period + 1e-6)) if period else 0)
                    totals.append(n)
                pcts = [f"{100.0 * h / n:.0f}" if n else "-" for h, n in zip(hits, totals)]
                both = f"{100.0 * sum(hits) / sum(totals):.0f}" if sum(totals) else "-"
                cells.append(f"{both} ({' / '.join(pcts)})")
            out.append(f"| {label} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--real", type=Path, default=ROOT.parent / "shared" / "data" / "real")
    parser.add_argument("--sim-seed", type=int, default=101)
    parser.add_argument("--sim-cycles", type=int, default=10)
    parser.add_argument("--max-lag-ms", type=float, default=150.0)
    parser.add_argument("--sim-severity", type=float, default=0.5, help="severity of the simulated patterns")
    parser.add_argument("--no-sim", action="store_true", help="skip the simulated trials")
    parser.add_argument("--no-real", action="store_true", help="skip the real C3D trials")
    parser.add_argument("--swing-scan", action="store_true",
                        help="add the terminal-swing design scan (design_scan, about 2 min more)")
    args = parser.parse_args(argv)
    lag = args.max_lag_ms / 1000.0
    dets = detectors()
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        trials = [] if args.no_real else real_trials(args.real, Path(tmp))
        treadmill = [t for t in trials if t["group"] == "treadmill"]
        children = [t for t in trials if t["group"] == "children"]
        log(f"real trials: {len(treadmill)} treadmill, {len(children)} children")
        straight = [t for t in children if t["condition"] == "Straight"]
        turns = [t for t in children if t["condition"] == "Turn"]
        for title, group in (("Treadmill (SI02)", treadmill),
                             (f"Children overground, straight walks (biomechzoo, {len(straight)} trials)", straight),
                             (f"Children overground, 90 deg turns (biomechzoo, {len(turns)} trials)", turns)):
            for source in ("file", "forceplate"):
                if any(source in t["reference"] for t in group):
                    against = "file events" if source == "file" else "force plates"
                    out += [f"#### {title}: uncalibrated, against {against}",
                            "", *accuracy_table(group, source, lag, dets), ""]
        if treadmill:
            lines, _ = treadmill_calibration(treadmill[0], lag, dets)
            out += ["#### Treadmill (SI02): calibrated on one half, evaluated on the other (file events)", "",
                    *lines, ""]
        if children:
            out += ["#### Children: leave-one-subject-out calibration (file events)", "",
                    *children_loso(children, lag, dets), ""]
        physics = [("treadmill SI02 (file events)", treadmill, "file"),
                   ("children (file events)", children, "file")]
        if not args.no_sim:
            sims = sim_trials(Path(tmp) / "sim", args.sim_seed, args.sim_cycles, args.sim_severity)
            labels = [label for label, _, _ in sim_groups(args.sim_severity)]
            physics += [(f"simulated {g} (truth)", [t for t in sims if t["group"] == g], "truth") for g in labels]
            for label in labels:
                group = [t for t in sims if t["group"] == label]
                what = f"policy {label}" if label in POLICIES else f"pattern {label} (linear policy)"
                out += [f"#### Simulated MVNX without footContacts, {what} (seed {args.sim_seed}, "
                        f"{len(group)} trials, 120 Hz)", "", *accuracy_table(group, "truth", 0.4, dets), ""]
            out += sim_summary(sims, labels, dets)
        out += ["#### Foot kinematics around contact (why the detectors work or fail)", "",
                "| data | stance foot speed / walking speed, median | 90th percentile | in the 100 ms before the heel "
                "strike, median | foot most forward, ms before the heel strike (median) |", "|---|---|---|---|---|"]
        for label, group, source in physics:
            if group:
                med, p90, pre, lead = foot_physics(group, source)
                out.append(f"| {label} | {med:.2f} | {p90:.2f} | {pre:.2f} | {-lead:.0f} |")
        out.append("")
        if not args.no_sim:
            out += [f"#### Simulated swing and leg alternation (seed {args.sim_seed}; both legs, Table II cycles)", "",
                    *swing_table(args.sim_seed, args.sim_cycles, args.sim_severity), ""]
        if args.swing_scan:
            out += [f"#### Terminal-swing designs of the healthy walker (seed {args.sim_seed}; S6, S7 at 93, 119, 140 "
                    "spm; both legs)", "", *design_scan(args.sim_seed, args.sim_cycles), ""]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
