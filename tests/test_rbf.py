"""Tests of gaitcli.rbf against independent computations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitcli.rbf import RBFBasis, fit_basis, kmeans_centres, mean_centre_distance_sq

CCL = Path(__file__).resolve().parents[2] / "shared" / "data" / "ccl_step1"


def _blobs(seed=0, n=60):
    rng = np.random.default_rng(seed)
    means = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0], [5.0, 5.0]])
    X = np.concatenate([rng.normal(m, 0.2, (n, 2)) for m in means])
    return X, means


def test_features_rows_sum_to_one_and_match_direct_formula():
    rng = np.random.default_rng(1)
    C = rng.uniform(-1, 1, (7, 3))
    X = rng.uniform(-1.5, 1.5, (50, 3))
    basis = RBFBasis(centres=C, sigma2=0.3)
    F = basis(X)
    # direct formula, safe here because distances are moderate
    K = np.exp(-np.array([[np.sum((x - c) ** 2) for c in C] for x in X]) / (2 * 0.3))
    np.testing.assert_allclose(F, K / K.sum(axis=1, keepdims=True), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    assert F.shape == (50, 7)


def test_row_logsumexp_is_scipys_bit_for_bit():
    from scipy.special import logsumexp

    from gaitcli.rbf import _logsumexp_rows

    rng = np.random.default_rng(7)
    for case in range(60):
        n, m = int(rng.integers(1, 200)), int(rng.integers(1, 30))
        a = rng.normal(size=(n, m)) * [0.1, 1.0, 30.0, 1e4][case % 4]
        if case % 3 == 0:
            a[:, -1] = a.max(axis=1)  # ties at the maximum
        if case % 5 == 0:
            a -= a.max(axis=1, keepdims=True)  # the features' case: every row's maximum is 0
        np.testing.assert_array_equal(_logsumexp_rows(a), logsumexp(a, axis=1, keepdims=True))


def test_far_away_states_are_finite_and_pick_nearest_centre():
    C = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    basis = RBFBasis(centres=C, sigma2=0.05)
    X = np.array([[1e3, 1e3], [-1e3, 0.0], [1e3 + 1.0, 0.0]])
    F = basis(X)
    assert np.all(np.isfinite(F))
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-14)
    # reference from exact integer squared distances shifted by their minimum:
    # (1e3, 1e3) is equidistant from the 2nd and 3rd centre; (-1e3, 0) is 1 closer
    # (in squared distance) to the 1st than to the 3rd and 2001 closer than to the 2nd.
    expected = np.array(
        [
            [0.0, 0.5, 0.5],
            [1.0, np.exp(-2001 / 0.1), np.exp(-1 / 0.1)],
            [0.0, 1.0, 0.0],
        ]
    )
    expected /= expected.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(F, expected, rtol=1e-12, atol=1e-300)


def test_sigma2_hand_example():
    # pair distances [[0, 5], [5, 0]]: mean over all 4 pairs = 2.5
    assert mean_centre_distance_sq(np.array([[0.0, 0.0], [3.0, 4.0]])) == pytest.approx(6.25, rel=1e-15)


def test_sigma2_matches_ccl_toolbox():
    if not (CCL / "c_centres.txt").exists():
        pytest.skip("../shared/data/ccl_step1 not available")
    C = np.loadtxt(CCL / "c_centres.txt").T
    expected = float((CCL / "c_s2.txt").read_text().split()[0])
    assert expected == pytest.approx(0.19418400159388216, rel=1e-15)
    assert mean_centre_distance_sq(C) == pytest.approx(expected, rel=1e-12)


def test_kmeans_deterministic_and_recovers_clusters():
    X, means = _blobs()
    C1 = kmeans_centres(X, 4, seed=3)
    C2 = kmeans_centres(X, 4, seed=3)
    np.testing.assert_array_equal(C1, C2)
    order = [int(np.argmin(((C1 - m) ** 2).sum(axis=1))) for m in means]
    assert sorted(order) == [0, 1, 2, 3]
    # true cluster sample means, computed independently from the generating labels
    sample_means = X.reshape(4, -1, 2).mean(axis=1)
    np.testing.assert_allclose(C1[order], sample_means, atol=1e-12)
    np.testing.assert_allclose(C1[order], means, atol=0.1)


def test_kmeans_clips_to_distinct_points():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    X = np.repeat(pts, 10, axis=0)
    n_centres = 5
    C = kmeans_centres(X, n_centres, seed=0)
    assert n_centres == 5
    assert C.shape == (3, 2)
    np.testing.assert_allclose(C[np.lexsort((C[:, 1], C[:, 0]))], pts[np.lexsort((pts[:, 1], pts[:, 0]))])


def test_kmeans_more_centres_than_clusters_gives_distinct_centres():
    X, _ = _blobs(n=15)
    C = kmeans_centres(X, 40, seed=0)
    assert C.shape == (40, 2)
    assert np.unique(C, axis=0).shape[0] == 40


def test_fit_basis_width_and_validation():
    X, _ = _blobs()
    basis = fit_basis(X, 6, seed=0)
    assert basis.n_centres == 6
    assert basis.sigma2 == pytest.approx(mean_centre_distance_sq(basis.centres), rel=1e-15)
    with pytest.raises(ValueError):
        RBFBasis(centres=basis.centres, sigma2=0.0)
