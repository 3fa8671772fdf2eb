"""Time the Step-1 fit (Eq. 5) with the analytic Jacobian against scipy's finite differences.

Part 1 uses the reference CCL toolbox's demo data and centres
(``../shared/data/ccl_step1``, see its README.md) and compares with the C
toolbox's wall time on the same input. Part 2 times ``fit_step1`` on a
synthetic planted problem at M = 20, 50, 100 RBFs.

Run from the repository root::

    python benchmarks/step1_ccl.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from gaitcli.nullspace import fit_step1, ridge_regression  # noqa: E402
from gaitcli.rbf import RBFBasis, fit_basis  # noqa: E402

CCL = REPO.parent / "shared" / "data" / "ccl_step1"
C_TOOLBOX_MIN_S = 1.307  # README: min / median of 5 runs of the C learn call
C_TOOLBOX_MEDIAN_S = 1.529
TARGET_S = 0.26
S_REFERENCE = 1.8303576053e-05  # README: tighter independent solver


def _load(name: str) -> np.ndarray:
    rows = [line for line in (CCL / name).read_text().splitlines() if line.strip()]
    return np.array([[float(t) for t in row.replace(",", " ").split()] for row in rows])


def _time(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times)), out


def ccl_benchmark(repeats: int = 5) -> None:
    X = _load("X_n.txt").T
    U = _load("Y_n.txt").T
    unp = _load("c_Unp_train.txt").T
    basis = RBFBasis(centres=np.loadtxt(CCL / "c_centres.txt").T, sigma2=float((CCL / "c_s2.txt").read_text()))
    print(f"ccl Step-1 demo: N={X.shape[0]}, d={X.shape[1]}, M={basis.n_centres}, {repeats} runs each")
    print(f"{'jacobian':>10} {'S(W0)':>12} {'S(W*)':>16} {'S rel.err':>10} {'max|dU|':>9} "
          f"{'nfev':>5} {'min s':>7} {'median s':>8} {'C/min':>6} {'C/med':>6}")
    mins = {}
    for jac in ("analytic", "2-point"):
        # features are part of the whole call, as in the C timing
        t_min, t_med, res = _time(lambda: fit_step1(basis(X), U, ridge=1e-8, jac=jac), repeats)
        err = np.max(np.abs(basis(X) @ res.W.T - unp))
        mins[jac] = t_min
        print(f"{jac:>10} {res.cost_start:12.7f} {res.cost:16.10e} {res.cost / S_REFERENCE - 1:10.1e} "
              f"{err:9.1e} {res.nfev:5d} {t_min:7.3f} {t_med:8.3f} "
              f"{C_TOOLBOX_MIN_S / t_min:6.1f} {C_TOOLBOX_MEDIAN_S / t_med:6.1f}")
    ratio = mins["analytic"] / mins["2-point"]
    verdict = "meets" if mins["analytic"] < TARGET_S else "MISSES"
    print(f"analytic / finite-difference time (min): {ratio:.2f}; "
          f"analytic min {mins['analytic']:.3f} s {verdict} the {TARGET_S} s target "
          f"(C toolbox {C_TOOLBOX_MIN_S} s min)")


def _synthetic(n_starts: int = 10, seed: int = 0):
    """Planted 2-D problem: u = A^+ b + N pi, fixed A, b = omega (0.5 - A x), 4 speeds."""
    rng = np.random.default_rng(seed)
    a = np.array([[np.cos(0.6), np.sin(0.6)]])
    N = np.eye(2) - a.T @ a
    x_star = np.array([2.0, -1.5])
    X, U, Uns = [], [], []
    for x0 in rng.uniform(-1, 1, (n_starts, 2)):
        for om in (0.5, 1.0, 1.5, 2.0):
            x = x0.copy()
            for _ in range(40):
                uns = N @ (x_star - x)
                u = a[0] * om * (0.5 - a[0] @ x) + uns
                X.append(x.copy())
                U.append(u)
                Uns.append(uns)
                x = x + 0.02 * u
    return np.array(X), np.array(U), np.array(Uns)


def synthetic_benchmark(repeats: int = 3) -> None:
    X, U, Uns = _synthetic()
    print(f"\nsynthetic planted problem: N={X.shape[0]}, d=2, {repeats} runs each")
    print(f"{'M':>4} {'jacobian':>10} {'nfev':>5} {'S(W*)':>10} {'err u_ns':>9} {'min s':>7} {'median s':>8}")
    for M in (20, 50, 100):
        basis = fit_basis(X, M, seed=0)
        Phi = basis(X)
        base = Phi @ ridge_regression(Phi, U).T
        base_err = np.sum((base - Uns) ** 2) / np.sum(Uns**2)
        mins = {}
        for jac in ("analytic", "2-point"):
            t_min, t_med, res = _time(lambda: fit_step1(Phi, U, jac=jac), repeats)
            err = np.sum((Phi @ res.W.T - Uns) ** 2) / np.sum(Uns**2)
            mins[jac] = t_min
            print(f"{M:4d} {jac:>10} {res.nfev:5d} {res.cost:10.2e} {err:9.1e} {t_min:7.3f} {t_med:8.3f}")
        print(f"{M:4d} {'ratio':>10} analytic/FD (min) = {mins['analytic'] / mins['2-point']:.2f}; "
              f"regression-only error {base_err:.2f}")


def main() -> int:
    if (CCL / "X_n.txt").exists():
        ccl_benchmark()
    else:
        print(f"{CCL} not found: skipping the reference-toolbox comparison")
    synthetic_benchmark()
    return 0


if __name__ == "__main__":
    sys.exit(main())
