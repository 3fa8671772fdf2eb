"""Step 1 from the paper's single start vs with the projected start (``Step1Options.projected_start``).

Simulates S1-S7 (linear policy, Table II joint constraints) at the five cadences, 6 cycles each,
for ``--seeds`` seeds, and fits Step 1 (Eq. 5, M chosen by cross-validation) on every subject and
phase twice: from direct regression on ``u`` only (Sec. 4.2.1) and with the extra start of
``gaitcli.learning.fit_nullspace_component``.  Prints, per phase, the share of ``|u|^2`` that is
nullspace motion and the error of the learnt ``u_ns`` against the simulator's true one,
``nMSE = sum |v - u_ns|^2 / sum |u_ns - mean|^2``, and the wall time of each setting.

Run: ``python benchmarks/step1_starts.py [--seeds 2]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitcli.learning import Step1Options, fit_nullspace_component  # noqa: E402
from gaitcli.simulate import CADENCES_SPM, simulate_trial  # noqa: E402
from gaitcli.threads import single_threaded_blas  # noqa: E402

SUBJECTS = ("S1", "S2", "S3", "S4", "S5", "S6", "S7")


def subsets(n_seeds: int, n_cycles: int = 6) -> dict:
    """(subject, seed, phase) -> (X, U, cycle, true u_ns), left leg."""
    out = {}
    for s, subject in enumerate(SUBJECTS):
        for seed in range(n_seeds):
            legs = [simulate_trial(subject, c, n_cycles=n_cycles, seed=1000 * seed + 10 * s + j).left
                    for j, c in enumerate(CADENCES_SPM)]
            for phase in (1, 2, 3):
                parts = []
                for j, leg in enumerate(legs):
                    m = (leg.cycle >= 0) & (leg.phase == phase)
                    parts.append((leg.x[m], leg.u[m], leg.cycle[m] + 100 * j, leg.u_ns[m]))
                out[(subject, seed, phase)] = tuple(np.concatenate(a) for a in zip(*parts))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    data = subsets(args.seeds)
    print(f"{len(data)} subsets (7 subjects x {args.seeds} seeds x 3 phases), 5 cadences x 6 cycles each")
    errors = {}
    share = {k: float(np.sum(UNS ** 2) / np.sum(U ** 2)) for k, (_, U, _, UNS) in data.items()}
    with single_threaded_blas():
        for projected in (False, True):
            t0 = time.perf_counter()
            for key, (X, U, C, UNS) in data.items():
                V = fit_nullspace_component(X, U, C, Step1Options(projected_start=projected)).predict(X)
                errors[projected, key] = float(np.sum((V - UNS) ** 2) / np.sum((UNS - UNS.mean(0)) ** 2))
            print(f"projected_start={projected}: {time.perf_counter() - t0:.1f} s")
    print("phase  u_ns share of |u|^2   nMSE of u_ns: regression start only      with projected start")
    print("                              median   [min, max]                     median   [min, max]")
    for phase in (0, 1, 2, 3):
        keys = [k for k in data if phase in (0, k[2])]
        cells = []
        for projected in (False, True):
            e = np.array([errors[projected, k] for k in keys])
            cells.append(f"{np.median(e):8.3g} [{e.min():.3g}, {e.max():.3g}]")
        sh = np.array([share[k] for k in keys])
        print(f"{'all' if phase == 0 else phase:>5}  {np.median(sh):8.3f}             {cells[0]:<34} {cells[1]}")


if __name__ == "__main__":
    main()
