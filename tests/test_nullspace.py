"""Tests of gaitcli.nullspace against independent checks (planted data, brute force,
finite differences, hand-computed values and the reference toolbox's own output)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from gaitcli.nullspace import (
    cpe,
    estimate_constraint,
    fit_step1,
    fit_step2,
    nmse,
    policy_variance,
    projection_error,
    projector_from_rows,
    ridge_regression,
    select_n_rbf,
    solve_step2,
    step1_jacobian,
    step1_residuals,
    step2_normal_equations,
    upe,
)
from gaitcli.rbf import RBFBasis, fit_basis

CCL = Path(__file__).resolve().parents[2] / "shared" / "data" / "ccl_step1"


# ---------------------------------------------------------------------------
# planted data
# ---------------------------------------------------------------------------

ANGLE = 0.6
A_ROW = np.array([[np.cos(ANGLE), np.sin(ANGLE)]])
N_TRUE = np.eye(2) - A_ROW.T @ A_ROW
# attractor of the nullspace policy outside the visited states (see test_step1_recovers_planted_u_ns)
X_STAR = np.array([2.0, -1.5])
OMEGAS = (0.5, 1.0, 1.5, 2.0)


def _pi(X, x_star=X_STAR):
    """True nullspace policy: linear toward x_star."""
    return -(X - x_star)


def _trajectories(starts, n_steps=40, dt=0.02):
    """Euler-integrated u = A^+ b + N pi(x), b = omega (0.5 - A x), one run per (start, omega)."""
    Ap = np.linalg.pinv(A_ROW)
    X, U, Uns, ids = [], [], [], []
    for i, (x0, om) in enumerate((s, o) for s in starts for o in OMEGAS):
        x = np.array(x0, dtype=float)
        for _ in range(n_steps):
            uns = N_TRUE @ _pi(x)
            u = Ap @ (om * (0.5 - A_ROW @ x)) + uns
            X.append(x.copy())
            U.append(u)
            Uns.append(uns)
            ids.append(i)
            x = x + dt * u
    return np.array(X), np.array(U), np.array(Uns), np.array(ids)


# ---------------------------------------------------------------------------
# Step 1
# ---------------------------------------------------------------------------


def test_residual_squares_equal_eq5_terms():
    rng = np.random.default_rng(0)
    Phi = rng.dirichlet(np.ones(6), size=30)
    U = rng.normal(size=(30, 3))
    W = rng.normal(size=(3, 6))
    r = step1_residuals(W.ravel(), Phi, U)
    terms = []
    for phi, u in zip(Phi, U):
        v = W @ phi
        P = np.outer(v, v) / (v @ v)
        terms.append(np.sum((P @ u - v) ** 2))
    np.testing.assert_allclose(r**2, terms, rtol=1e-12)


@pytest.mark.parametrize("clamp", [False, True])
def test_analytic_jacobian_matches_central_differences(clamp):
    rng = np.random.default_rng(1)
    N, M, d = 40, 7, 3
    Phi = rng.dirichlet(np.ones(M), size=N)
    U = rng.normal(size=(N, d))
    w = rng.normal(size=d * M)
    vnorm = np.linalg.norm(Phi @ w.reshape(d, M).T, axis=1)
    v_min = float(np.median(vnorm)) if clamp else 0.0
    if clamp:
        assert 0 < np.count_nonzero(vnorm < v_min) < N
        # stay away from the kink |v| = v_min by more than the step
        assert np.min(np.abs(vnorm - v_min)[vnorm != v_min]) > 1e-4
    J = step1_jacobian(w, Phi, U, v_min=v_min)
    h = 1e-6
    J_fd = np.empty_like(J)
    for k in range(w.size):
        e = np.zeros_like(w)
        e[k] = h
        J_fd[:, k] = (
            step1_residuals(w + e, Phi, U, v_min=v_min) - step1_residuals(w - e, Phi, U, v_min=v_min)
        ) / (2 * h)
    assert J.shape == (N, d * M)
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-8 * np.abs(J).max())


def test_ridge_regression_matches_normal_equations():
    rng = np.random.default_rng(2)
    Phi = rng.dirichlet(np.ones(5), size=50)
    Y = rng.normal(size=(50, 2))
    W = ridge_regression(Phi, Y, ridge=1e-3)
    # independent: stacked least squares [Phi; sqrt(ridge) I] w = [Y; 0]
    Aug = np.vstack([Phi, np.sqrt(1e-3) * np.eye(5)])
    Yaug = np.vstack([Y, np.zeros((5, 2))])
    W_ref = np.linalg.lstsq(Aug, Yaug, rcond=None)[0].T
    np.testing.assert_allclose(W, W_ref, rtol=1e-10, atol=1e-12)


def test_step1_recovers_planted_u_ns():
    # Note: with the policy's attractor INSIDE the visited states (u_ns = 0 on a line
    # through them) Levenberg-Marquardt from the regression start stalls in a local
    # minimum; X_STAR lies outside the sampled box so u_ns never vanishes here.
    rng = np.random.default_rng(3)
    X, U, Uns, ids = _trajectories(rng.uniform(-1, 1, (10, 2)))
    Xt, Ut, Unst, _ = _trajectories(rng.uniform(-0.7, 0.7, (3, 2)))  # held-out runs
    basis = fit_basis(X, 20, seed=0)
    res = fit_step1(basis(X), U)
    assert res.status > 0 and res.n_small == 0
    assert res.cost < 1e-3 * res.cost_start
    pred = basis(Xt) @ res.W.T
    err = np.sum((pred - Unst) ** 2) / np.sum(Unst**2)
    assert err < 0.05
    # the direct regression (Eq. 3 baseline) does not separate u_ns
    base = basis(Xt) @ ridge_regression(basis(X), U).T
    assert np.sum((base - Unst) ** 2) / np.sum(Unst**2) > 0.05


def test_fit_step1_counts_and_clamps_small_v():
    rng = np.random.default_rng(4)
    Phi = rng.dirichlet(np.ones(4), size=20)
    U = np.zeros((20, 2))
    U[:10] = rng.normal(size=(10, 2))  # half the samples do not move
    res = fit_step1(Phi, U, v_min=1e-3, max_nfev=50)
    assert np.isfinite(res.cost) and np.all(np.isfinite(res.W))
    vnorm = np.linalg.norm(Phi @ res.W.T, axis=1)
    assert res.n_small == np.count_nonzero(vnorm < 1e-3)


def test_select_n_rbf_holds_out_whole_cycles_deterministically():
    rng = np.random.default_rng(5)
    X, U, _, ids = _trajectories(rng.uniform(-1, 1, (2, 2)), n_steps=30)
    best, table = select_n_rbf(X, U, ids, candidates=(4, 8), n_folds=3, seed=7)
    best2, table2 = select_n_rbf(X, U, ids, candidates=(4, 8), n_folds=3, seed=7)
    assert best == best2 and set(table) == {4, 8}
    for m in table:
        np.testing.assert_array_equal(table[m], table2[m])
    assert best == min(table, key=lambda m: table[m].mean())
    # recompute one fold by hand from the documented rule
    perm = np.random.default_rng(7).permutation(np.unique(ids))
    test = np.isin(ids, perm[1::3])
    basis = fit_basis(X[~test], 8, seed=7)
    W = fit_step1(basis(X[~test]), U[~test]).W
    assert table[8][1] == pytest.approx(projection_error(basis(X[test]) @ W.T, U[test]), rel=1e-12)


def _load_ccl(name):
    rows = [line for line in (CCL / name).read_text().splitlines() if line.strip()]
    # X_n/Y_n: ", " separated with a trailing comma; c_Unp_train: whitespace separated
    return np.array([[float(t) for t in row.replace(",", " ").split()] for row in rows])


def test_step1_reproduces_reference_toolbox():
    if not (CCL / "X_n.txt").exists():
        pytest.skip("../shared/data/ccl_step1 not available")
    X = _load_ccl("X_n.txt").T
    U = _load_ccl("Y_n.txt").T
    unp = _load_ccl("c_Unp_train.txt").T
    C = np.loadtxt(CCL / "c_centres.txt").T
    s2 = float((CCL / "c_s2.txt").read_text().split()[0])
    assert X.shape == U.shape == unp.shape == (800, 3) and C.shape == (20, 3)
    basis = RBFBasis(centres=C, sigma2=s2)
    Phi = basis(X)
    res = fit_step1(Phi, U, ridge=1e-8)
    assert res.cost_start == pytest.approx(53.7968273, rel=1e-6)
    assert res.cost == pytest.approx(1.8303576e-05, rel=1e-6)
    assert np.max(np.abs(Phi @ res.W.T - unp)) < 1e-5
    assert res.npe == pytest.approx(5.195e-08, rel=1e-3)


# ---------------------------------------------------------------------------
# Step 2
# ---------------------------------------------------------------------------


def _step2_data(n=900, seed=6):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, 2))
    ang = np.deg2rad([0, 30, 60, 90, 120, 150])[np.arange(n) % 6]
    A = np.stack([np.cos(ang), np.sin(ang)], axis=1)[:, None, :]
    Ns = projector_from_rows(A)
    P = _pi(X, np.array([0.2, -0.1]))  # attractor inside the states: fine for Step 2
    Uns = np.einsum("nij,nj->ni", Ns, P)
    return X, P, Ns, Uns


def test_step2_recovers_policy_from_true_u_ns():
    X, P, Ns, Uns = _step2_data()
    basis = fit_basis(X, 25, seed=0)
    Phi = basis(X)
    res = fit_step2(Phi, Uns)
    pi_hat = Phi @ res.W.T
    assert upe(P, pi_hat) < 1e-3
    assert cpe(Uns, Ns, pi_hat, sigma2_pi=policy_variance(P)) < 1e-3
    assert res.n_dropped == 0 and res.n_used == len(X)
    assert 0 < res.rank <= 50 and res.cond > 1
    G = step2_normal_equations(Phi, Uns, 0.0)[0]
    assert res.lam == pytest.approx(res.rel_reg * np.trace(G) / 50, rel=1e-12)


def test_step2_rank_free_tells_varying_from_fixed_constraints():
    """rank_free (closed form: d x eigenvalues of Phi^T Phi / d above lam) is the same for both data
    sets; with constraints of varied angle the Step-2 rank reaches it, with one fixed constraint
    row every feature direction is seen along one of the two DOFs only: about half of it."""
    X, P, Ns, Uns = _step2_data()
    Phi = fit_basis(X, 25, seed=0)(X)
    varied = fit_step2(Phi, Uns)
    a = np.array([0.6, 0.8])
    fixed = fit_step2(Phi, P - np.outer(P @ a, a))  # N pi with the same row a at every sample
    lam = varied.lam
    expected = 2 * int(np.sum(np.linalg.eigvalsh(Phi.T @ Phi) / 2 > lam))
    assert varied.rank_free == expected and fixed.rank_free == expected > 10
    assert varied.rank >= 0.9 * varied.rank_free
    assert fixed.rank_free / 2 <= fixed.rank <= fixed.rank_free / 2 + 3


def test_step2_closed_form_equals_iterative_eq7():
    X, P, Ns, Uns = _step2_data(n=600)
    basis = fit_basis(X, 15, seed=1)
    Phi = basis(X)
    res = fit_step2(Phi, Uns)
    d, M = res.W.shape
    sqrt_lam = np.sqrt(res.lam)

    def literal_eq7(w):
        # residual vectors P_n pi(x_n) - u_ns,n with P_n = v v^T / |v|^2 (Eq. 7), plus the same Tikhonov term
        pi = Phi @ w.reshape(d, M).T
        Pn = np.einsum("ni,nj->nij", Uns, Uns) / np.einsum("ni,ni->n", Uns, Uns)[:, None, None]
        return np.concatenate([(np.einsum("nij,nj->ni", Pn, pi) - Uns).ravel(), sqrt_lam * w])

    it = least_squares(literal_eq7, np.zeros(d * M), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    pred_cf = Phi @ res.W.T
    pred_it = Phi @ it.x.reshape(d, M).T
    assert np.linalg.norm(pred_cf - pred_it) / np.linalg.norm(pred_it) < 1e-6


def test_step2_normal_equations_add_over_partitions_and_drop_small():
    X, _, _, Uns = _step2_data(n=120)
    Uns = Uns.copy()
    Uns[:5] = 0.0
    Phi = fit_basis(X, 6, seed=0)(X)
    G, h, n, ss = step2_normal_equations(Phi, Uns, 1e-9)
    G1, h1, n1, ss1 = step2_normal_equations(Phi[:50], Uns[:50], 1e-9)
    G2, h2, n2, ss2 = step2_normal_equations(Phi[50:], Uns[50:], 1e-9)
    assert n == 115 and n1 + n2 == n
    np.testing.assert_allclose(G, G1 + G2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(h, h1 + h2, rtol=1e-12, atol=1e-14)
    assert ss == pytest.approx(ss1 + ss2, rel=1e-12)
    # Eq. 7 value from the sums equals the literal sum for a random policy
    w = np.random.default_rng(0).normal(size=G.shape[0])
    pi = Phi @ w.reshape(2, 6).T
    keep = np.linalg.norm(Uns, axis=1) > 0
    lit = 0.0
    for p, v in zip(pi[keep], Uns[keep]):
        lit += np.sum((np.outer(v, v) / (v @ v) @ p - v) ** 2)
    assert w @ G @ w - 2 * h @ w + ss == pytest.approx(lit, rel=1e-10)
    # the regulariser scales with the data, so duplicated data give the same weights
    r1 = solve_step2(G, h, d=2)
    r2 = solve_step2(2 * G, 2 * h, d=2)
    np.testing.assert_allclose(r1.W, r2.W, rtol=1e-9, atol=1e-12)
    assert r1.rank == r2.rank


# ---------------------------------------------------------------------------
# Eq. 10
# ---------------------------------------------------------------------------


def test_eq10_eigen_solution_equals_grid_search():
    rng = np.random.default_rng(8)
    P = rng.normal(size=(300, 2))
    V = P @ N_TRUE.T + 0.05 * rng.normal(size=(300, 2))
    est = estimate_constraint(V)
    assert est.n_rows == 1 and 0 <= est.theta < np.pi
    theta = np.deg2rad(np.arange(0.0, 180.0, 0.01))
    a = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    # Eq. 10 literally, sum_n |N v_n - v_n|^2, for every grid N
    Ngrid = np.eye(2)[None] - a[:, :, None] * a[:, None, :]
    cost = np.array([np.sum((V @ Nk.T - V) ** 2) for Nk in Ngrid])
    k_best = int(np.argmin(cost))
    assert np.max(np.abs(Ngrid[k_best] - est.N)) < np.deg2rad(0.01)
    assert est.cost <= cost.min() * (1 + 1e-12)
    assert est.cost == pytest.approx(np.sum((V @ est.N.T - V) ** 2), rel=1e-10)
    # close to the planted constraint
    assert np.max(np.abs(est.N - N_TRUE)) < 0.02


def test_eq10_gap_rule_picks_number_of_rows_in_4d():
    rng = np.random.default_rng(9)
    A2 = rng.normal(size=(2, 4))
    N2 = projector_from_rows(A2)
    V = rng.normal(size=(500, 4)) @ N2.T + 1e-4 * rng.normal(size=(500, 4))
    est = estimate_constraint(V)
    assert est.n_rows == 2 and est.theta is None
    np.testing.assert_allclose(est.A @ est.A.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(est.N, N2, atol=1e-3)
    A1 = rng.normal(size=(1, 4))
    V1 = rng.normal(size=(500, 4)) @ projector_from_rows(A1).T
    assert estimate_constraint(V1).n_rows == 1


def test_projector_from_rows_general_and_stacked():
    rng = np.random.default_rng(10)
    A = rng.normal(size=(2, 5)) * [[3.0], [0.2]]
    N = projector_from_rows(A)
    N_ref = np.eye(5) - A.T @ np.linalg.solve(A @ A.T, A)
    np.testing.assert_allclose(N, N_ref, atol=1e-12)
    stack = rng.normal(size=(4, 1, 3))
    Ns = projector_from_rows(stack)
    for a, Nk in zip(stack, Ns):
        np.testing.assert_allclose(Nk, np.eye(3) - a.T @ a / (a @ a.T), atol=1e-12)
    np.testing.assert_allclose(projector_from_rows(np.zeros((1, 2))), np.eye(2))


# ---------------------------------------------------------------------------
# metrics, hand-computed
# ---------------------------------------------------------------------------


def test_policy_variance_upe_cpe_nmse_hand_values():
    assert policy_variance(np.array([[0.0, 0.0], [2.0, 2.0]])) == pytest.approx(2.0)
    # sigma^2 = ((-1)^2 + 1^2) / 2 = 1, error sum 1 -> 1 / (2 * 1)
    assert upe(np.array([[1.0, 0.0], [3.0, 0.0]]), np.array([[1.0, 1.0], [3.0, 0.0]])) == pytest.approx(0.5)
    Ns = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]]])
    u_ns = np.array([[1.0, 0.0], [0.0, 3.0]])
    pi_hat = np.array([[2.0, 5.0], [7.0, 1.0]])
    # N pi_hat = [[2, 0], [0, 1]] -> squared errors 1 + 4 = 5; 5 / (2 * 2.5)
    assert cpe(u_ns, Ns, pi_hat, sigma2_pi=2.5) == pytest.approx(1.0)
    # one N for all: N pi_hat = [[2, 0], [7, 0]] -> 1 + (49 + 9) = 59; 59 / (2 * 2.5)
    assert cpe(u_ns, Ns[0], pi_hat, sigma2_pi=2.5) == pytest.approx(59 / 5)
    # var = 2, error 1 -> 1 / (2 * 2)
    assert nmse(np.array([[0.0, 0.0], [2.0, 2.0]]), np.array([[0.0, 1.0], [2.0, 2.0]])) == pytest.approx(0.25)
    with pytest.raises(ValueError):
        nmse(np.ones((3, 2)), np.zeros((3, 2)))


def test_projection_error_hand_values():
    U = np.array([[1.0, 1.0], [2.0, 0.0]])
    V = np.array([[1.0, 0.0], [0.0, 1.0]])
    # P1 u1 - v1 = 0; P2 u2 - v2 = (0, -1); var(U) = 0.5 -> 1 / (2 * 0.5)
    assert projection_error(V, U) == pytest.approx(1.0)
    U3 = np.vstack([U, [[0.0, 2.0]]])
    V3 = np.vstack([V, [[0.0, 0.0]]])
    # v = 0 counts |u|^2 = 4
    var3 = np.sum((U3 - U3.mean(0)) ** 2) / 3
    assert projection_error(V3, U3) == pytest.approx((1.0 + 4.0) / (3 * var3))


def test_levenberg_marquardt_is_bitwise_reproducible_and_matches_scipy():
    """Our LM gives the same bits for the same values at any memory alignment, and scipy's optimum."""
    from gaitcli.rbf import fit_basis

    rng = np.random.default_rng(11)
    X = rng.uniform(-1, 1, size=(900, 2))
    a = np.array([np.cos(0.7), np.sin(0.7)])
    N = np.eye(2) - np.outer(a, a)
    pi = np.column_stack([np.sin(X[:, 0] + 2.0), np.cos(X[:, 1] - 1.5)])
    b = rng.choice([0.5, 1.0, 2.0], size=900)[:, None] * (0.3 - X @ a)[:, None]
    U = b * a + pi @ N.T
    Phi = fit_basis(X, 15, seed=0)(X)
    ref = fit_step1(Phi, U)
    buf = np.empty(Phi.size + 3)
    shifted = buf[3:].reshape(Phi.shape)
    shifted[:] = Phi
    again = fit_step1(shifted, U.copy())
    np.testing.assert_array_equal(ref.W, again.W)
    scipy_fit = fit_step1(Phi, U, method="minpack")
    assert ref.cost == pytest.approx(scipy_fit.cost, rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(Phi @ ref.W.T, Phi @ scipy_fit.W.T, atol=1e-5)


def test_step1_extra_start_escapes_the_task_dominated_local_minimum():
    """Eq. 5 is not convex: on simulated phase-3 data (fast knee extension along A = [0.1, 0.99])
    the regression start ends with v partly along the task; a start from the true policy reaches
    the global minimum (cost ~0, the exact constraint), and fit_step1 keeps the lower cost."""
    from gaitcli import simulate as sm

    policy = sm.LinearPolicy()
    X, U = [], []
    for cadence in sm.CADENCES_SPM:
        trial = sm.simulate_trial("S4", cadence, n_cycles=5, seed=7)
        m = trial.left.phase == 3
        X.append(trial.left.x[m])
        U.append(trial.left.u[m])
    X, U = np.concatenate(X), np.concatenate(U)
    Phi = fit_basis(X, 40, seed=0)(X)
    alone = fit_step1(Phi, U, max_nfev=100)
    both = fit_step1(Phi, U, max_nfev=100, extra_starts=[ridge_regression(Phi, policy(X))])
    true_theta = np.rad2deg(np.arctan2(0.99, 0.1))
    assert both.start == 1 and both.cost < 1e-6 and alone.cost > 1e4 * max(both.cost, 1e-12)
    assert abs(np.rad2deg(estimate_constraint(Phi @ both.W.T).theta) - true_theta) < 0.1
    assert abs(np.rad2deg(estimate_constraint(Phi @ alone.W.T).theta) - true_theta) > 5
    # the regression start given again ties with itself: the first start is kept
    again = fit_step1(Phi, U, max_nfev=100, extra_starts=[ridge_regression(Phi, U)])
    assert again.start == 0 and np.array_equal(again.W, alone.W)


def test_step1_projected_start_needs_no_reference():
    """Simulated phase 2 (the task part is 99.8 % of |u|^2), no prior: the regression start stops
    (step below xtol, not the budget) at a v far from the true u_ns; the start with u's dominant
    direction projected out (Notes of fit_nullspace_component) is kept and recovers u_ns."""
    from gaitcli import simulate as sm
    from gaitcli.learning import Step1Options, fit_nullspace_component

    X, U, C, UNS = [], [], [], []
    for j, cadence in enumerate(sm.CADENCES_SPM):
        leg = sm.simulate_trial("S2", cadence, n_cycles=6, seed=1010 + j).left
        m = (leg.cycle >= 0) & (leg.phase == 2)
        X.append(leg.x[m])
        U.append(leg.u[m])
        C.append(leg.cycle[m] + 100 * j)
        UNS.append(leg.u_ns[m])
    X, U, C, UNS = (np.concatenate(a) for a in (X, U, C, UNS))
    options = Step1Options(n_rbf=(20,))
    comp = fit_nullspace_component(X, U, C, options)
    Phi = comp.basis(X)
    alone = fit_step1(Phi, U, max_nfev=options.max_nfev)

    def nmse_true(V):
        return float(np.sum((V - UNS) ** 2) / np.sum((UNS - UNS.mean(0)) ** 2))

    def cost(W):
        return float(np.sum(step1_residuals(W.ravel(), Phi, U) ** 2))

    assert alone.status == 3 and nmse_true(Phi @ alone.W.T) > 1
    assert nmse_true(comp.predict(X)) < 0.02
    assert cost(comp.W) < 0.1 * cost(alone.W)
