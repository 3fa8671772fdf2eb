"""Identifiability of the phase constraint and the cohort-constraint term (gaitcli.identifiability, gaitcli.apd)."""

import numpy as np
import pytest

from gaitcli.apd import projected_difference
from gaitcli.identifiability import cohort_constraint, phase_identifiability, speed_spread

THETA = 60.0  # planted constraint row angle, degrees


def _planted(speeds, n_cycles=15, noise=0.05, seed=0):
    """u = A^+ b + N pi(x) on a loop of states; b scales with the cycle's speed; cycle length ~ 1/speed."""
    rng = np.random.default_rng(seed)
    a = np.array([np.cos(np.deg2rad(THETA)), np.sin(np.deg2rad(THETA))])
    N = np.eye(2) - np.outer(a, a)
    X, U, C = [], [], []
    for c in range(n_cycles):
        s = speeds[c % len(speeds)] * (1 + 0.01 * rng.normal())
        phi = np.linspace(0, 2 * np.pi, int(round(120 / s)), endpoint=False)
        x = np.column_stack([-1.6 + 0.3 * np.cos(phi), -0.5 + 0.4 * np.sin(phi)])
        b = s * (2.0 + np.sin(phi))  # task: speed times a shape of the cycle
        pi = np.column_stack([2.5 * (-1.57 - x[:, 0]), 4.0 * (-0.44 - x[:, 1])])
        u = b[:, None] * a + pi @ N.T + rng.normal(0, noise, x.shape)
        X.append(x), U.append(u), C.append(np.full(len(x), c))
    return np.concatenate(X), np.concatenate(U), np.concatenate(C), N, a


def test_one_speed_is_not_identifiable_several_speeds_are():
    X, U, C, _, _ = _planted([1.0])
    one = phase_identifiability(X, U, C, spread=speed_spread(C), phase=2)
    X, U, C, _, _ = _planted([0.7, 1.0, 1.3])
    many = phase_identifiability(X, U, C, spread=speed_spread(C), phase=2)
    assert not one.identifiable and many.identifiable
    # the measure itself, not only the speed rule: the bootstrap interval is wide at one speed, narrow at three
    assert one.constraint_ci_deg > 20.0
    assert many.constraint_ci_deg < 2.0
    assert abs(many.theta_deg - THETA) < 2.0
    assert many.task_ratio > 10 * max(one.task_ratio, 0.1)
    assert one.speed_spread < 0.1 < 0.5 < many.speed_spread


def test_speed_spread_from_cycle_lengths():
    C = np.repeat(np.arange(10), [100] * 5 + [130] * 5)
    assert speed_spread(C) == pytest.approx((130 - 100) / 115)
    assert speed_spread(np.repeat(np.arange(10), 100)) == 0.0
    assert speed_spread(np.zeros(50, int)) == 0.0


def _scatter(angle_deg, task, noise):
    a = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    return task * np.outer(a, a) + noise * np.eye(2)


def test_cohort_constraint_sums_the_scatters_so_isotropic_noise_drops_out():
    rng = np.random.default_rng(1)
    scatters = [_scatter(30 + rng.normal(0, 2), rng.uniform(0.5, 2), rng.uniform(0, 5)) for _ in range(40)]
    p = cohort_constraint(np.array(scatters), 1)
    assert p.theta_deg == pytest.approx(30, abs=1.0) and p.n == 40
    assert p.sd_deg == pytest.approx(2, abs=0.7)
    # a subject with almost no task variation and a lot of noise, in another direction, barely counts
    # (the mean of unit directions would move 60 deg / 4 = 15 deg toward it)
    few = [_scatter(30, 1.0, 0.1)] * 3 + [_scatter(90, 0.01, 10.0)]
    assert cohort_constraint(np.array(few), 2).theta_deg == pytest.approx(30, abs=0.5)
    # N annihilates the row and keeps its orthogonal complement
    np.testing.assert_allclose(p.N @ p.A[0], 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.matrix_rank(p.N), 1)
    # wrap-around at 0/180 deg
    q = cohort_constraint(np.array([_scatter(178.0, 1.0, 0.0), _scatter(2.0, 1.0, 0.0)]), 1)
    assert min(q.theta_deg, 180 - q.theta_deg) < 1e-6 and q.sd_deg == pytest.approx(np.sqrt(2) * 2, rel=1e-6)


def test_projected_difference_removes_the_task_exactly():
    X, U, _, N, _ = _planted([0.7, 1.3], noise=0.0)
    pi = lambda X: np.column_stack([2.5 * (-1.57 - X[:, 0]), 4.0 * (-0.44 - X[:, 1])])
    np.testing.assert_allclose(projected_difference(X, U, pi, N), 0.0, atol=1e-20)
    # another policy: exactly |N (pi - other)|^2, whatever the speed
    other = lambda X: pi(X) + np.array([1.0, -2.0])
    d = np.array([1.0, -2.0]) @ N.T
    np.testing.assert_allclose(projected_difference(X, U, other, N), d @ d, rtol=1e-10)


def test_smooth_runs_is_a_moving_average_within_each_cycle():
    from gaitcli.samples import smooth_runs

    D = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [10.0, 1.0], [20.0, 1.0]])
    cycles = np.array([0, 0, 0, 1, 1])
    out = smooth_runs(D, cycles, 3)
    # shrinking window at the ends of a run, never across cycles
    np.testing.assert_allclose(out[:, 0], [1.5, 2.0, 2.5, 15.0, 15.0], rtol=1e-14)
    np.testing.assert_allclose(out[:, 1], [0.0, 0.0, 0.0, 1.0, 1.0], rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(smooth_runs(D, cycles, 1), D)


def test_smooth_runs_matches_a_brute_force_average_on_many_runs():
    from gaitcli.samples import smooth_runs

    rng = np.random.default_rng(3)
    cycles = np.repeat(rng.permutation(60), rng.integers(1, 40, 60))  # runs of 1-39 samples, ids unordered
    D = rng.normal(100.0, 1.0, (cycles.size, 2))  # far from 0: the running sums must not lose precision
    cuts = np.r_[0, np.flatnonzero(np.diff(cycles) != 0) + 1, cycles.size]
    for window in (2, 3, 8, 25):
        before, after = (window - 1) // 2, window // 2
        expected = np.empty_like(D)
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            for i in range(lo, hi):
                expected[i] = D[max(lo, i - before):min(hi, i + after + 1)].mean(axis=0)
        np.testing.assert_allclose(smooth_runs(D, cycles, window), expected, rtol=1e-14, atol=0)


def test_smoothing_removes_the_noise_floor_of_the_projected_difference():
    """White noise on u adds sigma^2 per free dimension to |N (u - pi)|^2; a moving average divides it by ~w."""
    X, U, C, N, _ = _planted([0.7, 1.3], noise=0.0)
    pi = lambda X: np.column_stack([2.5 * (-1.57 - X[:, 0]), 4.0 * (-0.44 - X[:, 1])])
    rng = np.random.default_rng(3)
    noisy = U + rng.normal(0, 0.5, U.shape)
    raw = projected_difference(X, noisy, pi, N).mean()
    smooth = projected_difference(X, noisy, pi, N, C, 12).mean()
    assert raw == pytest.approx(0.25, rel=0.05)  # sigma^2 in the one nullspace dimension
    assert smooth < raw / 8
