"""Clinical validity of the APD label on a held-out cohort recorded as clinics record (issue #18).

    python benchmarks/clinical_validity.py [--quick] [--seed 0] [--jobs 2] [--paper] [--out FILE.json]

One command, seeded.  For each reference policy (linear, limit-cycle):

* reference: S1-S5 of Table VI (``--ref-subjects N``: S1..S7, then leg lengths drawn within Table VI's
  range) x 5 cadences (93-140 spm) x 8 cycles, 0.5 deg angle noise, written as
  MVNX and read back through the package's pipeline (footContacts heel strikes, Table II phases from
  the angles, Savitzky-Golay u), trained as ``gait train`` does (left leg, as the demo);
* held-out healthy cohort (never seen in training, acceptance split fixed before any tuning):
  subjects with random leg lengths (thigh 0.33-0.50 m, shank 0.34-0.50 m: the reference spans
  0.377-0.451 / 0.389-0.442), one self-selected cadence in 85-135 spm, 10-20 cycles, 0.5 deg noise,
  random heading, a third on a treadmill (no pelvis progression); a second trial 20-35 % faster or
  slower for case (b);
* held-out pathological cohort: the simulator's patterns that change the nullspace policy
  (:mod:`gaitcli.sim_patterns`: crouch, stiff-knee, hemiparetic with its right leg healthy, which
  counts as healthy; mild = severity 0.5, severe = 1.0) and a mild and a severe departure of the
  policy itself (sinusoid policy blended with the healthy one, and pure);
* task-only patterns (equinus, short-step: they change the task targets and the contact, not the
  policy), reported apart: the APD compares nullspace policies and is not meant to see them.

Both legs of every subject are scored against the left-leg model: (a) from the first trial only,
(b) from both trials.  Methods (each a row of the table):

* ``paper`` (with ``--paper``): Algorithm 2 on every phase (Step 1 + Eq. 10), limit ``exp(mean + 2 SD)`` of the LOSO APDs
  of whole training recordings (gaitcli before issue #18);
* ``valid``: :func:`gaitcli.scoring.score_subject` (the cohort constraint in every phase, a 5 %
  prediction limit from training subjects cut to the recording's cycles and speeds; cycles slower or
  faster than every training cycle left out, and the leg not assessable when fewer than 3 per phase
  remain: :func:`gaitcli.scoring.assessment_problem`);
* ROC AUC of the APD (of ``valid``) against the linear and RBF template differences.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import multiprocessing as mp
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np

from benchmarks._algorithm2 import paper_reference
from gaitcli.dataset import InputFile
from gaitcli.identifiability import speed_spread
from gaitcli.learning import Step1Options
from gaitcli.model import ReferenceModel
from gaitcli.pipeline import Pipeline
from gaitcli.samples import Samples, collect_samples
from gaitcli.bands import KinematicReference
from gaitcli.model import cycle_set
from gaitcli.scoring import assessment_problem, kinematic_deviation, score_subject
from gaitcli.sim_patterns import Pattern
from gaitcli.simulate import (
    DESIGN,
    HEALTHY,
    SimulationError,
    SinusoidPolicy,
    Subject,
    _simulate_batch,
    make_constraints,
    make_policy,
    subject_cohort,
    write_trial,
)

REF_CADENCES = (93.0, 106.0, 119.0, 129.0, 140.0)
NOISE_DEG = 0.5


@dataclass(frozen=True)
class BlendPolicy:
    """``(1 - w) healthy + w sinusoid``: a milder departure from the healthy policy."""

    healthy: object
    weight: float = 0.5
    sinusoid: SinusoidPolicy = SinusoidPolicy()
    name: str = field(default="blend", init=False)

    def __call__(self, X):
        return (1.0 - self.weight) * self.healthy(X) + self.weight * self.sinusoid(X)

    def params(self) -> dict:
        return {"name": self.name, "weight": self.weight, "healthy": self.healthy.params(),
                "sinusoid": self.sinusoid.params()}


def clinical_patterns(healthy) -> dict[str, tuple[object, Pattern, int, bool]]:
    """Pathological groups: name -> (policy, simulator pattern, draw weight, changes the policy).

    Any (policy, pattern) pair works; ``hemiparetic`` affects the left leg only (the right leg is the
    healthy walker's and counts as healthy).
    """
    out = {}
    for name in ("crouch", "stiff-knee", "hemiparetic"):
        for sev, tag in ((0.5, "mild"), (1.0, "severe")):
            out[f"{name} {tag}"] = (healthy, Pattern(name, sev, "left" if name == "hemiparetic" else None), 2, True)
    out["policy severe"] = (SinusoidPolicy(), HEALTHY, 2, True)
    out["policy mild"] = (BlendPolicy(healthy, 0.5), HEALTHY, 2, True)
    for name in ("equinus", "short-step"):
        out[f"{name} severe (task only)"] = (healthy, Pattern(name, 1.0), 1, False)
    return out


def config(quick: bool) -> dict:
    if quick:
        return dict(n_healthy=6, n_patho=5, ref_cycles=6, step1=dict(n_rbf=(30,), max_samples=800), n_boot=50)
    return dict(n_healthy=30, n_patho=20, ref_cycles=8, step1=dict(n_rbf=(20, 40), max_samples=1000), n_boot=100)


# ----------------------------------------------------------------------------- cohorts
def heldout_specs(rng: np.random.Generator, n_healthy: int, n_patho: int, patterns: dict) -> list[dict]:
    """The held-out subjects (drawn once from the seed, before anything is scored)."""
    out = []
    names = [n for n in patterns if patterns[n][3]]
    weights = np.array([patterns[n][2] for n in names], float)
    task_only = [n for n in patterns if not patterns[n][3]]
    n_task = len(task_only) * 2
    for i in range(n_healthy + n_patho + n_task):
        if i < n_healthy:
            group = "healthy"
        elif i < n_healthy + n_patho:  # every policy pattern at least once, then drawn by weight
            j = i - n_healthy
            group = names[j] if j < len(names) else names[rng.choice(len(names), p=weights / weights.sum())]
        else:
            group = task_only[(i - n_healthy - n_patho) % len(task_only)]
        c1 = float(np.round(rng.uniform(85, 135), 1))
        up = c1 * (1 + rng.uniform(0.20, 0.35)) <= 140.0 and (c1 < 100 or rng.random() < 0.5)
        c2 = float(np.round(c1 * (1 + rng.uniform(0.20, 0.35)) if up else c1 / (1 + rng.uniform(0.20, 0.35)), 1))
        out.append(dict(label=f"{'H' if group == 'healthy' else 'P'}{i:02d}", group=group,
                        L=(float(np.round(rng.uniform(0.33, 0.50), 3)), float(np.round(rng.uniform(0.34, 0.50), 3))),
                        cadences=(c1, c2), cycles=(int(rng.integers(10, 21)), int(rng.integers(10, 21))),
                        heading=float(rng.uniform(0, 360)), treadmill=bool(rng.random() < 1 / 3),
                        seed=int(rng.integers(1 << 30))))
    return out


def simulate(specs, policy_of: Callable, n_cycles_of: Callable, pattern_of: Callable = lambda s: HEALTHY) -> list:
    """Trials for ``specs`` grouped by policy and pattern (one vectorised batch per policy, pattern, cycle count)."""
    batches: dict = {}
    for j, s in enumerate(specs):
        batches.setdefault((policy_of(s), pattern_of(s), n_cycles_of(s)), []).append(j)
    out = [None] * len(specs)
    cons = make_constraints("joint", 0.0)
    for (pol, pat, n), idx in batches.items():
        try:
            trials = _simulate_batch([specs[j]["sim"] for j in idx], n_cycles=n, policy=pol, constraints=cons,
                                     rate_hz=120.0, design=DESIGN, pattern=pat)
        except SimulationError:  # one walker that cannot walk: simulate one by one and skip it
            trials = []
            for j in idx:
                try:
                    trials += _simulate_batch([specs[j]["sim"]], n_cycles=n, policy=pol, constraints=cons,
                                              rate_hz=120.0, design=DESIGN, pattern=pat)
                except SimulationError:
                    trials.append(None)
        for j, t in zip(idx, trials):
            out[j] = t
    return out


def to_samples(trial, tmp: Path, *, heading: float, treadmill: bool, noise_seed: int, sides=("left", "right")):
    """Write an MVNX file and read it back through the pipeline: ``{side: Samples}``."""
    if treadmill:
        trial = replace(trial, walking_speed_m_s=0.0)
    path = tmp / trial.subject.label / f"{trial.name}_{noise_seed}.mvnx"
    write_trial(replace(trial, seed=noise_seed), path, noise_sd=NOISE_DEG, heading_deg=heading)
    item = InputFile(path, trial.subject.label)
    legs = Pipeline().analyse_file(item, "both")
    return {lc.leg.side: collect_samples([lc]) for lc in legs if lc.leg.side in sides}


def concat(parts: list[Samples]) -> Samples | None:
    """One leg's samples of several trials (None when no trial has any: every cycle rejected)."""
    parts = [p for p in parts if p is not None and p.n]
    if not parts:
        return None
    off, cyc = 0, []
    for p in parts:
        cyc.append(p.cycle - p.cycle.min() + off)
        off = int(cyc[-1].max()) + 1
    return Samples(np.concatenate([p.X for p in parts]), np.concatenate([p.U for p in parts]),
                   np.zeros(sum(p.n for p in parts), int), np.concatenate([p.side for p in parts]),
                   np.concatenate([p.phase for p in parts]), np.concatenate(cyc), (parts[0].subjects[0],),
                   np.concatenate([p.interior_mask() for p in parts]), parts[0].rate_hz)


# ----------------------------------------------------------------------------- methods
def auc(neg, pos) -> float:
    """ROC AUC: P(pathological > healthy), ties count half."""
    neg, pos = np.asarray(neg, float), np.asarray(pos, float)
    neg, pos = neg[np.isfinite(neg)], pos[np.isfinite(pos)]
    if not neg.size or not pos.size:
        return float("nan")
    gt = (pos[:, None] > neg[None, :]).mean()
    eq = (pos[:, None] == neg[None, :]).mean()
    return float(gt + 0.5 * eq)


# ----------------------------------------------------------------------------- one reference
def reference_subjects(n: int, seed: int) -> list[Subject]:
    """The reference cohort: Table VI's S1..S7 in order, then leg lengths drawn within Table VI's range."""
    table = list(subject_cohort())
    lo = np.min([[s.upper_leg_m, s.lower_leg_m] for s in table], axis=0)
    hi = np.max([[s.upper_leg_m, s.lower_leg_m] for s in table], axis=0)
    rng = np.random.default_rng([seed, 19])
    extra = [Subject(f"R{i:02d}", *np.round(rng.uniform(lo, hi), 3)) for i in range(max(0, n - len(table)))]
    return (table + extra)[:n]


def run_reference(ref_policy: str, seed: int, quick: bool, smoothing_s: float = 0.1, with_paper: bool = True,
                  ref_subjects: int = 5, patterns_fn: Callable = clinical_patterns) -> dict:
    cfg = config(quick)
    t0 = time.perf_counter()
    healthy = make_policy(ref_policy)
    patterns = patterns_fn(healthy)
    rng = np.random.default_rng([seed, 18])
    specs = heldout_specs(rng, cfg["n_healthy"], cfg["n_patho"], patterns)
    log = lambda m: print(f"[{ref_policy} {time.perf_counter() - t0:6.0f} s] {m}", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as tmpd, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tmp = Path(tmpd)
        # reference cohort
        ref_specs = [dict(sim=(s, c, seed * 1000 + j)) for j, (s, c) in
                     enumerate((s, c) for s in reference_subjects(ref_subjects, seed) for c in REF_CADENCES)]
        ref_trials = simulate(ref_specs, lambda s: healthy, lambda s: cfg["ref_cycles"])
        ref = [to_samples(t, tmp / "ref", heading=0.0, treadmill=False, noise_seed=seed * 1000 + j,
                          sides=("left",))["left"] for j, t in enumerate(ref_trials)]
        by_subject = {}
        for t, smp in zip(ref_trials, ref):
            by_subject.setdefault(t.subject.label, []).append(smp)
        parts = [concat(v) for _, v in sorted(by_subject.items())]
        names = sorted(by_subject)
        S_ref = Samples(np.concatenate([p.X for p in parts]), np.concatenate([p.U for p in parts]),
                        np.concatenate([np.full(p.n, i) for i, p in enumerate(parts)]),
                        np.concatenate([p.side for p in parts]), np.concatenate([p.phase for p in parts]),
                        np.concatenate([p.cycle + 100000 * i for i, p in enumerate(parts)]), tuple(names),
                        np.concatenate([p.interior_mask() for p in parts]), parts[0].rate_hz)
        log(f"reference simulated ({S_ref.n_cycles()} cycles)")
        model = ReferenceModel(step1=Step1Options(**cfg["step1"]), side="left", smoothing_s=smoothing_s).fit(S_ref)
        kin = model.kinematic_  # the same training cycles as one cohort mean: the plain template of clinics
        template = KinematicReference(speed_matched=False).fit(kin.curves_, kin.starts_, kin.cadence_, kin.leg_,
                                                               kin.legs_)
        paper = paper_reference(model, S_ref) if with_paper else None
        paper_thr = paper.threshold if with_paper else float("nan")
        log(f"trained; cohort constraints (deg) {[round(c.theta_deg, 1) for c in model.constraint_.values()]}")
        # held-out cohort: trial 1 and trial 2 per subject; left/right policy per pattern
        sims = []
        for s in specs:
            subj = Subject(s["label"], *s["L"])
            pol, pat = (healthy, HEALTHY) if s["group"] == "healthy" else patterns[s["group"]][:2]
            for t in (0, 1):
                sims.append(dict(spec=s, trial=t, pol=pol, pat=pat, sim=(subj, s["cadences"][t], s["seed"] + t)))
        trials = simulate(sims, lambda x: x["pol"], lambda x: x["spec"]["cycles"][x["trial"]], lambda x: x["pat"])
        log("held-out cohort simulated")
        data = {(x["spec"]["label"], x["trial"]): tr for x, tr in zip(sims, trials)}
        legs = []
        for s in specs:
            per_trial = [None if data[(s["label"], t)] is None else
                         to_samples(data[(s["label"], t)], tmp / "test", heading=s["heading"],
                                    treadmill=s["treadmill"], noise_seed=s["seed"] + 7 + t) for t in (0, 1)]
            # a pattern that leaves this reference's policy as it is changes the task only (stiff-knee and
            # hemiparetic scale a gain, which a limit cycle does not have)
            task_only = s["group"] != "healthy" and not (
                patterns[s["group"]][3] and (patterns[s["group"]][0] is not healthy
                                             or patterns[s["group"]][1].leg("left", DESIGN, healthy)[1] != healthy))
            for side in ("left", "right"):
                path = s["group"] != "healthy" and not (s["group"].startswith("hemiparetic") and side == "right")
                legs.append(dict(subject=s["label"], side=side, group=s["group"], pathological=path,
                                 task_only=task_only, treadmill=s["treadmill"], cadences=s["cadences"], L=s["L"],
                                 a=per_trial[0].get(side) if per_trial[0] else None,
                                 b=concat([p[side] for p in per_trial if p and side in p]) if all(per_trial)
                                 else None))
        log(f"{len(legs)} legs read through the pipeline")
        rows = []
        for leg in legs:
            for case in ("a", "b"):
                S = leg[case]
                row = dict(subject=leg["subject"], side=leg["side"], group=leg["group"],
                           pathological=leg["pathological"], task_only=leg["task_only"], case=case,
                           treadmill=leg["treadmill"],
                           L=leg["L"], cadences=leg["cadences"] if case == "b" else leg["cadences"][:1])
                if S is None or S.n == 0:
                    row["missing"] = True
                    rows.append(row)
                    continue
                row["n_cycles"] = S.n_cycles()
                row["spread"] = speed_spread(S.cycle)
                problem = assessment_problem(model, S)
                cyc = cycle_set(S)
                kd = kinematic_deviation(model, S)
                plain = template.deviation(cyc.curves, cyc.starts, cyc.cadence)
                row.update(kinematic_abnormal=bool(kd is not None and kd.flagged.any()),
                           template_abnormal=bool(plain is not None and plain.flagged.any()))
                if problem:  # the APD cannot score it; the joint curves still give a label when compared
                    row["valid_label"], row["reason"] = "not assessable", problem[0]
                    if kd is not None:
                        row["combined_label"] = "abnormal" if row["kinematic_abnormal"] else "normal"
                    rows.append(row)
                    continue
                r = score_subject(model, S, subject=leg["subject"], side=leg["side"], n_boot=cfg["n_boot"])
                row["combined_label"] = r.label
                row.update(valid_apd=r.apd, valid_thr=r.threshold, valid_label=r.apd_label,
                           outside=r.cycles_outside_reference,
                           ci=list(r.constraint_ci_deg), ident=list(r.identifiable),
                           linear=r.baselines["linear"], rbf=r.baselines["rbf"], fa_interval=list(r.false_alarm_interval))
                row["paper_apd"], row["paper_thr"] = (paper.apd(S) if with_paper else float("nan")), paper_thr
                rows.append(row)
        log("scored")
    return dict(ref=ref_policy, seed=seed, quick=quick, ref_subjects=ref_subjects, rows=rows, wall_s=time.perf_counter() - t0,
                loso=[r["apd"] for r in model.loso_], paper_threshold=paper_thr,
                constraints={k: c.to_json() for k, c in model.constraint_.items()})


# ----------------------------------------------------------------------------- summary
#: Labels compared: the paper's Algorithm 2 (with --paper), the whole APD of gait score, its combined label
#: (per-phase APD and speed-matched kinematics, issue #33), the kinematic features alone, and the same features
#: against one cohort mean (a plain template).
METHODS = ("paper", "valid", "combined", "kinematic", "template")


def _abnormal(r: dict, method: str) -> bool:
    if method == "valid":
        return r["valid_label"] == "abnormal"
    if method == "combined":
        return r["combined_label"] == "abnormal"
    if method in ("kinematic", "template"):
        return r[f"{method}_abnormal"]
    return r["paper_apd"] > r["paper_thr"]


def summarise(res: dict) -> list[dict]:
    out = []
    for case in ("a", "b"):
        rows = [r for r in res["rows"] if r["case"] == case]
        ok = [r for r in rows if not r.get("missing")]
        methods = METHODS[1:] if all(np.isnan(r.get("paper_apd", np.nan)) for r in ok) else METHODS
        for method in methods:
            # the APD's labels need an APD; the others label every leg with accepted cycles
            na = [r for r in ok if (r.get("valid_label") == "not assessable" if method in ("paper", "valid")
                                    else "combined_label" not in r)]
            scored = [r for r in ok if r not in na]
            h = [r for r in scored if not r["pathological"]]
            p = [r for r in scored if r["pathological"] and not r["task_only"]]
            t = [r for r in scored if r["task_only"] and r["pathological"]]
            # recordings at a cadence outside the reference's: the limit is that of the nearest training speed
            h_in = [r for r in h if all(min(REF_CADENCES) <= c <= max(REF_CADENCES) for c in r["cadences"])]
            out.append(dict(ref=res["ref"], case=case, method=method, n_healthy=len(h), n_patho=len(p),
                            fa=sum(_abnormal(r, method) for r in h), hits=sum(_abnormal(r, method) for r in p),
                            n_healthy_in=len(h_in), fa_in=sum(_abnormal(r, method) for r in h_in),
                            n_task=len(t), task_hits=sum(_abnormal(r, method) for r in t),
                            not_assessable=len(na), na_healthy=sum(not r["pathological"] for r in na),
                            na_patho=sum(r["pathological"] and not r["task_only"] for r in na),
                            missing=len(rows) - len(ok),
                            auc_apd=(auc([r[f"{method}_apd"] for r in h], [r[f"{method}_apd"] for r in p])
                                     if method in ("paper", "valid") else float("nan")),
                            auc_linear=auc([r["linear"] for r in h if "linear" in r],
                                           [r["linear"] for r in p if "linear" in r]),
                            auc_rbf=auc([r["rbf"] for r in h if "rbf" in r], [r["rbf"] for r in p if "rbf" in r])))
    return out


def by_group(res: dict) -> list[dict]:
    """Legs labelled abnormal (``valid``) per group, case and leg kind."""
    out = []
    for case in ("a", "b"):
        rows = [r for r in res["rows"] if r["case"] == case and not r.get("missing")
                and r.get("valid_label") != "not assessable"]
        for g in sorted({r["group"] for r in rows}):
            for kind in (True, False):
                sel = [r for r in rows if r["group"] == g and r["pathological"] == kind]
                if sel:
                    out.append(dict(ref=res["ref"], case=case, group=g, pathological=kind, n=len(sel),
                                    abnormal=sum(_abnormal(r, "valid") for r in sel),
                                    combined=sum(_abnormal(r, "combined") for r in sel),
                                    apd=float(np.median([r["valid_apd"] for r in sel]))))
    return out


def table(summary: list[dict]) -> str:
    lines = ["| reference | case | method | healthy legs labelled abnormal | of them at the reference's speeds "
             "| pathological legs (policy patterns) labelled abnormal | task-only legs labelled abnormal | "
             "not assessable (healthy / pathological legs) | AUC APD | AUC linear | AUC RBF |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        pct = lambda a, n: f"{a}/{n} ({100 * a / n:.0f} %)" if n else "-"
        lines.append(f"| {s['ref']} | {'(a) one trial' if s['case'] == 'a' else '(b) two speeds'} | {s['method']} | "
                     f"{pct(s['fa'], s['n_healthy'])} | {pct(s['fa_in'], s['n_healthy_in'])} | "
                     f"{pct(s['hits'], s['n_patho'])} | "
                     f"{pct(s['task_hits'], s['n_task'])} | {s['na_healthy']} / {s['na_patho']} | "
                     f"{s['auc_apd']:.3f} | {s['auc_linear']:.3f} | {s['auc_rbf']:.3f} |")
    return "\n".join(lines)


def group_table(groups: list[dict]) -> str:
    lines = ["| reference | case | group | legs | APD label abnormal | combined label abnormal | median APD |",
             "|---|---|---|---|---|---|---|"]
    for g in groups:
        kind = g["group"] if g["pathological"] or g["group"] == "healthy" else f"{g['group']} (healthy leg)"
        lines.append(f"| {g['ref']} | {g['case']} | {kind} | {g['n']} | {g['abnormal']} | {g['combined']} | "
                     f"{g['apd']:.3g} |")
    return "\n".join(lines)


def _task(args):
    return run_reference(*args)


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small cohorts (a few minutes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--refs", default="linear,limit-cycle")
    ap.add_argument("--out", default=None, help="write the rows and the summary as JSON here")
    ap.add_argument("--smoothing-s", type=float, default=0.1, help="the model's APD moving average (s)")
    ap.add_argument("--ref-subjects", type=int, default=5,
                    help="healthy reference subjects: Table VI's S1..S7, then leg lengths drawn in its range")
    ap.add_argument("--paper", action="store_true",
                    help="also score by the paper's Algorithm 2 (the 'before' rows; Step 1 per leg, slow)")
    args = ap.parse_args(argv)
    tasks = [(r, args.seed, args.quick, args.smoothing_s, args.paper, args.ref_subjects) for r in args.refs.split(",")]
    t0 = time.perf_counter()
    if args.jobs > 1 and len(tasks) > 1:
        with mp.get_context("fork").Pool(min(args.jobs, len(tasks))) as pool:
            results = pool.map(_task, tasks)
    else:
        results = [_task(t) for t in tasks]
    summary = [s for r in results for s in summarise(r)]
    print(table(summary))
    print()
    print(group_table([g for r in results for g in by_group(r)]))
    print(f"\nwall time {(time.perf_counter() - t0) / 60:.1f} min", file=sys.stderr)
    if args.out:
        Path(args.out).write_text(json.dumps({"results": results, "summary": summary}, indent=1, default=float))
    return summary


if __name__ == "__main__":
    main()
