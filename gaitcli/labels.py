"""One label per leg, with its reason: the APD of each phase and the speed-matched joint curves (issue #33).

A leg is ``abnormal`` when any of its indices lies above its healthy limit:

* the APD of the whole cycle against the limit of a recording like it
  (the paper's index and its own label, ``apd_label``, at 5 %);
* the APD term of each phase (Eq. 11 split by phase, ``APD = sum_k (N_k/N)
  APD_k``) against that phase's own healthy distribution
  (:meth:`gaitcli.model.ReferenceModel.phase_limits`), each at rate
  ``ALPHA_APD / K``;
* each kinematic feature (mean angle of each phase, excursion, per joint)
  against the healthy reference at the leg's own cadence
  (:mod:`gaitcli.bands`), the family at rate :data:`gaitcli.bands.ALPHA_KINEMATIC`.

By Bonferroni the combined false-alarm rate is at most the sum of the three
rates, :data:`NOMINAL_BOUND` (10 %); Bonferroni is loose for correlated
indices, and the rate measured on healthy legs scored leave-one-subject-out
is far lower (``benchmarks/real_deviations.py``, ``benchmarks/clinical_validity.py``).
The reason names the index furthest above its limit first, in plain words
with its size in degrees or as a ratio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.bands import ALPHA_KINEMATIC, KinematicDeviation
from gaitcli.calibration import ALPHA

#: The per-phase APD family's false-alarm rate.
ALPHA_APD = 0.025
#: Upper bound of the combined label's false-alarm rate: whole APD + phases + kinematic features.
NOMINAL_BOUND = ALPHA + ALPHA_APD + ALPHA_KINEMATIC


@dataclass(frozen=True)
class Finding:
    """One index above its healthy limit.

    Attributes
    ----------
    index : str
        ``"apd phase k"`` or a kinematic feature name (``"knee phase 2"``).
    severity : float
        How far above the limit: APD / limit, or |z| / limit.
    text : str
        Plain words, e.g. ``"knee flexion in pre-swing to mid-swing 18 deg below healthy at 112 steps/min"``.
    """

    index: str
    severity: float
    text: str


def _feature_text(name: str, deviation: float, cadence: float, phase_names: tuple[str, ...]) -> str:
    joint, what = name.split(" ", 1)
    size = f"{abs(deviation):.0f} deg"
    at = f"at {cadence:.0f} steps/min"
    if what == "excursion":
        return f"{joint} flexion excursion {size} {'larger' if deviation > 0 else 'smaller'} than healthy {at}"
    k = int(what.split()[1])
    where = phase_names[k - 1] if k <= len(phase_names) else what
    return f"{joint} flexion in {where} {size} {'above' if deviation > 0 else 'below'} healthy {at}"


def findings(apd: float, threshold: float, apd_phase, phase_thresholds, phases,
             kinematic: KinematicDeviation | None, phase_names: tuple[str, ...] = ()) -> list[Finding]:
    """Every index above its healthy limit, most severe first.

    Parameters
    ----------
    apd, threshold : float
        The whole APD and its healthy limit.
    apd_phase, phase_thresholds : sequence of float
        Per phase: the APD term and its healthy limit.
    phases : sequence of int
    kinematic : KinematicDeviation or None
        None when the model has no kinematic reference.
    phase_names : tuple of str
        Plain names of the phases (:func:`gaitcli.phases.phase_names`).

    Examples
    --------
    >>> [f.text for f in findings(0.5, 1.0, [0.1, 0.9], [0.2, 0.3], [1, 2], None, ("stance", "swing"))]
    ['APD in swing 3.0 times its healthy limit']
    """
    out = [Finding("apd", apd / threshold, f"APD {apd / threshold:.1f} times its healthy limit")] if apd > threshold \
        else []
    for k, value, limit in zip(phases, apd_phase, phase_thresholds):
        if value > limit:
            where = phase_names[k - 1] if k <= len(phase_names) else f"phase {k}"
            out.append(Finding(f"apd phase {k}", value / limit, f"APD in {where} {value / limit:.1f} times its "
                                                                "healthy limit"))
    return sorted(out + kinematic_findings(kinematic, phase_names), key=lambda f: -f.severity)


def kinematic_findings(kinematic: KinematicDeviation | None, phase_names: tuple[str, ...] = ()) -> list[Finding]:
    """The kinematic features above their healthy limit, most severe first (none without a deviation)."""
    if kinematic is None:
        return []
    out = [Finding(kinematic.names[j], abs(float(kinematic.z[j])) / kinematic.limit,
                   _feature_text(kinematic.names[j], float(kinematic.deviation_deg[j]), kinematic.cadence_spm,
                                 phase_names))
           for j in np.flatnonzero(kinematic.flagged)]
    return sorted(out, key=lambda f: -f.severity)


def label_of(found: list[Finding], *, apd: bool = True) -> tuple[str, str]:
    """``(label, reason)`` from :func:`findings` (``apd=False``: from :func:`kinematic_findings` alone)."""
    if not found:
        return "normal", ("every index within its healthy limit (the APD, the APD of each phase, the hip and knee "
                          "curves at this cadence)" if apd else
                          "the hip and knee curves lie within their healthy limits at this cadence")
    return "abnormal", "; ".join(f.text for f in found)
