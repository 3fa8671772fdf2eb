"""The approximate policy difference (APD, Eq. 11) of one subject, two ways.

Eq. (11) is

    APD = 1 / (N sigma^2_ref) * sum_k sum_n |v_kn - N_k pi_ref(x_kn)|^2

with ``v`` the subject's nullspace component, ``N_k`` the subject's
constraint of phase k and ``sigma^2_ref`` the total variance of the reference
policy over its training states (:attr:`gaitcli.learning.NullspacePolicy.sigma2_`).

* :func:`approximate_policy_difference`: the paper's Algorithm 2, lines 1-6:
  per phase, ``v`` from Step 1 (Eq. 5) on the subject's data and ``N_k`` from
  it (Eq. 10, the minor eigenvectors of ``S = sum_n v_n v_n^T``).  It needs
  several walking speeds (Sec. 4.3.2; :mod:`gaitcli.identifiability`) and is
  kept for the reproduction of the paper (``benchmarks/validate.py``).
* :func:`cohort_policy_difference`, what ``gait score`` uses: ``N_k`` is the
  healthy cohort's constraint of the phase (:class:`~gaitcli.identifiability.CohortConstraint`,
  learnt in training) and ``v = N_k u``, which is exact when the subject's
  constraint is the cohort's (``A u = b`` gives ``N u = N pi``).  No Step 1,
  so it is valid for one speed and few cycles, deterministic and closed form
  (docs/validation.md, "Clinical validity").

The per-phase terms reported are the same sum restricted to phase k and
divided by ``N_k sigma^2_ref``, so ``APD = sum_k (N_k / N) APD_k``.

The "average template" baselines of Eq. (3) are scored on the same samples as
``1 / (N sigma^2_ref) sum_n |u_n - f(x_n)|^2`` (the joint-space differences of
the paper's Figs. 13, 16 and 17, normalised the same way), and
:mod:`gaitcli.calibration` turns healthy APDs into a limit.

This module works on arrays and fitted estimators only; the reference model
(:mod:`gaitcli.model`) uses it for its calibration and :mod:`gaitcli.scoring`
for new subjects.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from gaitcli.identifiability import CohortConstraint
from gaitcli.learning import NullspaceComponent, Step1Options, fit_nullspace_component
from gaitcli.nullspace import ConstraintEstimate, estimate_constraint
from gaitcli.samples import Samples, smooth_runs

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class PhaseFit:
    """Step 1 and Eq. 10 for one phase of one subject.

    Attributes
    ----------
    phase : int
    X, U : ndarray (n, d)
    cycles : ndarray of int (n,)
    component : NullspaceComponent
    V : ndarray (n, d)
        ``u_ns,new`` predicted at X.
    constraint : ConstraintEstimate
        Eq. (10) estimate; ``constraint.N`` is ``N_k^new``.
    """

    phase: int
    X: np.ndarray
    U: np.ndarray
    cycles: np.ndarray
    component: NullspaceComponent
    V: np.ndarray
    constraint: ConstraintEstimate


def fit_phases(
    samples: Samples, options: Step1Options = Step1Options(), n_rbf: dict[int, int] | None = None,
    prior: Policy | None = None,
) -> list[PhaseFit]:
    """Algorithm 2, lines 1-5: Step 1 and the constraint estimate per phase.

    ``samples`` must hold one subject and side.  ``n_rbf`` fixes the number of
    RBFs per phase (no cross-validation), as scoring does.  ``prior`` (scoring:
    the reference policy) is a second start of Eq. (5); the start with the lower
    Eq. (5) cost on the subject's own data wins, so a prior cannot pull the fit
    toward the reference, only out of a worse local minimum (on simulated
    phase-3 data the regression start ends with ``v`` along the task and a
    constraint estimate 45 deg off, at 10-30 times the cost).
    """
    fits = []
    for k in sorted(np.unique(samples.phase)):
        m = samples.phase == k
        X, U, cyc = samples.X[m], samples.U[m], samples.cycle[m]
        opts = replace(options, n_rbf=(n_rbf[int(k)],)) if n_rbf and int(k) in n_rbf else options
        comp = fit_nullspace_component(X, U, cyc, opts, prior=prior)
        V = comp.predict(X)
        fits.append(PhaseFit(int(k), X, U, cyc, comp, V, estimate_constraint(V)))
    return fits


@dataclass(frozen=True)
class APD:
    """An approximate policy difference and what it is made of.

    Attributes
    ----------
    value : float
        Eq. (11).
    phase_values : tuple of float
        Per-phase terms ``APD_k`` (see module docstring).
    phases : tuple of int
    n_samples, n_cycles : int
    cycle_sums, cycle_counts : ndarray
        Per-cycle sums of squared differences and sample counts (for the
        bootstrap over cycles).
    """

    value: float
    phase_values: tuple[float, ...]
    phases: tuple[int, ...]
    n_samples: int
    n_cycles: int
    cycle_sums: np.ndarray
    cycle_counts: np.ndarray


def _per_cycle(sq: np.ndarray, cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ids, inverse = np.unique(cycles, return_inverse=True)
    return np.bincount(inverse, weights=sq, minlength=ids.size), np.bincount(inverse, minlength=ids.size)


def _summarise(sq_by_phase: list[tuple[int, np.ndarray, np.ndarray]], sigma2: float) -> APD:
    all_sq = np.concatenate([sq for _, sq, _ in sq_by_phase])
    all_cyc = np.concatenate([c for _, _, c in sq_by_phase])
    sums, counts = _per_cycle(all_sq, all_cyc)
    return APD(
        value=float(all_sq.sum() / (all_sq.size * sigma2)),
        phase_values=tuple(float(sq.mean() / sigma2) for _, sq, _ in sq_by_phase),
        phases=tuple(k for k, _, _ in sq_by_phase),
        n_samples=int(all_sq.size),
        n_cycles=int(sums.size),
        cycle_sums=sums,
        cycle_counts=counts,
    )


def approximate_policy_difference(fits: list[PhaseFit], policy: Policy, sigma2_ref: float) -> APD:
    """Eq. (11): ``1/(N sigma^2_ref) sum_k sum_n |v_kn - N_k pi_ref(x_kn)|^2``.

    Parameters
    ----------
    fits : list of PhaseFit
        From :func:`fit_phases`.
    policy : callable
        ``pi_ref``, (n, d) states to (n, d) actions.
    sigma2_ref : float
        Total variance of ``pi_ref`` over its training states.
    """
    parts = []
    for f in fits:
        diff = f.V - policy(f.X) @ f.constraint.N.T  # v_kn - N_k pi_ref(x_kn)
        parts.append((f.phase, np.einsum("nd,nd->n", diff, diff), f.cycles))
    return _summarise(parts, sigma2_ref)


def projected_difference(X: np.ndarray, U: np.ndarray, policy: Policy, N: np.ndarray,
                         cycles: np.ndarray | None = None, window: int = 1) -> np.ndarray:
    """Per-sample ``|N (u_n - pi_ref(x_n))|^2``: the Eq. (11) term with ``v = N u``.

    With the constraint known, the nullspace component is exactly ``N u``
    (``A u = b`` gives ``N u = u - A^+ b = N pi``), so Step 1 is not needed.
    A change of walking speed changes only ``b``, which ``N`` removes when the
    subject's constraint is ``N``'s; where it differs, part of the task is
    seen as a policy difference (the price of borrowing the cohort's constraint).

    The difference ``N (u - pi_ref(x))`` may be averaged over ``window``
    samples of each cycle before it is squared (:func:`smooth_runs`): the
    Savitzky-Golay derivative of noisy angles adds white-ish noise to ``u``
    whose square would otherwise add a floor to every APD (0.5 deg angle noise
    on simulated gait: about 0.09 in units of ``sigma^2_ref``, against 0.004
    without noise), while a policy difference varies over the tenths of a
    second of a phase.  Step 1's regression on RBFs smooths the paper's
    ``u_ns`` the same way; averaging within a cycle keeps every cycle's term
    its own (:mod:`gaitcli.calibration` matches training cycles one by one).

    Parameters
    ----------
    X, U : ndarray (n, 2)
    policy : callable
        ``pi_ref``.
    N : ndarray (2, 2)
        Nullspace projector of the phase (:attr:`CohortConstraint.N`).
    cycles : ndarray of int (n,), optional
        Cycle id of each sample (needed when ``window > 1``).
    window : int, default=1
        Samples of the moving average (1: none).
    """
    D = (U - policy(X)) @ N.T
    if window > 1:
        D = smooth_runs(D, cycles, window)
    return np.einsum("nd,nd->n", D, D)


def _by_phase(samples: Samples):
    for k in sorted(int(k) for k in np.unique(samples.phase)):
        m = samples.phase == k
        yield k, samples.X[m], samples.U[m], samples.cycle[m]


def cohort_policy_difference(samples: Samples, policy: Policy, constraints: dict[int, CohortConstraint],
                             sigma2_ref: float, window: int = 1) -> APD:
    """Eq. (11) with the cohort's constraint per phase: ``1/(N sigma^2_ref) sum_k sum_n |N_k (u_kn - pi_ref(x_kn))|^2``.

    Parameters
    ----------
    samples : Samples
        One subject and side, phase-labelled.
    policy : callable
        ``pi_ref``.
    constraints : dict of int to CohortConstraint
        The cohort constraint of every phase present in ``samples``.
    sigma2_ref : float
    window : int, default=1
        Samples of the moving average of the difference (:func:`projected_difference`).
    """
    return _summarise([(k, projected_difference(X, U, policy, constraints[k].N, c, window), c)
                       for k, X, U, c in _by_phase(samples)], sigma2_ref)


def template_difference(samples: Samples, template: Policy, sigma2_ref: float, window: int = 1) -> APD:
    """Eq. (3) baseline difference ``1/(N sigma^2_ref) sum_n |u_n - f(x_n)|^2`` on the same samples.

    ``window``: the same moving average of ``u_n - f(x_n)`` as the APD's (:func:`smooth_runs`).
    """
    parts = []
    for k, X, U, c in _by_phase(samples):
        diff = smooth_runs(U - template(X), c, window)
        parts.append((k, np.einsum("nd,nd->n", diff, diff), c))
    return _summarise(parts, sigma2_ref)


def bootstrap_ci(apd: APD, sigma2_ref: float, *, n_boot: int = 500, level: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the APD, resampling whole cycles.

    The policy and constraints are held fixed, so the interval reflects the
    cycle-to-cycle variation of the subject's walking.
    """
    rng = np.random.default_rng(seed)
    n = apd.cycle_sums.size
    idx = rng.integers(0, n, size=(n_boot, n))
    values = apd.cycle_sums[idx].sum(axis=1) / (apd.cycle_counts[idx].sum(axis=1) * sigma2_ref)
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(values, [alpha, 1.0 - alpha])
    return float(low), float(high)
