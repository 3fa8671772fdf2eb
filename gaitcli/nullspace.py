"""The equations of Lin, Howard & Vijayakumar (Robotica 2014) as array functions.

Observations follow Eq. (2), ``u = A^+ b + N pi(x)`` with ``N = I - A^+ A``.
Conventions used throughout:

* states ``X`` and actions ``U`` are (N, d) arrays, one sample per row;
* RBF features ``Phi = beta(X)`` are (N, M) (see :mod:`gaitcli.rbf`);
* weights ``W`` are (d, M) as in the paper, ``f(x) = W beta(x)``, so the
  predictions are ``Phi @ W.T``; a flat weight vector is ``W.ravel()``
  (C order: ``w[j*M + m] = W[j, m]``).

Step 1 (Eq. 5) learns ``u_ns`` per subset with a fixed constraint by nonlinear
least squares; Step 2 (Eq. 7) learns ``pi`` from all ``u_ns`` in closed form;
Eq. (10) estimates a constraint from ``u_ns`` exactly by an eigen-decomposition.
Metrics: UPE (Eq. 8), CPE (Eq. 9), nMSE and the normalised projection error.
Nothing here reads files or prints.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import least_squares

from gaitcli.rbf import fit_basis
from gaitcli.threads import single_threaded_blas

__all__ = [
    "ConstraintEstimate",
    "Step1Result",
    "Step2Result",
    "cpe",
    "estimate_constraint",
    "fit_step1",
    "fit_step2",
    "nmse",
    "policy_variance",
    "projection_error",
    "projector_from_rows",
    "ridge_regression",
    "ridge_solve",
    "select_n_rbf",
    "solve_step2",
    "step1_jacobian",
    "step1_residuals",
    "step2_normal_equations",
    "upe",
]

#: Default |v| floor relative to the RMS of |u| (Step 1) or |u_ns| (Step 2).
DEFAULT_REL_V_MIN = 1e-6
#: Default Step-2 Tikhonov strength relative to the mean eigenvalue of G.
DEFAULT_REL_REG = 1e-6


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def _as_2d(A: np.ndarray, name: str) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got shape {A.shape}")
    return A


def _check_rows(Phi: np.ndarray, Y: np.ndarray, names: str) -> None:
    if Phi.shape[0] != Y.shape[0]:
        raise ValueError(f"{names}: different numbers of samples ({Phi.shape[0]} vs {Y.shape[0]})")


def _rms_norm(U: np.ndarray) -> float:
    """sqrt(mean_n |u_n|^2)."""
    return float(np.sqrt(np.mean(np.einsum("nd,nd->n", U, U))))


def _default_v_min(U: np.ndarray) -> float:
    """``DEFAULT_REL_V_MIN * sqrt(mean_n |u_n|^2)``, or the smallest positive float if U is 0."""
    return max(DEFAULT_REL_V_MIN * _rms_norm(U), np.finfo(float).tiny)


# ---------------------------------------------------------------------------
# Direct regression (Eq. 3 baseline; Step 1 start)
# ---------------------------------------------------------------------------


def ridge_regression(Phi: np.ndarray, Y: np.ndarray, ridge: float = 1e-8) -> np.ndarray:
    """Direct regression ``W0 = argmin_W sum_n |y_n - W beta_n|^2 + ridge |W|_F^2``.

    This is the RBF-network baseline of Eq. (3) and the initial approximation
    ``W^0`` of Step 1 (Sec. 4.2.1).

    Parameters
    ----------
    Phi : array_like, shape (N, M)
        Features ``beta(x_n)``.
    Y : array_like, shape (N, d)
        Targets.
    ridge : float
        Absolute ridge added to ``Phi^T Phi`` (the reference toolbox uses 1e-8).

    Returns
    -------
    ndarray, shape (d, M)
        ``W0 = ((Phi^T Phi + ridge I)^{-1} Phi^T Y)^T``.
    """
    Phi = _as_2d(Phi, "Phi")
    Y = _as_2d(Y, "Y")
    _check_rows(Phi, Y, "Phi, Y")
    return ridge_solve(Phi.T @ Phi, Phi.T @ Y, ridge)


def ridge_solve(G: np.ndarray, H: np.ndarray, ridge: float) -> np.ndarray:
    """``((G + ridge I)^{-1} H)^T``: :func:`ridge_regression` from ``G = Phi^T Phi``, ``H = Phi^T Y``.

    The normal equations may be summed over partitions of the samples first
    (the baselines' map-reduce in :mod:`gaitcli.learning`).
    """
    G = G + ridge * np.eye(G.shape[0])
    # C order, so predictions ``Phi @ W.T`` take the same BLAS path as after a save/load
    return np.ascontiguousarray(scipy.linalg.solve(G, H, assume_a="pos").T)


# ---------------------------------------------------------------------------
# Step 1 (Eq. 5)
# ---------------------------------------------------------------------------


def _step1_parts(w_flat, Phi, U, v_min):
    """V = Phi W^T, |v_n|, the clamped norm nu_n = max(|v_n|, v_min) and r_n."""
    d = U.shape[1]
    V = Phi @ np.reshape(w_flat, (d, Phi.shape[1])).T  # v_n = W beta(x_n)
    vnorm = np.sqrt(np.einsum("nd,nd->n", V, V))
    nu = np.maximum(vnorm, v_min)
    # Eq. 5 term: |P u - v|^2 = (u.v - |v|^2)^2 / |v|^2 with P = v v^T / |v|^2.
    r = (np.einsum("nd,nd->n", U, V) - vnorm**2) / nu
    return V, vnorm, nu, r


def step1_residuals(
    w_flat: np.ndarray, Phi: np.ndarray, U: np.ndarray, *, v_min: float = 0.0
) -> np.ndarray:
    """Scalar Step-1 residuals whose squares are the terms of Eq. (5).

    ``r_n = (u_n . v_n - |v_n|^2) / max(|v_n|, v_min)`` with ``v_n = W beta(x_n)``.
    For ``|v_n| >= v_min``, ``r_n^2 = |P_n u_n - v_n|^2`` with
    ``P_n = v_n v_n^T / |v_n|^2`` exactly (since ``P u - v = v_hat (u . v_hat - |v|)``);
    below ``v_min`` the denominator is clamped so the residual stays finite.

    Parameters
    ----------
    w_flat : array_like, shape (d*M,)
        ``W.ravel()`` (C order).
    Phi : ndarray, shape (N, M)
    U : ndarray, shape (N, d)
        Observed actions.
    v_min : float
        Floor on ``|v_n|`` in the denominator (0 = none; then ``v_n = 0`` gives NaN).

    Returns
    -------
    ndarray, shape (N,)
    """
    return _step1_parts(w_flat, Phi, U, v_min)[3]


def step1_jacobian(
    w_flat: np.ndarray, Phi: np.ndarray, U: np.ndarray, *, v_min: float = 0.0
) -> np.ndarray:
    """Analytic Jacobian of :func:`step1_residuals` with respect to ``W.ravel()``.

    With ``nu = max(|v|, v_min)``::

        dr/dv = (u - 2 v) / nu - r v / |v|^2      if |v| >= v_min
        dr/dv = (u - 2 v) / v_min                 if |v| <  v_min (clamped)
        dr_n / dW[j, m] = beta_m(x_n) * dr_n/dv_j

    Returns
    -------
    ndarray, shape (N, d*M)
        Column ``j*M + m`` holds ``dr_n / dW[j, m]``.
    """
    V, vnorm, nu, r = _step1_parts(w_flat, Phi, U, v_min)
    unclamped = vnorm >= v_min
    # d nu / dv = v / |v| when unclamped, 0 when clamped.
    coef = np.where(unclamped, r / np.where(unclamped, vnorm * nu, 1.0), 0.0)
    g = (U - 2.0 * V) / nu[:, None] - coef[:, None] * V  # dr/dv, (N, d)
    return (g[:, :, None] * Phi[:, None, :]).reshape(Phi.shape[0], -1)


@dataclass(frozen=True, eq=False)
class Step1Result:
    """Outcome of :func:`fit_step1`.

    Attributes
    ----------
    W : ndarray, shape (d, M)
        Weights of ``u_ns(x) = W beta(x)``.
    cost_start : float
        ``S(W0) = sum_n r_n^2`` at the ridge-regression start.
    start : int
        Which start the solution came from: 0 the ridge-regression start,
        ``j >= 1`` the ``j``-th of ``extra_starts``.
    cost : float
        ``S(W) = sum_n r_n^2`` at the solution (Eq. 5 with the |v| clamp).
    n_small : int
        Samples with ``|v_n| < v_min`` at the solution (their denominator was
        clamped at ``v_min``; a large count signals collapse toward ``v = 0``).
    v_min : float
        The floor used.
    nfev : int
        Residual evaluations.
    status : int
        ``scipy.optimize.least_squares`` status (> 0 converged, 0 = max_nfev).
    message : str
        Solver message.
    npe : float
        :func:`projection_error` of the fitted ``v`` on the training data.
    """

    W: np.ndarray
    cost_start: float
    cost: float
    n_small: int
    v_min: float
    nfev: int
    status: int
    message: str
    npe: float
    start: int = 0


def fit_step1(
    Phi: np.ndarray,
    U: np.ndarray,
    *,
    ridge: float = 1e-8,
    v_min: float | None = None,
    jac: str = "analytic",
    method: str = "lm",
    max_nfev: int | None = None,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    gtol: float = 1e-10,
    extra_starts: Sequence[np.ndarray] = (),
) -> Step1Result:
    """Learn the nullspace component ``u_ns = W beta(x)`` of one subset (Eq. 5).

    Minimises ``S(W) = sum_n |P_n u_n - v_n|^2`` (Eq. 5), ``P_n = v_n v_n^T / |v_n|^2``,
    as the scalar residuals of :func:`step1_residuals`, starting from direct
    regression ``W0 = ridge_regression(Phi, U, ridge)`` (Sec. 4.2.1), with
    Levenberg-Marquardt (:func:`levenberg_marquardt`, deterministic to the
    bit) by default, or ``scipy.optimize.least_squares`` for the other
    methods (unit ``x_scale``).

    Parameters
    ----------
    Phi : array_like, shape (N, M)
        Features of the subset's states.
    U : array_like, shape (N, d)
        Observed actions of the subset (one fixed constraint).
    ridge : float
        Ridge of the starting regression.
    v_min : float, optional
        Floor on ``|v_n|`` (units of U). Default ``1e-6 * sqrt(mean |u_n|^2)``.
    jac : {"analytic", "2-point", "3-point"}
        Analytic Jacobian (:func:`step1_jacobian`) or scipy finite differences
        (finite differences always go through scipy).
    method : {"lm", "minpack", "trf", "dogbox"}
        ``lm``: :func:`levenberg_marquardt`; ``minpack``: scipy's MINPACK
        Levenberg-Marquardt; ``trf``/``dogbox``: scipy's trust-region methods.
    max_nfev : int, optional
        Evaluation budget (default ``100 * (number of weights + 1)``).
    ftol, xtol, gtol : float
        ``least_squares`` tolerances. The defaults (1e-10) reproduce the
        reference toolbox optimum on its demo data to ~1e-11 relative in S and
        ~1e-7 absolute in the predictions.
    extra_starts : sequence of ndarray (d, M)
        Further starting weights; the optimisation is run from each and the
        solution with the lowest ``S(W)`` is kept (ties: the earliest start).

    Returns
    -------
    Step1Result

    Notes
    -----
    Eq. (5) is not convex. When ``u_ns`` vanishes inside the sampled states (the
    policy's attractor lies among them) or the task component dominates the
    start ``W0``, the solver can stop in a local minimum with ``v`` along the
    task direction over part of the state space; ``cost`` then stays far above
    0 on noise-free data. Step 1 also needs several different ``u`` near the
    same ``x`` (Sec. 4.3.2); with a single task ``v = u`` is already optimal.
    """
    Phi = _as_2d(Phi, "Phi")
    U = _as_2d(U, "U")
    _check_rows(Phi, U, "Phi, U")
    if v_min is None:
        v_min = _default_v_min(U)
    w0 = ridge_regression(Phi, U, ridge).ravel()  # W^0 of Sec. 4.2.1
    r0 = step1_residuals(w0, Phi, U, v_min=v_min)
    kw = {"v_min": v_min}
    shape = (U.shape[1], Phi.shape[1])
    starts = [w0] + [np.asarray(w, float).reshape(shape).ravel() for w in extra_starts]
    best = None  # (cost, start index, solution)
    for j, start in enumerate(starts):
        if method == "lm" and jac == "analytic":
            sol = levenberg_marquardt(
                step1_residuals, step1_jacobian, start, args=(Phi, U), kwargs=kw,
                max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=gtol,
            )
        else:
            sol = least_squares(
                step1_residuals,
                start,
                jac=step1_jacobian if jac == "analytic" else jac,
                method="lm" if method == "minpack" else method,
                x_scale=1.0,
                ftol=ftol,
                xtol=xtol,
                gtol=gtol,
                max_nfev=max_nfev,
                args=(Phi, U),
                kwargs=kw,
            )
        r = step1_residuals(sol.x, Phi, U, v_min=v_min)
        if best is None or float(r @ r) < best[0]:
            best = (float(r @ r), j, sol)
    cost, j, sol = best
    V, vnorm, _, _ = _step1_parts(sol.x, Phi, U, v_min)
    return Step1Result(
        W=sol.x.reshape(shape),
        cost_start=float(r0 @ r0),
        cost=cost,
        n_small=int(np.count_nonzero(vnorm < v_min)),
        v_min=float(v_min),
        nfev=int(sol.nfev),
        status=int(sol.status),
        message=str(sol.message),
        npe=projection_error(V, U),
        start=j,
    )


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`levenberg_marquardt` (the fields Step 1 uses, as scipy names them)."""

    x: np.ndarray
    nfev: int
    status: int
    message: str


_LM_MESSAGES = {
    0: "the evaluation budget max_nfev was used up",
    1: "gtol condition: the gradient is below gtol",
    2: "ftol condition: the cost decreased by less than ftol",
    3: "xtol condition: the step is below xtol",
}


def levenberg_marquardt(fun, jac, x0, *, args=(), kwargs=None, max_nfev=None,
                        ftol=1e-10, xtol=1e-10, gtol=1e-10) -> LMResult:
    """Minimise ``0.5 |r(x)|^2`` by Levenberg-Marquardt on the normal equations.

    Each step solves ``(J^T J + mu I) h = -J^T r`` by Cholesky; ``mu`` starts
    at ``1e-3 max diag(J^T J)`` and follows Nielsen's update (Madsen, Nielsen &
    Tingleff 2004, "Methods for non-linear least squares problems", Alg. 3.16):
    after an accepted step ``mu *= max(1/3, 1 - (2 rho - 1)^3)``, after a
    rejected one ``mu *= nu, nu *= 2``, with ``rho`` the ratio of actual to
    predicted decrease.  Stops (scipy's status codes) when
    ``max|J^T r| <= gtol`` (1), the accepted decrease is below ``ftol * cost``
    (2), ``|h| <= xtol (|x| + xtol)`` (3), or after ``max_nfev`` residual
    evaluations (0).

    Why not ``scipy.optimize.least_squares``: its MINPACK ``lm`` gives results
    that depend on memory alignment in the last bits (vectorised Fortran
    reductions), and Eq. (5) amplifies those bits, so the same data would not
    give a byte-identical model; its deterministic ``trf`` is 5-40x slower
    here.  Only BLAS matrix products and a Cholesky solve are used here, which
    are bitwise reproducible, with BLAS limited to one thread
    (:func:`gaitcli.threads.single_threaded_blas`; multi-threaded reductions
    would make the last bits depend on the core count, and on a busy machine
    they are also much slower).  ``tests/test_nullspace.py`` checks the optimum
    against scipy's solvers.
    """
    with single_threaded_blas():
        return _levenberg_marquardt(fun, jac, x0, args, kwargs or {}, max_nfev, ftol, xtol, gtol)


def _levenberg_marquardt(fun, jac, x0, args, kwargs, max_nfev, ftol, xtol, gtol) -> LMResult:
    x = np.array(x0, dtype=float)
    if max_nfev is None:
        max_nfev = 100 * (x.size + 1)
    r = fun(x, *args, **kwargs)
    nfev = 1
    F = 0.5 * float(r @ r)
    J = jac(x, *args, **kwargs)
    A, g = J.T @ J, J.T @ r
    mu, nu = 1e-3 * float(np.max(np.diag(A)) or 1.0), 2.0
    status = 0
    eye = np.eye(x.size)
    while nfev < max_nfev:
        if float(np.max(np.abs(g))) <= gtol:
            status = 1
            break
        try:
            h = scipy.linalg.cho_solve(scipy.linalg.cho_factor(A + mu * eye), -g)
        except np.linalg.LinAlgError:
            mu, nu = mu * nu, 2.0 * nu
            continue
        if float(np.linalg.norm(h)) <= xtol * (float(np.linalg.norm(x)) + xtol):
            status = 3
            break
        x_new = x + h
        r_new = fun(x_new, *args, **kwargs)
        nfev += 1
        F_new = 0.5 * float(r_new @ r_new)
        predicted = 0.5 * float(h @ (mu * h - g))
        rho = (F - F_new) / predicted if predicted > 0 else -1.0
        if rho > 0:
            decrease = F - F_new
            x, r, F = x_new, r_new, F_new
            J = jac(x, *args, **kwargs)
            A, g = J.T @ J, J.T @ r
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if decrease <= ftol * (F + decrease):
                status = 2
                break
        else:
            mu, nu = mu * nu, 2.0 * nu
    return LMResult(x=x, nfev=nfev, status=status, message=_LM_MESSAGES[status])


def projection_error(V: np.ndarray, U: np.ndarray) -> float:
    """Normalised projection error (NPE) of a learnt ``u_ns`` model.

    ``NPE = sum_n |P_n u_n - v_n|^2 / (N * policy_variance(U))`` with
    ``P_n = v_n v_n^T / |v_n|^2``: the Eq. (5) cost divided by N times the total
    (population) variance of the observed actions, as the reference toolbox's
    ``ccl_error_npe`` defines it. It measures how well the observations,
    projected onto the model directions, agree with the model; it needs no true
    ``u_ns``. A sample with ``v_n = 0`` (undefined direction) contributes
    ``|u_n|^2``, the bound of its term over all directions.

    Parameters
    ----------
    V : array_like, shape (N, d)
        Model predictions ``v_n`` at the states of ``U``.
    U : array_like, shape (N, d)
        Observed actions.

    Returns
    -------
    float
    """
    V = _as_2d(V, "V")
    U = _as_2d(U, "U")
    if V.shape != U.shape:
        raise ValueError(f"V and U must have the same shape, got {V.shape} and {U.shape}")
    vnorm = np.sqrt(np.einsum("nd,nd->n", V, V))
    zero = vnorm == 0.0
    # |P u - v|^2 = (u . v_hat - |v|)^2
    proj = np.einsum("nd,nd->n", U, V) / np.where(zero, 1.0, vnorm)
    terms = np.where(zero, np.einsum("nd,nd->n", U, U), (proj - vnorm) ** 2)
    return float(terms.sum() / (U.shape[0] * _nonzero_variance(U, "U")))


def _cycle_folds(groups: np.ndarray, n_folds: int, seed: int) -> list[np.ndarray]:
    """Boolean test masks: whole groups shuffled by ``seed`` and dealt round-robin."""
    ids = np.unique(groups)
    if ids.size < 2:
        raise ValueError("cross-validation needs at least 2 distinct cycle ids")
    k = min(int(n_folds), ids.size)
    perm = np.random.default_rng(seed).permutation(ids)
    return [np.isin(groups, perm[f::k]) for f in range(k)]


def select_n_rbf(
    X: np.ndarray,
    U: np.ndarray,
    groups: np.ndarray,
    candidates: Iterable[int] = range(10, 51, 10),
    *,
    n_folds: int = 5,
    seed: int = 0,
    fit_options: Mapping[str, Any] | None = None,
) -> tuple[int, dict[int, np.ndarray]]:
    """Choose the number of Step-1 RBFs by cross-validation over whole cycles.

    The paper picks M in [10, 50] by cross-validation (Sec. 4.5). Folds hold out
    WHOLE cycles: the distinct ``groups`` ids are shuffled with
    ``default_rng(seed)`` and dealt round-robin into ``min(n_folds, n_cycles)``
    folds. For every candidate M and fold, centres are k-means of the training
    states (``fit_basis(X_train, M, seed=seed)``), Step 1 is fitted on the
    training cycles, and the score is :func:`projection_error` of its predictions
    on the held-out cycles. The best M has the smallest mean score over folds
    (ties: the smaller M).

    Parameters
    ----------
    X, U : array_like, shape (N, d)
        States and actions of one subset.
    groups : array_like, shape (N,)
        Integer cycle id of each sample.
    candidates : iterable of int
        M values to try.
    n_folds : int
        Requested number of folds (at most the number of cycles).
    seed : int
        Seed for the fold assignment and the k-means.
    fit_options : mapping, optional
        Extra keyword arguments for :func:`fit_step1`.

    Returns
    -------
    best_M : int
    table : dict
        ``{M: ndarray (n_folds,)}`` held-out projection errors per fold.
    """
    X = _as_2d(X, "X")
    U = _as_2d(U, "U")
    groups = np.asarray(groups)
    if not (X.shape[0] == U.shape[0] == groups.shape[0]):
        raise ValueError("X, U and groups must have the same number of samples")
    opts = dict(fit_options or {})
    folds = _cycle_folds(groups, n_folds, seed)
    table: dict[int, np.ndarray] = {}
    for M in candidates:
        scores = []
        for test in folds:
            basis = fit_basis(X[~test], M, seed=seed)
            res = fit_step1(basis(X[~test]), U[~test], **opts)
            V_test = basis(X[test]) @ res.W.T
            scores.append(projection_error(V_test, U[test]))
        table[int(M)] = np.asarray(scores)
    best_M = min(table, key=lambda m: (float(table[m].mean()), m))
    return best_M, table


# ---------------------------------------------------------------------------
# Step 2 (Eq. 7), closed form
# ---------------------------------------------------------------------------


def step2_normal_equations(
    Phi: np.ndarray, V: np.ndarray, v_min: float
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Normal equations of Eq. (7) for a policy ``pi(x) = W beta(x)``.

    Since ``u_ns`` is parallel to ``r_hat = u_ns / |u_ns|``, each Eq. (7) term is
    ``|r_hat r_hat^T pi(x_n) - u_ns,n|^2 = (r_hat_n . pi(x_n) - |u_ns,n|)^2``,
    linear in ``w = W.ravel()``: design row ``a_n = kron(r_hat_n, beta(x_n))``
    (index ``j*M + m`` multiplies ``W[j, m]``; this is ``kron(beta, r_hat)``
    reordered for the C-order ravel of the (d, M) weights), target
    ``y_n = |u_ns,n|``. Samples with ``|u_ns,n| < v_min`` have no defined
    direction and are dropped.

    Parameters
    ----------
    Phi : array_like, shape (N, M)
        Features of the states.
    V : array_like, shape (N, d)
        Nullspace components ``u_ns`` (Step-1 predictions, or true ones).
    v_min : float
        Absolute floor on ``|u_ns,n|``; use the same value for every partition
        whose sums are added.

    Returns
    -------
    G : ndarray, shape (d*M, d*M)
        ``sum_n a_n a_n^T``.
    h : ndarray, shape (d*M,)
        ``sum_n a_n y_n``.
    n_used : int
        Samples kept.
    sum_sq_target : float
        ``sum_n y_n^2``, so that Eq. (7) = ``w^T G w - 2 h^T w + sum_sq_target``.
    """
    Phi = _as_2d(Phi, "Phi")
    V = _as_2d(V, "V")
    _check_rows(Phi, V, "Phi, V")
    vnorm = np.sqrt(np.einsum("nd,nd->n", V, V))
    keep = vnorm >= v_min
    y = vnorm[keep]  # target |u_ns|
    r_hat = V[keep] / y[:, None]
    A = (r_hat[:, :, None] * Phi[keep][:, None, :]).reshape(y.size, -1)  # rows kron(r_hat, beta)
    return A.T @ A, A.T @ y, int(y.size), float(y @ y)


@dataclass(frozen=True, eq=False)
class Step2Result:
    """Outcome of :func:`solve_step2` / :func:`fit_step2`.

    Attributes
    ----------
    W : ndarray, shape (d, M)
        Policy weights, ``pi(x) = W beta(x)``.
    rank : int
        Eigenvalues of G above the regulariser ``lam`` (directions the data,
        not the regulariser, determine).
    rank_free : int
        The rank the same samples and features would give if every direction
        of ``pi`` were observed at every sample (no constraint): ``d`` times
        the eigenvalues of ``Phi^T Phi / d`` above ``lam``, with ``Phi^T Phi``
        the sum of G's diagonal blocks.  Heavily overlapping normalised RBFs
        resolve far fewer than ``d*M`` directions even then, so
        ``rank / rank_free`` (not ``rank / (d*M)``) is the fraction of the
        resolvable policy that the pooled constraints identify (Sec. 4.3.3):
        1 when they vary enough, about ``(d - p) / d`` when every sample
        shows the same ``p`` constraint rows.
    cond : float
        Condition number ``eig_max / eig_min`` of G (inf if G is singular).
    eigenvalues : ndarray, shape (d*M,)
        Spectrum of G, descending.
    lam : float
        Tikhonov parameter used, ``rel_reg * trace(G) / (d*M)``.
    rel_reg : float
        Its relative strength.
    n_used : int or None
        Samples used (``fit_step2`` only).
    n_dropped : int or None
        Samples dropped for ``|u_ns| < v_min`` (``fit_step2`` only).
    """

    W: np.ndarray
    rank: int
    rank_free: int
    cond: float
    eigenvalues: np.ndarray
    lam: float
    rel_reg: float
    n_used: int | None = None
    n_dropped: int | None = None


def solve_step2(
    G: np.ndarray, h: np.ndarray, *, d: int, rel_reg: float = DEFAULT_REL_REG
) -> Step2Result:
    """Minimise Eq. (7) from its normal equations, with relative Tikhonov regularisation.

    ``w = (G + lam I)^{-1} h`` with ``lam = rel_reg * trace(G) / dim(G)``, i.e.
    ``rel_reg`` times the mean eigenvalue of G. Both G and ``lam`` grow in
    proportion to the number of samples, so the solution does not depend on
    the data size (unlike an absolute eigenvalue cut such as the reference
    toolbox's 1e-6). The normalised RBFs overlap heavily, so G is often
    ill-conditioned; directions with eigenvalue below ``lam`` are damped toward 0.
    Solved through the eigen-decomposition ``G = Q diag(e) Q^T``.

    Parameters
    ----------
    G, h : ndarray
        From :func:`step2_normal_equations` (possibly summed over partitions).
    d : int
        Action dimension (W is reshaped to (d, dim/d)).
    rel_reg : float
        Relative Tikhonov strength (> 0).

    Returns
    -------
    Step2Result
    """
    G = _as_2d(G, "G")
    h = np.asarray(h, dtype=float)
    dim = G.shape[0]
    if G.shape != (dim, dim) or h.shape != (dim,) or dim % d:
        raise ValueError(f"G {G.shape}, h {h.shape} do not match d={d}")
    if not rel_reg > 0:
        raise ValueError("rel_reg must be > 0")
    e, Q = np.linalg.eigh(0.5 * (G + G.T))
    lam = rel_reg * float(np.trace(G)) / dim
    if not lam > 0:
        raise ValueError("G is zero: no usable samples for Step 2")
    w = Q @ ((Q.T @ h) / (e + lam))  # (G + lam I)^{-1} h
    e_desc = e[::-1].copy()
    cond = float(e_desc[0] / e_desc[-1]) if e_desc[-1] > 0 else float("inf")
    m = dim // d
    PP = sum(G[j * m:(j + 1) * m, j * m:(j + 1) * m] for j in range(d))  # sum_n |r_n|^2 beta_n beta_n^T
    return Step2Result(
        W=w.reshape(d, m),
        rank=int(np.count_nonzero(e > lam)),
        rank_free=d * int(np.count_nonzero(np.linalg.eigvalsh(0.5 * (PP + PP.T)) / d > lam)),
        cond=cond,
        eigenvalues=e_desc,
        lam=lam,
        rel_reg=float(rel_reg),
    )


def fit_step2(
    Phi: np.ndarray,
    V: np.ndarray,
    *,
    v_min: float | None = None,
    rel_reg: float = DEFAULT_REL_REG,
) -> Step2Result:
    """Learn the nullspace policy ``pi = W beta(x)`` from ``u_ns`` samples (Eq. 7).

    :func:`step2_normal_equations` followed by :func:`solve_step2`.

    Parameters
    ----------
    Phi : array_like, shape (N, M)
    V : array_like, shape (N, d)
        Nullspace components of all subsets combined.
    v_min : float, optional
        Floor on ``|u_ns|``; default ``1e-6 * sqrt(mean |u_ns,n|^2)``.
    rel_reg : float
        See :func:`solve_step2`.

    Returns
    -------
    Step2Result
        With ``n_used`` and ``n_dropped`` filled in.
    """
    V = _as_2d(V, "V")
    if v_min is None:
        v_min = _default_v_min(V)
    G, h, n_used, _ = step2_normal_equations(Phi, V, v_min)
    res = solve_step2(G, h, d=V.shape[1], rel_reg=rel_reg)
    return dataclasses.replace(res, n_used=n_used, n_dropped=V.shape[0] - n_used)


# ---------------------------------------------------------------------------
# Eq. (10): constraint estimate
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ConstraintEstimate:
    """Outcome of :func:`estimate_constraint`.

    Attributes
    ----------
    A : ndarray, shape (p, d)
        Constraint rows, orthonormal.
    N : ndarray, shape (d, d)
        Nullspace projector ``I - A^T A``.
    eigenvalues : ndarray, shape (d,)
        Eigenvalues of ``S = sum_n v_n v_n^T``, ascending.
    n_rows : int
        p.
    cost : float
        Eq. (10) at the optimum, ``sum_n |N v_n - v_n|^2`` = sum of the p smallest eigenvalues.
    theta : float or None
        For d = 2, p = 1: angle of ``A = [cos theta, sin theta]`` in [0, pi).
    """

    A: np.ndarray
    N: np.ndarray
    eigenvalues: np.ndarray
    n_rows: int
    cost: float
    theta: float | None


def estimate_constraint(V: np.ndarray, n_rows: int | None = None) -> ConstraintEstimate:
    """Exact minimiser of Eq. (10) over constraints with orthonormal rows.

    For ``N = I - A^T A`` with orthonormal rows ``A`` (p, d),
    ``sum_n |N v_n - v_n|^2 = sum_n |A v_n|^2 = trace(A S A^T)``,
    ``S = sum_n v_n v_n^T``, which is minimised by the eigenvectors of S with the
    p smallest eigenvalues (the paper's grid search over theta in [0, pi] for
    d = 2, p = 1 gives the same N up to its resolution).

    Parameters
    ----------
    V : array_like, shape (N, d)
        Nullspace components ``u_ns`` of one subset (e.g. one phase).
    n_rows : int, optional
        p. If None, chosen from the eigenvalue gap: with ascending eigenvalues
        ``e_1 <= ... <= e_d`` (floored at ``e_d * 1e-15`` so exact zeros compare),
        p is the k in 1..d-1 maximising ``log(e_{k+1} / e_k)``; ties go to the
        smaller k. For d = 2 this is always 1.

    Returns
    -------
    ConstraintEstimate
    """
    V = _as_2d(V, "V")
    d = V.shape[1]
    if d < 2:
        raise ValueError("a constraint needs d >= 2")
    S = V.T @ V
    e, Q = np.linalg.eigh(S)  # ascending
    if n_rows is None:
        floor = max(e[-1], np.finfo(float).tiny) * 1e-15
        ef = np.maximum(e, floor)
        n_rows = int(np.argmax(np.log(ef[1:] / ef[:-1]))) + 1
    if not 1 <= n_rows <= d - 1:
        raise ValueError(f"n_rows must be in 1..{d - 1}, got {n_rows}")
    A = Q[:, :n_rows].T  # minor eigenvectors as rows
    theta = None
    if d == 2 and n_rows == 1:
        theta = float(np.mod(np.arctan2(A[0, 1], A[0, 0]), np.pi))
        if theta >= np.pi:  # rounding of mod
            theta = 0.0
    return ConstraintEstimate(
        A=A,
        N=np.eye(d) - A.T @ A,
        eigenvalues=e,
        n_rows=n_rows,
        cost=float(max(e[:n_rows].sum(), 0.0)),
        theta=theta,
    )


def projector_from_rows(A: np.ndarray) -> np.ndarray:
    """Nullspace projector ``N = I - A^+ A`` (Eq. 2) for any constraint matrix.

    Parameters
    ----------
    A : array_like, shape (p, d) or (N, p, d)
        One constraint or a per-sample stack; rows need not be orthonormal or
        independent (Moore-Penrose pseudo-inverse).

    Returns
    -------
    ndarray, shape (d, d) or (N, d, d)
    """
    A = np.asarray(A, dtype=float)
    if A.ndim not in (2, 3):
        raise ValueError(f"A must be (p, d) or (N, p, d), got shape {A.shape}")
    d = A.shape[-1]
    return np.eye(d) - np.linalg.pinv(A) @ A


# ---------------------------------------------------------------------------
# Metrics (Eqs. 8, 9; nMSE)
# ---------------------------------------------------------------------------


def policy_variance(P: np.ndarray) -> float:
    """Total population variance of a vector field over a set of states.

    ``sigma^2 = (1/N) sum_n |p_n - p_bar|^2``, ``p_bar = (1/N) sum_n p_n``: the
    per-dimension population variances summed over dimensions.

    Parameters
    ----------
    P : array_like, shape (N, d)
        The field (policy, actions, ...) at N states.

    Returns
    -------
    float
    """
    P = _as_2d(P, "P")
    D = P - P.mean(axis=0)
    return float(np.einsum("nd,nd->", D, D) / P.shape[0])


def _nonzero_variance(P: np.ndarray, name: str) -> float:
    s2 = policy_variance(P)
    if not s2 > 0:
        raise ValueError(f"{name} has zero variance: the normalisation is undefined")
    return s2


def upe(pi_true: np.ndarray, pi_hat: np.ndarray) -> float:
    """Normalised unconstrained policy error, Eq. (8).

    ``UPE = sum_n |pi_n - pi_hat_n|^2 / (N sigma^2_pi)``, with
    ``sigma^2_pi = policy_variance(pi_true)`` over the same N states.

    Parameters
    ----------
    pi_true, pi_hat : array_like, shape (N, d)
        True and learnt policy at the same states.
    """
    return nmse(pi_true, pi_hat)  # the same normalisation: by the variance of the first argument


def cpe(u_ns: np.ndarray, N_stack: np.ndarray, pi_hat: np.ndarray, *, sigma2_pi: float) -> float:
    """Normalised constrained policy error, Eq. (9).

    ``CPE = sum_n |u_ns,n - N_n pi_hat_n|^2 / (N sigma^2_pi)``.

    Parameters
    ----------
    u_ns : array_like, shape (N, d)
        Nullspace components ``N_n pi(x_n)`` of the data.
    N_stack : array_like, shape (N, d, d) or (d, d)
        Projector of each sample (or one for all).
    pi_hat : array_like, shape (N, d)
        Learnt policy at the same states.
    sigma2_pi : float
        Variance of the TRUE (or, for the APD of Eq. 11, the reference) policy,
        ``policy_variance(pi_true)`` over the same states; the normaliser of
        Eq. (9) is the policy's variance, not that of ``u_ns``.
    """
    u_ns = _as_2d(u_ns, "u_ns")
    pi_hat = _as_2d(pi_hat, "pi_hat")
    N_stack = np.asarray(N_stack, dtype=float)
    if u_ns.shape != pi_hat.shape:
        raise ValueError(f"shapes differ: {u_ns.shape} vs {pi_hat.shape}")
    if not sigma2_pi > 0:
        raise ValueError("sigma2_pi must be > 0")
    proj = pi_hat @ N_stack.T if N_stack.ndim == 2 else np.einsum("nij,nj->ni", N_stack, pi_hat)
    D = u_ns - proj
    return float(np.einsum("nd,nd->", D, D) / (u_ns.shape[0] * sigma2_pi))


def nmse(U: np.ndarray, U_hat: np.ndarray) -> float:
    """Normalised mean squared error.

    ``nMSE = sum_n |u_n - u_hat_n|^2 / (N policy_variance(U))``.

    Parameters
    ----------
    U, U_hat : array_like, shape (N, d)
        Reference values and predictions.
    """
    U = _as_2d(U, "U")
    U_hat = _as_2d(U_hat, "U_hat")
    if U.shape != U_hat.shape:
        raise ValueError(f"shapes differ: {U.shape} vs {U_hat.shape}")
    D = U - U_hat
    return float(np.einsum("nd,nd->", D, D) / (U.shape[0] * _nonzero_variance(U, "U")))
