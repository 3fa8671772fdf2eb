"""Normalised Gaussian radial basis function (RBF) features.

Both steps of Lin, Howard & Vijayakumar (Robotica 2014) model a vector field
as ``f(x) = W beta(x)`` with ``W`` of shape (d, M) and the normalised Gaussian
features of Sec. 4.2.1::

    beta_m(x) = K(x - c_m) / sum_j K(x - c_j),   K(r) = exp(-|r|^2 / (2 sigma^2)).

The centres ``c_m`` come from k-means of the states and ``sigma^2`` is the
squared mean distance between centres (Sec. 4.5: "the widths sigma^2 were the
mean distance between centres"; see :func:`mean_centre_distance_sq` for the
exact reading used, which is the reference toolbox's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "RBFBasis",
    "fit_basis",
    "kmeans_centres",
    "mean_centre_distance_sq",
    "sq_distances",
]

#: Upper bound on Lloyd iterations; k-means stops earlier once assignments repeat.
_MAX_LLOYD_ITER = 300
#: Most states :func:`fit_basis` clusters (evenly strided subsample beyond that).
MAX_KMEANS_POINTS = 4000


def _as_states(X: np.ndarray) -> np.ndarray:
    """Return ``X`` as a float (N, d) array, promoting a 1-D array to (N, 1)."""
    X = np.asarray(X, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2:
        raise ValueError(f"states must be a (N, d) array, got shape {X.shape}")
    return X


def sq_distances(X: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances between rows of ``X`` (N, d) and ``C`` (M, d).

    Accumulated one dimension at a time from explicit differences, so it is exact
    to rounding even far from the origin (no ``|x|^2 - 2 x.c + |c|^2``
    cancellation) and needs only (N, M) memory.

    Returns
    -------
    ndarray, shape (N, M)
    """
    X = _as_states(X)
    C = _as_states(C)
    if X.shape[1] != C.shape[1]:
        raise ValueError(f"dimension mismatch: states have d={X.shape[1]}, centres d={C.shape[1]}")
    D = np.zeros((X.shape[0], C.shape[0]))
    term = np.empty_like(D)  # in place: the same values as D += (x_k - c_k) ** 2, without temporaries
    for k in range(X.shape[1]):
        np.subtract.outer(X[:, k], C[:, k], out=term)
        term *= term
        D += term
    return D


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """``scipy.special.logsumexp(a, axis=1, keepdims=True)`` of a real 2-D array, bit for bit.

    The same operations as scipy's (1.15-1.16) for real input without weights,
    written out because its array-API dispatch costs about three times the
    arithmetic on the (N, M) features of a live score: the row maximum and the
    elements equal to it are taken out of the sum, ``log1p`` of the rest over
    their count, plus the log of the count and the maximum.  A test holds it
    equal to scipy's on random, far-away and tied rows.  The rounding matters:
    normalising by the plain sum instead (equal to 2e-16) moved the normal APDs
    of the quick validation (``tests/test_validation.py``) by 30 %, through the
    discrete choices of training (the number of RBFs by cross-validation).
    """
    a_max = a.max(axis=1, keepdims=True)
    at_max = a == a_max
    m = at_max.sum(axis=1, keepdims=True, dtype=a.dtype)
    s = np.exp(np.where(at_max, -np.inf, a) - a_max).sum(axis=1, keepdims=True, dtype=a.dtype)
    s = np.where(s == 0, s, s / m)
    return np.log1p(s) + np.log(m) + a_max


def kmeans_centres(X: np.ndarray, n_centres: int, *, seed: int) -> np.ndarray:
    """Deterministic k-means centres (k-means++ seeding, then Lloyd iterations).

    Parameters
    ----------
    X : array_like, shape (N, d)
        States to cluster.
    n_centres : int
        Requested number of centres M. If the data hold fewer distinct points,
        that smaller number of centres is returned (the caller's value is not
        changed; check ``len(result)``).
    seed : int
        Seed of ``numpy.random.default_rng``; the result is a pure function of
        ``(X, n_centres, seed)``.

    Returns
    -------
    ndarray, shape (M', d)
        Centres, M' = min(n_centres, number of distinct rows of X).

    Notes
    -----
    k-means++ (Arthur & Vassilvitskii 2007): the first centre is a uniformly
    drawn point, each further one a point drawn with probability proportional
    to its squared distance to the nearest chosen centre. Lloyd iterations then
    alternate assignment and mean updates until the assignment repeats (at most
    300 iterations). A cluster that becomes empty is re-seeded at the point
    farthest from its assigned centre, so M' distinct centres are returned.
    """
    X = _as_states(X)
    if n_centres < 1:
        raise ValueError(f"n_centres must be >= 1, got {n_centres}")
    n_distinct = np.unique(X, axis=0).shape[0]
    k = min(int(n_centres), n_distinct)
    rng = np.random.default_rng(seed)

    # k-means++ seeding.
    C = np.empty((k, X.shape[1]))
    C[0] = X[rng.integers(X.shape[0])]
    d2 = sq_distances(X, C[:1])[:, 0]
    for i in range(1, k):
        # At least k - i distinct unchosen points remain, so d2.sum() > 0.
        C[i] = X[rng.choice(X.shape[0], p=d2 / d2.sum())]
        d2 = np.minimum(d2, sq_distances(X, C[i : i + 1])[:, 0])

    # Lloyd iterations.
    labels = None
    for _ in range(_MAX_LLOYD_ITER):
        D = sq_distances(X, C)
        new_labels = np.argmin(D, axis=1)
        if labels is not None and np.array_equal(new_labels, labels):
            break
        labels = new_labels
        counts = np.bincount(labels, minlength=k)
        sums = np.column_stack(
            [np.bincount(labels, weights=X[:, j], minlength=k) for j in range(X.shape[1])]
        )
        filled = counts > 0
        C[filled] = sums[filled] / counts[filled, None]
        empty = np.flatnonzero(~filled)
        if empty.size:
            # Re-seed empty clusters at the points farthest from their centres;
            # the next assignment gives each such point to its new centre.
            own = D[np.arange(X.shape[0]), labels]
            C[empty] = X[np.argsort(-own, kind="stable")[: empty.size]]
    return C


def mean_centre_distance_sq(centres: np.ndarray) -> float:
    """RBF width ``sigma^2`` from the centres, as in the reference CCL toolbox.

    ``sigma^2 = (mean_{i,j} |c_i - c_j|)^2`` where the mean runs over ALL M x M
    ordered pairs, the M zero diagonal terms included (so the mean is
    ``sum_{i,j} |c_i - c_j| / M^2``). This is the paper's "mean distance
    between centres" (Sec. 4.5) read the way the toolbox computes it.

    Parameters
    ----------
    centres : array_like, shape (M, d)

    Returns
    -------
    float
    """
    C = _as_states(centres)
    mean_dist = float(np.sqrt(sq_distances(C, C)).mean())
    return mean_dist**2


@dataclass(frozen=True, eq=False)
class RBFBasis:
    """Normalised Gaussian RBF feature map ``beta`` (paper Sec. 4.2.1).

    Attributes
    ----------
    centres : ndarray, shape (M, d)
        Centres ``c_m`` (stored as a read-only copy).
    sigma2 : float
        Squared width ``sigma^2 > 0`` of the kernel ``K(r) = exp(-|r|^2 / (2 sigma^2))``.
    """

    centres: np.ndarray
    sigma2: float

    def __post_init__(self) -> None:
        C = _as_states(self.centres).copy()
        C.setflags(write=False)
        sigma2 = float(self.sigma2)
        if not (np.isfinite(sigma2) and sigma2 > 0.0):
            raise ValueError(f"sigma2 must be finite and > 0, got {self.sigma2!r}")
        object.__setattr__(self, "centres", C)
        object.__setattr__(self, "sigma2", sigma2)

    @property
    def n_centres(self) -> int:
        """Number of basis functions M."""
        return self.centres.shape[0]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Features ``beta(x_n)`` for each state.

        ``beta_m = exp(l_m - logsumexp(l))`` with
        ``l_m = -(|x - c_m|^2 - min_j |x - c_j|^2) / (2 sigma^2)``, which
        equals ``K(x - c_m) / sum_j K(x - c_j)`` but never underflows to 0/0:
        far from all centres the nearest centre's feature tends to 1.
        ``logsumexp`` is :func:`_logsumexp_rows`.

        Parameters
        ----------
        X : array_like, shape (N, d)

        Returns
        -------
        ndarray, shape (N, M)
            Non-negative rows summing to 1.
        """
        D = sq_distances(X, self.centres)
        # Shift by the row minimum before scaling (exact subtraction of close
        # numbers), so the log-kernels keep full relative precision far away.
        logK = -(D - D.min(axis=1, keepdims=True)) / (2.0 * self.sigma2)
        return np.exp(logK - _logsumexp_rows(logK))


def fit_basis(X: np.ndarray, n_centres: int, *, seed: int) -> RBFBasis:
    """Basis with k-means centres of ``X`` and the toolbox width.

    Parameters
    ----------
    X : array_like, shape (N, d)
        States the basis should cover; at most :data:`MAX_KMEANS_POINTS`
        of them, evenly strided, are clustered.
    n_centres : int
        Requested M (fewer if ``X`` has fewer distinct rows, see
        :func:`kmeans_centres`).
    seed : int
        k-means seed.

    Returns
    -------
    RBFBasis
        ``sigma2 = mean_centre_distance_sq(centres)``; with a single centre the
        features are identically 1 whatever the width, and ``sigma2 = 1`` is used.
    """
    X = _as_states(X)
    # k-means on at most MAX_KMEANS_POINTS states, evenly strided: frames at 120 Hz are
    # strongly correlated, and the centres only need to cover the visited states
    step = -(-X.shape[0] // MAX_KMEANS_POINTS)
    centres = kmeans_centres(X[::step], n_centres, seed=seed)
    sigma2 = mean_centre_distance_sq(centres) if centres.shape[0] > 1 else 1.0
    return RBFBasis(centres=centres, sigma2=sigma2)
