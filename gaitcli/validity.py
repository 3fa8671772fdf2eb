"""A valid APD for the recording being scored: one speed or several, few cycles (issue 18).

Per phase k of the subject's recording the term is ``|N_ref,k (u - pi_ref(x))|^2``
with the healthy cohort's constraint of the phase
(:class:`~gaitcli.identifiability.ConstraintPrior`): Eq. (11) with the new
subject's nullspace component taken as ``N_ref u`` (exact when the subject's
constraint is the cohort's) instead of Step 1 and Eq. (10), which need
several speeds (Sec. 4.3.2).  ``APD = 1/(N sigma^2_ref) sum_k sum_n term``.
Whether the subject's own data could identify each phase's constraint is
measured and reported (:func:`gaitcli.identifiability.phase_identifiability`).

Why not Eq. (10) where it is identifiable: on the development run of
``benchmarks/clinical_validity.py`` (docs/validation.md) the per-phase mix
(Eq. 10 in identifiable phases, the cohort constraint elsewhere) flagged 32 %
of healthy legs walking at two speeds (limit-cycle reference) against 3 % for
the cohort constraint in every phase: the leave-one-subject-out APDs of
Eq. (10) phases come from whole training recordings (40 cycles, 5 speeds) and
cannot be cut like the scored recording without refitting Step 1.

The healthy limit is a prediction limit (:func:`gaitcli.calibration.prediction_limit`)
on leave-one-subject-out APDs of the training subjects cut to the scored
recording's cycles: each scored cycle matched to the training cycle closest in
duration (:func:`gaitcli.calibration.matched_reference`; the model and the
recording must share the frame rate).  When no valid APD can be given the
result says why and what to record instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from gaitcli.calibration import ALPHA, PredictionLimit, matched_reference, prediction_limit
from gaitcli.identifiability import (
    PhaseIdentifiability,
    phase_identifiability,
    projected_difference,
    speed_spread,
)

#: Fewest accepted cycles for a label (the bootstrap and the matched calibration need them).
MIN_CYCLES = 5
#: What to record when a recording is not assessable.
ADVICE_CYCLES = "record at least 10 accepted cycles per leg (e.g. 4-6 passes of a 10 m walkway)"
ADVICE_SPEEDS = ("record two trials at clearly different speeds (self-selected and fast, at least 20 % apart), "
                 "10-20 cycles each")
METHOD_COHORT = "cohort-constraint"


@dataclass(frozen=True)
class ValidApd:
    """The APD of one subject and side with its method, identifiability and healthy limit.

    Attributes
    ----------
    parts : list of (int, ndarray, ndarray)
        Per phase ``(k, squared differences (un-normalised), cycle ids)``.
    methods : dict of int to str
        :data:`METHOD_COHORT` per phase (how the term was computed).
    identifiability : tuple of PhaseIdentifiability
    limit : PredictionLimit or None
        None when not assessable.
    assessable : bool
    reason, advice : str
        Why not assessable and what to record instead (empty when assessable).
    n_cycles : int
    speed_spread : float
    """

    parts: list
    methods: dict
    identifiability: tuple[PhaseIdentifiability, ...]
    limit: PredictionLimit | None
    assessable: bool
    reason: str
    advice: str
    n_cycles: int
    speed_spread: float


def _not_assessable(ident, n_cycles, spread, reason, advice) -> ValidApd:
    return ValidApd([], {}, tuple(ident), None, False, reason, advice, n_cycles, spread)


def valid_apd(samples, policy: Callable, sigma2: float, priors: dict, fallback_cycles, *,
              alpha: float = ALPHA, seed: int = 0) -> ValidApd:
    """Score one subject and side validly for its recording (module docstring).

    Parameters
    ----------
    samples : Samples
        One subject and side.
    policy : callable
        ``pi_ref``.
    sigma2 : float
        ``sigma^2_ref``.
    priors : dict of int to ConstraintPrior
        The model's cohort constraints (empty for models without them).
    fallback_cycles : CycleTable or None
        The model's per-cycle LOSO sums (:func:`gaitcli.calibration.matched_reference`).
    alpha : float
        False-alarm rate of the limit.
    """
    cycle_ids, counts = np.unique(samples.cycle, return_counts=True)
    n_cycles = int(cycle_ids.size)
    spread = speed_spread(samples.cycle)
    phases = sorted(int(k) for k in np.unique(samples.phase))
    ident = [phase_identifiability(samples.X[samples.phase == k], samples.U[samples.phase == k],
                                   samples.cycle[samples.phase == k], spread=spread, phase=k, seed=seed)
             for k in phases]
    if n_cycles < MIN_CYCLES:
        return _not_assessable(ident, n_cycles, spread, f"only {n_cycles} accepted cycles (fewer than {MIN_CYCLES})",
                               ADVICE_CYCLES)
    missing = [k for k in phases if k not in priors]
    if missing or fallback_cycles is None or fallback_cycles.group.size == 0:
        return _not_assessable(ident, n_cycles, spread, "the model has no cohort constraint and matched "
                               "calibration (trained before gaitcli had them)",
                               "retrain the model with this gaitcli version, or " + ADVICE_SPEEDS)
    parts = []
    for k in phases:
        m = samples.phase == k
        parts.append((k, projected_difference(samples.X[m], samples.U[m], policy, priors[k].N), samples.cycle[m]))
    weights = {k: float(np.sum(samples.phase == k)) / samples.n for k in phases}
    values, n_groups = matched_reference(fallback_cycles, counts, weights, sigma2)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size < 2:
        return _not_assessable(ident, n_cycles, spread, "the model holds fewer than 2 healthy training subjects "
                               "with this recording's phases", "retrain the model on more healthy subjects")
    limit = prediction_limit(values, alpha=alpha, n=values.size)
    return ValidApd(parts, {k: METHOD_COHORT for k in phases}, tuple(ident), limit, True, "", "", n_cycles, spread)
