"""Can a subject's own data identify the constraint of a phase? (paper Sec. 4.3.2, Fig. 7)

Step 1 (Eq. 5) separates ``u = A^+ b + N pi(x)`` only where several different
``u`` are seen at (or near) the same state: with one constraint row ``a`` per
phase, ``A^+ b = a b / |a|^2`` lies along ``a``, so at a fixed state the
observed actions of different cycles differ along ``a`` by the variation of the
task ``b`` (walking speed, step size), while ``N pi(x)`` is the same.  With one
speed the task hardly varies at a given state, ``v = u`` already fits Eq. (5),
and Eq. (10) returns whatever direction is orthogonal to the motion.

This module measures that requirement directly.  Per phase:

1. ``f(x)``: a ridge regression of ``u`` on normalised RBFs of the states (the
   "direct regression" of Sec. 4.2.1), so ``r_n = u_n - f(x_n)`` is the part of
   the action that differs between cycles passing the same state;
2. ``C = sum_n r_n r_n^T``: under the model ``C = s_b a a^T / |a|^2 + s_e I``
   (``s_e`` isotropic measurement noise of the differentiated angles), so its
   major eigenvector estimates the constraint row and its eigenvalues
   ``l_1 >= l_2`` give the task variation ``l_1 - l_2`` above the noise floor;
3. a percentile bootstrap over whole cycles of that direction's angle (the
   per-cycle ``C_c`` are summed in resampled order, ``f`` held fixed):
   ``constraint_ci_deg`` is the half-width of its 95 % interval.

The bootstrap interval measures sampling noise only, not bias: at one speed
the residuals' dominant direction is not the task's (simulated, 0.5 deg
noise: phase 2 at one cadence gave 90-100 deg with intervals of 1.5-10 deg
against the true 114 deg; at 93 + 140 spm 108 deg +- 0.7).  A phase is
therefore ``identifiable`` only when, in addition, the recording spans
several speeds: ``constraint_ci_deg <= max_ci_deg`` (default 10 deg), at
least ``min_cycles`` cycles, and a relative spread of cycle durations
(:func:`speed_spread`) of at least ``min_speed_spread`` (default 0.15; both
thresholds were fixed before the held-out benchmark was run).  The angle ``theta_deg`` uses the same
convention as Eq. (10)'s ``ConstraintEstimate.theta`` (``A = [cos, sin]``,
modulo 180 deg), so the two can be compared.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitcli.nullspace import ridge_regression
from gaitcli.rbf import fit_basis
from gaitcli.samples import smooth_runs

#: Smallest :func:`speed_spread` that counts as several speeds (fixed before the held-out benchmark).
MIN_SPEED_SPREAD = 0.15
#: Largest ``constraint_ci_deg`` that counts as identifiable (fixed before the held-out benchmark).
MAX_CI_DEG = 10.0


@dataclass(frozen=True)
class PhaseIdentifiability:
    """Task variation at similar states of one phase of one subject and side.

    Attributes
    ----------
    phase : int
    n_cycles : int
    theta_deg : float
        Angle of the major eigenvector of ``C`` (the constraint row seen in the
        task variation), degrees in [0, 180).
    constraint_ci_deg : float
        Half-width of the 95 % bootstrap interval of ``theta_deg`` over cycles
        (90 = the direction is not determined at all).
    task_ratio : float
        ``(l_1 - l_2) / l_2``: task variation over the noise floor.
    speed_spread : float
        :func:`speed_spread` of the recording.
    identifiable : bool
    scatter : ndarray (2, 2)
        ``C`` per sample: the task variation (along the constraint row) plus the noise floor.
    """

    phase: int
    n_cycles: int
    theta_deg: float
    constraint_ci_deg: float
    task_ratio: float
    speed_spread: float
    identifiable: bool
    scatter: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)), repr=False, compare=False)

    def to_json(self) -> dict:
        return {"phase": self.phase, "n_cycles": self.n_cycles, "theta_deg": self.theta_deg,
                "constraint_ci_deg": self.constraint_ci_deg, "task_ratio": self.task_ratio,
                "speed_spread": self.speed_spread, "identifiable": self.identifiable}


def _angle_deg(vec: np.ndarray) -> np.ndarray:
    """Angle of direction(s) ``vec`` (..., 2) in degrees modulo 180."""
    return np.mod(np.rad2deg(np.arctan2(vec[..., 1], vec[..., 0])), 180.0)


def _major_direction(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Major eigenvectors (..., 2) and eigenvalues (..., 2) ascending of symmetric 2x2 matrices (closed form)."""
    a, b, c = C[..., 0, 0], C[..., 0, 1], C[..., 1, 1]
    half_tr, det = 0.5 * (a + c), a * c - b * b
    disc = np.sqrt(np.maximum(half_tr**2 - det, 0.0))
    l1, l2 = half_tr + disc, half_tr - disc
    # eigenvector of l1: angle 0.5 * atan2(2b, a - c)
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    return np.stack([np.cos(phi), np.sin(phi)], axis=-1), np.stack([l2, l1], axis=-1)


def phase_identifiability(
    X: np.ndarray, U: np.ndarray, cycles: np.ndarray, *, spread: float, phase: int = 0, n_rbf: int = 20,
    ridge: float = 1e-6, n_boot: int = 200, max_ci_deg: float = MAX_CI_DEG, min_cycles: int = 5,
    min_speed_spread: float = MIN_SPEED_SPREAD, seed: int = 0, window: int = 1,
) -> PhaseIdentifiability:
    """Identifiability of one phase's constraint from the subject's own cycles (module docstring).

    Parameters
    ----------
    X, U : ndarray (n, 2)
        States (rad) and actions (rad/s) of one subject, side and phase.
    cycles : ndarray of int (n,)
        Cycle id of each sample (the bootstrap resamples whole cycles).
    spread : float
        :func:`speed_spread` of the whole recording (all phases).
    phase : int
        Phase number, for the result only.
    n_rbf : int, default=20
        RBFs of the regression ``f`` (fewer if there are few samples).
    ridge : float
        Ridge of ``f`` relative to the mean diagonal of ``Phi^T Phi``.
    n_boot : int, default=200
    max_ci_deg : float, default=10
        Largest ``constraint_ci_deg`` that counts as identifiable.
    min_cycles : int, default=5
        Fewer cycles are never identifiable (the bootstrap would be meaningless).
    min_speed_spread : float, default=0.15
        Smallest ``spread`` that counts as several speeds.
    seed : int
    window : int, default=1
        Samples of a moving average of ``x`` and ``u`` within each cycle before
        the regression (:func:`gaitcli.samples.smooth_runs`): angle noise in
        ``x`` turns the residuals along the regression's gradient (0.5 deg noise,
        simulated stance: 2.6 deg pooled against the true 126.9; with 0.1 s of
        averaging 132.6), and in ``u`` it adds a floor.
    """
    X = smooth_runs(np.asarray(X, float), cycles, window)
    U = smooth_runs(np.asarray(U, float), cycles, window)
    ids, inverse = np.unique(cycles, return_inverse=True)
    n_cyc = int(ids.size)
    m = int(max(1, min(n_rbf, X.shape[0] // 10)))
    # the k-means centres from at most 1000 evenly spaced states (a live window's score: 61 -> 37 ms; same
    # identifiable flags, intervals within 0.1 deg on the 12 windows checked); the features use every state
    basis = fit_basis(X[:: max(1, -(-X.shape[0] // 1000))], m, seed=seed)
    Phi = basis(X)
    G = Phi.T @ Phi
    W = ridge_regression(Phi, U, ridge * float(np.trace(G)) / m)
    R = U - Phi @ W.T
    outer = R[:, :, None] * R[:, None, :]
    Cc = np.zeros((n_cyc, 2, 2))
    np.add.at(Cc, inverse, outer)
    scatter = Cc.sum(axis=0) / max(X.shape[0], 1)
    vec, lam = _major_direction(scatter)
    theta = float(_angle_deg(vec))
    ratio = float((lam[1] - lam[0]) / lam[0]) if lam[0] > 0 else float("inf")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_cyc, size=(n_boot, n_cyc))
    bvec, _ = _major_direction(Cc[idx].sum(axis=1))
    # signed difference to theta, wrapped to (-90, 90]
    diff = np.mod(_angle_deg(bvec) - theta + 90.0, 180.0) - 90.0
    lo, hi = np.quantile(diff, [0.025, 0.975])
    half = float(min(90.0, 0.5 * (hi - lo)))
    return PhaseIdentifiability(
        phase=int(phase), n_cycles=n_cyc, theta_deg=theta, constraint_ci_deg=half, task_ratio=ratio,
        speed_spread=float(spread), scatter=scatter,
        identifiable=bool(n_cyc >= min_cycles and half <= max_ci_deg and spread >= min_speed_spread),
    )


def speed_spread(cycles: np.ndarray) -> float:
    """Relative spread of the cycle durations of a recording, ``(d_90 - d_10) / d_50``.

    The duration of a cycle is its number of samples (every frame of an
    accepted cycle is a sample), so no frame rate is needed.  One speed gives
    about 0.05-0.10 (stride-time CV 2-4 %); two speeds 20 % apart give about 0.2.

    Parameters
    ----------
    cycles : ndarray of int
        Cycle id of every sample of the recording (all phases).
    """
    _, counts = np.unique(cycles, return_counts=True)
    if counts.size < 2:
        return 0.0
    d10, d50, d90 = np.quantile(counts.astype(float), [0.1, 0.5, 0.9])
    return float((d90 - d10) / d50)


@dataclass(frozen=True)
class CohortConstraint:
    """The healthy cohort's constraint of one phase, learnt in training (:func:`cohort_constraint`).

    Attributes
    ----------
    phase : int
    A : ndarray (1, 2)
        The cohort's constraint row: the major eigenvector of the training
        subjects' summed task-variation scatters (:func:`cohort_constraint`;
        sign-free, like ``N``).
    theta_deg : float
        Its angle (Eq. 10 convention), degrees in [0, 180).
    sd_deg : float
        SD of the subjects' angles about it (wrapped to +-90 deg).
    n : int
        Subject-sides it was estimated from.
    """

    phase: int
    A: np.ndarray
    theta_deg: float
    sd_deg: float
    n: int

    @property
    def N(self) -> np.ndarray:
        """``N_ref = I - A^T A``."""
        return np.eye(2) - self.A.T @ self.A

    def to_json(self) -> dict:
        return {"phase": self.phase, "A": self.A.ravel().tolist(), "theta_deg": self.theta_deg,
                "sd_deg": self.sd_deg, "n": self.n}

    @classmethod
    def from_json(cls, d: dict) -> "CohortConstraint":
        return cls(int(d["phase"]), np.asarray(d["A"], float).reshape(1, 2), float(d["theta_deg"]),
                   float(d["sd_deg"]), int(d["n"]))


def cohort_constraint(scatters: np.ndarray, phase: int) -> CohortConstraint:
    """:class:`CohortConstraint` from the training subjects' task-variation scatters of one phase.

    The constraint row is the major eigenvector of the summed scatters
    ``sum_i C_i`` (:attr:`PhaseIdentifiability.scatter`): under
    ``C_i = s_i a a^T + e_i I`` the sum is ``(sum s_i) a a^T + (sum e_i) I``,
    so the isotropic noise of every subject drops out and subjects with more
    task variation count more.  (The mean of each subject's unit direction let
    one noisy subject turn it: 0.5 deg angle noise, simulated stance, subjects at
    134, 176 and 56 deg against the true 126.9.)  Not Eq. (10) on Step 1's
    ``u_ns`` either, which gave 99 / 115 deg in phases 2 / 1 against the true
    114.0 / 126.9 deg (docs/validation.md, "Clinical validity").

    Parameters
    ----------
    scatters : ndarray (n, 2, 2)
        One scatter per training subject-side.
    phase : int

    Returns
    -------
    CohortConstraint
        ``sd_deg`` is the SD of the subjects' own major directions about the
        cohort's (a spread, for the record; it does not enter scoring).
    """
    scatters = np.asarray(scatters, float).reshape(-1, 2, 2)
    vec, _ = _major_direction(scatters.sum(axis=0))
    theta = float(_angle_deg(vec))
    own, _ = _major_direction(scatters)
    diff = np.mod(_angle_deg(own) - theta + 90.0, 180.0) - 90.0
    n = scatters.shape[0]
    sd = float(np.sqrt(np.mean(diff**2) * n / max(n - 1, 1)))
    return CohortConstraint(int(phase), vec.reshape(1, 2), theta, sd, int(n))
