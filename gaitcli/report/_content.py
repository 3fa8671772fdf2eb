"""What a report says, independent of its format: the dataclasses passed between the report modules.

:func:`gaitcli.report._assemble.assemble` builds a :class:`Report` from score
rows and a model; the renderers (:mod:`._html`, :mod:`._markdown`,
:mod:`._json`) and the figures (:mod:`._plots`) only read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from gaitcli.scoring import SubjectScore


@dataclass(frozen=True)
class HealthyBand:
    """Healthy range of an APD (overall or one phase) from the model's leave-one-subject-out scores.

    The band is ``exp(mean +- factor * sd)`` of the natural logarithms of the
    healthy values of whole training recordings, ``factor`` that of the
    prediction limit at the model's false-alarm rate
    (:func:`gaitcli.calibration.limit_factor`).  It describes the cohort; a
    score's label uses the limit matched to its own recording
    (``SubjectScore.threshold``).

    Attributes
    ----------
    phase : int
        Phase number, 0 for the overall APD.
    name : str
    values : tuple of float
        The healthy leave-one-subject-out values.
    mean_log, sd_log : float
    factor : float
        SDs of the band's half-width.
    """

    phase: int
    name: str
    values: tuple[float, ...]
    mean_log: float
    sd_log: float
    factor: float

    @classmethod
    def from_values(cls, phase: int, name: str, values: list[float], factor: float) -> "HealthyBand":
        logs = np.log(np.asarray(values, dtype=float))
        sd = float(logs.std(ddof=1)) if logs.size > 1 else float("nan")
        return cls(phase, name, tuple(float(v) for v in values), float(logs.mean()), sd, factor)

    @property
    def low(self) -> float:
        return float(np.exp(self.mean_log - self.factor * self.sd_log))

    @property
    def high(self) -> float:
        return float(np.exp(self.mean_log + self.factor * self.sd_log))

    @property
    def typical(self) -> float:
        """Geometric mean of the healthy values."""
        return float(np.exp(self.mean_log))

    def z(self, value: float) -> float:
        """``(ln value - mean_log) / sd_log``; NaN when the spread is unknown."""
        return float((math.log(value) - self.mean_log) / self.sd_log) if self.sd_log > 0 else float("nan")


@dataclass(frozen=True)
class PhaseResult:
    """The APD of one phase beside its healthy band."""

    phase: int
    name: str
    apd: float
    z: float
    band: HealthyBand


@dataclass(frozen=True)
class FileRecord:
    """A file named in the report with its SHA-256 (computed when the report was made)."""

    path: str
    sha256: str


@dataclass(frozen=True)
class Assessment:
    """One score row (a subject, side and session/group) with everything shown about it.

    Attributes
    ----------
    score : SubjectScore
        The row as ``gait score`` wrote it (:class:`gaitcli.scoring.SubjectScore`):
        APD, interval, z, label, baselines, and the recordings' curves and
        parameters (``score.gait``).
    phases : tuple of PhaseResult
        Each per-phase APD with its healthy band.
    headline : str
        The plain-words verdict.
    files : tuple of FileRecord
        The scored recordings with their SHA-256 (from the row).
    notes : tuple of str
        Warnings to show.
    """

    score: SubjectScore
    phases: tuple[PhaseResult, ...]
    headline: str
    files: tuple[FileRecord, ...]
    notes: tuple[str, ...] = ()

    @property
    def title(self) -> str:
        return self.score.group or "all recordings"


@dataclass(frozen=True)
class SubjectSection:
    """All assessments of one subject and side, in group order."""

    subject: str
    side: str
    assessments: tuple[Assessment, ...]

    @property
    def has_trend(self) -> bool:
        """True when several sessions/groups were scored (the trend plot is shown)."""
        return len(self.assessments) > 1

    @property
    def anchor(self) -> str:
        return "s-" + "".join(c if c.isalnum() else "-" for c in f"{self.subject}-{self.side}")


@dataclass(frozen=True, eq=False)
class ModelInfo:
    """The reference model as the report needs it.

    Attributes
    ----------
    file : FileRecord
    version : str
        gaitcli version that trained it.
    phases_spec, side, events : str
    phase_names : tuple of str
    cohort_subjects : tuple of str
    cohort_cycles, cohort_samples : int
    overall : HealthyBand
        Healthy band of the overall APD of whole training recordings.
    alpha : float
        The model's false-alarm rate of the healthy limit.
    bands : tuple of HealthyBand
        Healthy band of each phase.
    curve_mean, curve_sd : ndarray (101, 2)
        Reference hip/knee flexion over the normalised cycle (deg).
    phase_start_pct : ndarray (K,)
    policy : callable
        ``pi_ref``: (n, 2) states in rad to (n, 2) rad/s.
    training_files : tuple of FileRecord
    """

    file: FileRecord
    version: str
    phases_spec: str
    side: str
    events: str
    phase_names: tuple[str, ...]
    cohort_subjects: tuple[str, ...]
    cohort_cycles: int
    cohort_samples: int
    overall: HealthyBand
    alpha: float
    bands: tuple[HealthyBand, ...]
    curve_mean: np.ndarray
    curve_sd: np.ndarray
    phase_start_pct: np.ndarray
    policy: Callable[[np.ndarray], np.ndarray]
    training_files: tuple[FileRecord, ...]


@dataclass(frozen=True, eq=False)
class Report:
    """A whole report: the model, one section per subject and side, and when and by what it was made.

    ``not_assessable`` holds the subjects and sides ``gait score`` could not
    score (:class:`gaitcli.scoring.NotAssessable`), shown with the reason and
    what to record instead.
    """

    date: str
    software_version: str
    model: ModelInfo
    sections: tuple[SubjectSection, ...]
    not_assessable: tuple = ()
