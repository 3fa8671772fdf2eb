"""Training benchmark: 5 subjects x 3 phases x 100 cycles at 120 Hz, then twice the cycles.

Prints the wall time of each stage of ``ReferenceModel.fit`` (Step 1 with the
cross-validation over the number of RBFs, Step 2 with the baselines,
leave-one-subject-out calibration), of scoring one subject's cycles (Algorithm 2), and how each grows
when the number of cycles doubles.  Data come
from the simulator in memory (reading files is benchmarked by ``ingest.py``).

Run: ``python benchmarks/train.py [--cycles 100]``.  Target: under 30 s for 100 cycles.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitcli.learning import Step1Options  # noqa: E402
from gaitcli.model import ReferenceModel  # noqa: E402
from gaitcli.samples import Samples  # noqa: E402
from gaitcli.scoring import score_subject  # noqa: E402
from gaitcli.simulate import simulate_trial  # noqa: E402
from gaitcli.threads import single_threaded_blas  # noqa: E402

SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
CADENCES = (93, 106, 119, 129, 140)


def cohort(n_cycles: int, seed: int = 0) -> Samples:
    """``n_cycles`` left-leg cycles per subject, spread over the five cadences."""
    per = -(-n_cycles // len(CADENCES))
    parts = {k: [] for k in ("X", "U", "subject", "side", "phase", "cycle")}
    offset = 0
    for s, subject in enumerate(SUBJECTS):
        got = 0
        for j, cad in enumerate(CADENCES):
            take = min(per, n_cycles - got)
            if take <= 0:
                break
            leg = simulate_trial(subject, cad, n_cycles=take, policy="linear", seed=seed + 100 * s + j).left
            m = leg.cycle >= 0
            parts["X"].append(leg.x[m])
            parts["U"].append(leg.u[m])
            parts["subject"].append(np.full(m.sum(), s))
            parts["side"].append(np.full(m.sum(), "left"))
            parts["phase"].append(leg.phase[m].astype(int))
            parts["cycle"].append(leg.cycle[m] + offset)
            offset += take
            got += take
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return Samples(cat["X"], cat["U"], cat["subject"], cat["side"], cat["phase"], cat["cycle"], SUBJECTS)


def run(n_cycles: int, jobs: int) -> dict[str, float]:
    samples = cohort(n_cycles)
    t0 = time.perf_counter()
    model = ReferenceModel(step1=Step1Options(), side="left", n_jobs=jobs).fit(samples)
    total = time.perf_counter() - t0
    new = samples.select(samples.subject == 0)  # one subject's n_cycles cycles, scored as a new subject
    t0 = time.perf_counter()
    with single_threaded_blas():
        score_subject(model, new, subject="S1", side="left")
    score = time.perf_counter() - t0
    return {**model.timings_, "total": total, "score": score, "samples": samples.n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100, help="cycles per subject (doubled for the growth row)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the per-subject tasks")
    args = ap.parse_args()
    rows = {n: run(n, args.jobs) for n in (args.cycles, 2 * args.cycles)}
    a, b = rows[args.cycles], rows[2 * args.cycles]
    print(f"5 subjects x 3 phases, left leg, 120 Hz; Step 1 CV over M in {Step1Options().n_rbf}, "
          f"{Step1Options().cv_folds} folds of whole cycles; {args.jobs} worker processes")
    print(f"{'stage':<12} {args.cycles:>6} cyc s {2 * args.cycles:>6} cyc s  growth x")
    for stage in ("step1", "step2", "calibration", "total", "score"):
        print(f"{stage:<12} {a[stage]:>12.2f} {b[stage]:>12.2f} {b[stage] / a[stage]:>9.2f}")
    print(f"samples      {a['samples']:>12d} {b['samples']:>12d} {b['samples'] / a['samples']:>9.2f}")
    verdict = "PASS" if a["total"] < 30 else "FAIL"
    print(f"{verdict}  {args.cycles} cycles per subject trained in {a['total']:.1f} s (target < 30 s)")
    verdict = "PASS" if a["score"] < 2 else "FAIL"
    print(f"{verdict}  one subject with {args.cycles} cycles scored in {a['score']:.2f} s (target < 2 s)")


if __name__ == "__main__":
    main()
