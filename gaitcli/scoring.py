"""Scoring subjects against a fitted reference model: the library side of ``gait score``.

:func:`score_subject` scores one subject and side against a
:class:`~gaitcli.model.ReferenceModel`: the APD of Eq. (11) with the
cohort's constraint per phase (:func:`gaitcli.apd.cohort_policy_difference`),
the healthy limit of a recording like this one (:meth:`ReferenceModel.healthy_limit`)
and how well the subject's own data would identify each phase's constraint
(:mod:`gaitcli.identifiability`); :func:`score_legs`
groups analysed legs into subjects (and sessions) and scores them as
independent tasks; :class:`SubjectScore` is the one schema of a score row
(``to_json`` / ``from_json``), read back by ``gait report``.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from gaitcli import __version__
from gaitcli.apd import bootstrap_ci, cohort_policy_difference, template_difference
from gaitcli.bands import KinematicDeviation, deviation_from_json, deviation_to_json
from gaitcli.dataset import sha256_file
from gaitcli.errors import GaitDataError
from gaitcli.identifiability import phase_identifiability, speed_spread
from gaitcli.labels import ALPHA_APD, findings, kinematic_findings, label_of
from gaitcli.model import ReferenceModel, cycle_set
from gaitcli.modelfile import jsonable
from gaitcli.parallel import Backend, call, parallel_map
from gaitcli.personal import PersonalReference, personal_reference  # issue #22
from gaitcli.phases import phase_names
from gaitcli.pipeline import LegCycles, Pipeline, cycles_table
from gaitcli.samples import Samples, collect_samples, cycle_curves
from gaitcli.settings import MIN_PHASE_CYCLES

if TYPE_CHECKING:
    import pandas as pd

#: Points of the normalised cycle (0-100 %) of the curves in a score row.
CURVE_POINTS = 101
#: Decimals of the curve values (degrees) written to score rows.
CURVE_DECIMALS = 3
#: (cycles table column, name, unit) of the spatiotemporal parameters.
PARAMETERS = (
    ("duration_s", "Stride time", "s"),
    ("cadence_spm", "Cadence", "steps/min"),
    ("stance_pct", "Stance", "% of cycle"),
    ("stride_length_m", "Stride length", "m"),
    ("speed_mps", "Walking speed", "m/s"),
)
SYMMETRY = (("stride_time_si_pct", "Stride time symmetry index"), ("stance_si_pct", "Stance symmetry index"))


def _num(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


def _float(x) -> float:
    return float("nan") if x is None else float(x)


@dataclass(frozen=True)
class ParameterStat:
    """One spatiotemporal parameter: mean and SD over accepted cycles, scored side and other side.

    Attributes
    ----------
    name, unit : str
    mean, sd : float
        Scored side (NaN when not measurable, e.g. no positions for speed).
    other_mean, other_sd : float
        The other leg of the same files (NaN when absent).
    n, other_n : int
        Accepted cycles behind the values.
    """

    name: str
    unit: str
    mean: float
    sd: float
    other_mean: float
    other_sd: float
    n: int
    other_n: int


@dataclass(frozen=True, eq=False)
class GaitSummary:
    """What a report shows of the scored recordings, so that ``gait report`` never re-reads them.

    Attributes
    ----------
    curves : ndarray (n_cycles, 101, 2)
        Hip and knee flexion (deg) of every accepted cycle over the normalised
        cycle, linearly interpolated, rounded to :data:`CURVE_DECIMALS`.
    phase_starts_pct : ndarray (n_cycles, K)
        Where each phase starts, percent of the cycle (phase 1 at 0).
    parameters : tuple of ParameterStat
        Stride time, cadence, stance, stride length, speed.
    symmetry : tuple of (str, float)
        Left/right symmetry indices in percent (NaN with one leg).
    other_side : str
    n_candidate, n_accepted : int
        Candidate and accepted cycles of the scored side.
    rejections : tuple of (str, int)
        Why cycles were rejected, with counts, most frequent first.
    phase_rules : tuple of (str, int)
        Which rules set the phase boundaries of the accepted cycles
        (``"table2+table2"``, ``"fallback:most-posterior+table2"``, ...), with
        counts, most frequent first, so a reader sees when a fallback was used.
    """

    curves: np.ndarray
    phase_starts_pct: np.ndarray
    parameters: tuple[ParameterStat, ...]
    symmetry: tuple[tuple[str, float], ...]
    other_side: str
    n_candidate: int
    n_accepted: int
    rejections: tuple[tuple[str, int], ...]
    phase_rules: tuple[tuple[str, int], ...] = ()

    def mean_phase_starts(self) -> np.ndarray:
        """Mean start of each phase in percent of the cycle (K,)."""
        if self.phase_starts_pct.shape[0] == 0:
            return np.full(self.phase_starts_pct.shape[1], np.nan)
        return np.nanmean(self.phase_starts_pct, axis=0)

    @classmethod
    def from_legs(cls, scored: list[LegCycles], other: list[LegCycles], side: str, n_phases: int) -> "GaitSummary":
        """Curves, parameters and rejections of ``scored`` (one side), with ``other`` for the other-side column."""
        samples = collect_samples(scored)
        if samples.n:
            curves, starts = cycle_curves(samples, CURVE_POINTS)
        else:
            curves, starts = np.empty((0, CURVE_POINTS, 2)), np.empty((0, n_phases))
        table = cycles_table([*scored, *other], n_phases)
        accepted = table[table.accepted.astype(bool)] if not table.empty else table
        this = accepted[accepted.side == side] if not accepted.empty else accepted
        other_side = "right" if side == "left" else "left"
        rest = accepted[accepted.side == other_side] if not accepted.empty else accepted
        parameters = []
        for column, name, unit in PARAMETERS:
            (mean, sd, n), (o_mean, o_sd, o_n) = _stat(this, column), _stat(rest, column)
            parameters.append(ParameterStat(name, unit, mean, sd, o_mean, o_sd, n, o_n))
        symmetry = []
        for column, name in SYMMETRY:
            per_file = accepted.groupby("file")[column].first().to_numpy(dtype=float) if not accepted.empty else []
            values = np.asarray(per_file, dtype=float)
            values = values[np.isfinite(values)]
            symmetry.append((name, float(values.mean()) if values.size else float("nan")))
        candidates = [c for lc in scored for c in lc.cycles]
        reasons = Counter(c.reason for c in candidates if not c.accepted)
        rules = Counter("+".join(p.rules) for lc in scored for p in lc.phased)
        return cls(
            curves=np.round(curves, CURVE_DECIMALS),
            phase_starts_pct=starts,
            parameters=tuple(parameters),
            symmetry=tuple(symmetry),
            other_side=other_side,
            n_candidate=len(candidates),
            n_accepted=sum(c.accepted for c in candidates),
            rejections=tuple(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
            phase_rules=tuple(sorted(rules.items(), key=lambda kv: (-kv[1], kv[0]))),
        )

    def to_json(self) -> dict:
        return {
            "curves_deg": [[[_num(v) for v in c[:, j]] for j in range(2)] for c in self.curves],
            "phase_starts_pct": [[_num(v) for v in row] for row in self.phase_starts_pct],
            "parameters": [{"name": p.name, "unit": p.unit, "mean": _num(p.mean), "sd": _num(p.sd), "n": p.n,
                            "other_mean": _num(p.other_mean), "other_sd": _num(p.other_sd), "other_n": p.other_n}
                           for p in self.parameters],
            "symmetry_pct": {name: _num(v) for name, v in self.symmetry},
            "other_side": self.other_side,
            "n_candidate": self.n_candidate,
            "n_accepted": self.n_accepted,
            "rejections": {reason: n for reason, n in self.rejections},
            "phase_rules": {rule: n for rule, n in self.phase_rules},
        }

    @classmethod
    def from_json(cls, d: dict, n_phases: int) -> "GaitSummary":
        """Inverse of :meth:`to_json` (raises KeyError/TypeError/ValueError on malformed input)."""
        curves = np.array([[[_float(v) for v in leg] for leg in c] for c in d["curves_deg"]], dtype=float)
        curves = curves.transpose(0, 2, 1) if curves.size else np.empty((0, CURVE_POINTS, 2))
        if curves.shape[1:] != (CURVE_POINTS, 2):
            raise ValueError(f"curves_deg of shape {curves.shape}; expected (cycles, 2, {CURVE_POINTS})")
        starts = np.array([[_float(v) for v in row] for row in d["phase_starts_pct"]], dtype=float)
        starts = starts if starts.size else np.empty((0, n_phases))
        if starts.shape != (curves.shape[0], n_phases):
            raise ValueError(f"phase_starts_pct of shape {starts.shape}; expected ({curves.shape[0]}, {n_phases})")
        parameters = tuple(
            ParameterStat(str(p["name"]), str(p["unit"]), _float(p["mean"]), _float(p["sd"]), _float(p["other_mean"]),
                          _float(p["other_sd"]), int(p["n"]), int(p["other_n"]))
            for p in d["parameters"]
        )
        return cls(curves, starts, parameters, tuple((str(k), _float(v)) for k, v in d["symmetry_pct"].items()),
                   str(d["other_side"]), int(d["n_candidate"]), int(d["n_accepted"]),
                   tuple((str(k), int(v)) for k, v in d["rejections"].items()),
                   tuple((str(k), int(v)) for k, v in d["phase_rules"].items()))


def _stat(df: "pd.DataFrame", column: str) -> tuple[float, float, int]:
    values = df[column].to_numpy(dtype=float) if column in df else np.empty(0)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan"), 0
    sd = float(values.std(ddof=1)) if values.size > 1 else float("nan")
    return float(values.mean()), sd, int(values.size)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _is_positive(v) -> bool:
    return _is_number(v) and v > 0


def _is_ci(v) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v) and v[0] <= v[1]


def _is_str_list(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _is_sha256(v) -> bool:
    return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)


#: Every key of a score row with (check, what is expected); :meth:`SubjectScore.from_json` applies them.
FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "subject": (lambda v: isinstance(v, str) and bool(v), "a non-empty string"),
    "side": (lambda v: v in ("left", "right"), '"left" or "right"'),
    "group": (lambda v: isinstance(v, str), 'a string ("" without sessions)'),
    "n_cycles": (_is_count, "a whole number >= 0"),
    "n_samples": (_is_count, "a whole number >= 0"),
    "apd": (_is_positive, "a positive number"),
    "apd_ci": (_is_ci, "[low, high], two numbers with low <= high"),
    "apd_phase": (lambda v: isinstance(v, list) and bool(v) and all(_is_positive(x) for x in v),
                  "a list of positive numbers, one per phase"),
    "phases": (lambda v: isinstance(v, list) and bool(v) and all(_is_count(x) and x >= 1 for x in v),
               "a list of phase numbers 1..K"),
    "z": (lambda v: v is None or _is_number(v), "a number or null"),
    "label": (lambda v: v in ("normal", "abnormal"), '"normal" or "abnormal"'),
    "threshold": (_is_positive, "a positive number"),
    "baselines": (lambda v: isinstance(v, dict) and bool(v) and all(isinstance(k, str) and _is_number(x)
                                                                    for k, x in v.items()),
                  'an object of numbers, e.g. {"linear": 0.1, "rbf": 0.2}'),
    "false_alarm_rate": (lambda v: _is_number(v) and 0 < v < 0.5, "the limit's nominal false-alarm rate (0..0.5)"),
    "false_alarm_interval": (lambda v: _is_ci(v) and 0 <= v[0] and v[1] <= 1,
                             "[low, high] of the limit's actual false-alarm rate (0..1)"),
    "limit_subjects": (lambda v: _is_count(v) and v >= 2, "the number of training subjects behind the limit (>= 2)"),
    "cycles_outside_reference": (_is_count, "the number of cycles left out, slower or faster than every training cycle"),
    "constraint_theta_deg": (lambda v: isinstance(v, list) and all(_is_number(x) for x in v),
                             "a list of angles in degrees, one per phase"),
    "constraint_ci_deg": (lambda v: isinstance(v, list) and all(_is_number(x) for x in v),
                          "a list of interval half-widths in degrees, one per phase"),
    "identifiable": (lambda v: isinstance(v, list) and all(isinstance(x, bool) for x in v),
                     "a list of true/false, one per phase"),
    "files": (lambda v: _is_str_list(v) and bool(v), "a non-empty list of file paths"),
    "file_sha256": (lambda v: isinstance(v, list) and all(_is_sha256(x) for x in v), "a list of SHA-256 digests"),
    "pipeline": (lambda v: isinstance(v, dict), "the settings object of the model (events, phases, filter)"),
    "gait": (lambda v: isinstance(v, dict), "the cycles' curves and parameters written by gait score"),
    # issue #34: optional (rows written before it load unchanged)
    "events_check": (lambda v: isinstance(v, str), "the event check in words (a string)"),
    "model_sha256": (_is_sha256, "the model's SHA-256 (64 hex digits)"),
    "version": (lambda v: isinstance(v, str), "the gaitcli version string"),
    # issue #22: optional (rows written before it load unchanged); checked by PersonalReference.from_json
    "personal": (lambda v: v is None or isinstance(v, dict), "the personal healthy reference object (or absent)"),
    # issue #33: optional as a group (rows written before it load, their label being the APD's)
    "apd_label": (lambda v: v in ("normal", "abnormal"), '"normal" or "abnormal" (the whole APD against threshold)'),
    "label_reason": (lambda v: isinstance(v, str) and bool(v), "a non-empty string"),
    "apd_phase_threshold": (lambda v: isinstance(v, list) and bool(v) and all(_is_positive(x) for x in v),
                            "a list of positive numbers, one per phase"),
    "kinematics": (lambda v: v is None or isinstance(v, dict), "the kinematic deviation object (or null)"),
}
#: Keys of :data:`FIELDS` a row may omit.
OPTIONAL_FIELDS = frozenset({"personal", "events_check", "apd_label", "label_reason", "apd_phase_threshold",
                             "kinematics", "kinematic_label", "kinematic_reason"})
#: The keys of issue #33, present all together or not at all.
LABEL_FIELDS = ("apd_label", "label_reason", "apd_phase_threshold", "kinematics")


@dataclass(frozen=True, eq=False, kw_only=True)
class ScoreRow:
    """What every row of ``gait score`` has: who, which recordings, with which settings, what they show.

    Attributes
    ----------
    subject, side, group : str
    n_cycles : int
        Accepted cycles.
    files : tuple of str
        Recordings as the user gave them; ``file_sha256`` their digests.
    pipeline : dict
        The settings the recordings were analysed with (the model's,
        :meth:`gaitcli.pipeline.Pipeline.to_dict`).
    gait : GaitSummary
        What the report shows of the recordings.
    model_sha256, version : str
    events_check : str
        The plausibility check of the events of the scored legs
        (:meth:`gaitcli.pipeline.LegCycles.events_check`; distinct texts joined
        by `` | ``; "" in rows written before it).
    """

    subject: str
    side: str
    group: str
    n_cycles: int
    files: tuple[str, ...]
    file_sha256: tuple[str, ...]
    pipeline: dict
    gait: GaitSummary
    model_sha256: str = ""
    version: str = __version__
    events_check: str = ""


@dataclass(frozen=True, eq=False, kw_only=True)
class SubjectScore(ScoreRow):
    """The result of scoring one subject (or one session of a subject) and side: one score row.

    Attributes (beyond :class:`ScoreRow`)
    -------------------------------------
    n_samples : int
        Samples scored.
    apd : float
        Eq. (11).
    apd_ci : (float, float)
        Bootstrap interval over cycles.
    apd_phase : tuple of float
        Per-phase terms (``APD = sum_k (N_k / N) APD_k``).
    phases : tuple of int
    z : float
        ``(ln APD - mean) / sd`` of the matched healthy values.
    label : {"normal", "abnormal"}
        The leg's label: abnormal when the APD of a phase or a kinematic
        feature lies above its healthy limit (:mod:`gaitcli.labels`).
    label_reason : str
        Which indices, in plain words (or that all lie within their limits).
    apd_label : {"normal", "abnormal"}
        The paper's label: the whole APD against ``threshold``.
    apd_phase_threshold : tuple of float
        Per phase, the healthy limit of that phase's APD term at rate
        ``ALPHA_APD / K`` (:meth:`ReferenceModel.phase_limits`).
    kinematics : KinematicDeviation or None
        The leg's joint-curve features against the healthy reference at its
        cadence (:mod:`gaitcli.bands`); None when the model has none.
    threshold : float
        The healthy limit of this recording (:meth:`ReferenceModel.healthy_limit`).
    false_alarm_rate : float
        The limit's nominal false-alarm rate.
    false_alarm_interval : (float, float)
        90 % interval of its actual false-alarm rate (it is estimated from
        ``limit_subjects`` healthy subjects).
    limit_subjects : int
    cycles_outside_reference : int
        Accepted cycles slower or faster than every training cycle
        (:meth:`ReferenceModel.within_speeds`), left out of the APD and its
        limit: the healthy APD at a speed the cohort never walked is unknown.
        ``n_cycles`` counts the cycles scored, without these.
    baselines : dict
        Eq. (3) template differences, normalised like the APD.
    constraint_theta_deg : tuple of float
        The cohort constraint angle per phase used for the APD.
    constraint_ci_deg : tuple of float
        Per phase, the half-width of the 95 % bootstrap interval of the
        constraint direction seen in the subject's own data
        (:func:`gaitcli.identifiability.phase_identifiability`).
    identifiable : tuple of bool
        Per phase, whether the subject's own data would identify the
        constraint (narrow interval and several speeds).
    personal : PersonalReference or None
        The personal healthy reference (issue #22, :mod:`gaitcli.personal`);
        None when not computed (recordings at different frame rates, or rows
        written before it).
    """

    n_samples: int
    apd: float
    apd_ci: tuple[float, float]
    apd_phase: tuple[float, ...]
    phases: tuple[int, ...]
    z: float
    label: str
    threshold: float
    false_alarm_rate: float
    false_alarm_interval: tuple[float, float]
    limit_subjects: int
    cycles_outside_reference: int
    baselines: dict[str, float]
    constraint_theta_deg: tuple[float, ...]
    constraint_ci_deg: tuple[float, ...]
    identifiable: tuple[bool, ...]
    label_reason: str = ""
    apd_label: str = ""
    apd_phase_threshold: tuple[float, ...] = ()
    kinematics: KinematicDeviation | None = None
    personal: PersonalReference | None = None

    def to_json(self) -> dict:
        """The JSON line of ``gait score --format json`` (keys in :data:`FIELDS` order)."""
        out = {
            "subject": self.subject, "side": self.side, "group": self.group, "n_cycles": self.n_cycles,
            "n_samples": self.n_samples, "apd": self.apd, "apd_ci": list(self.apd_ci),
            "apd_phase": list(self.apd_phase), "phases": list(self.phases), "z": self.z, "label": self.label,
            "threshold": self.threshold, "false_alarm_rate": self.false_alarm_rate,
            "false_alarm_interval": list(self.false_alarm_interval), "limit_subjects": self.limit_subjects,
            "cycles_outside_reference": self.cycles_outside_reference, "baselines": dict(self.baselines),
            "constraint_theta_deg": list(self.constraint_theta_deg),
            "constraint_ci_deg": list(self.constraint_ci_deg), "identifiable": list(self.identifiable),
            "files": list(self.files), "file_sha256": list(self.file_sha256), "pipeline": self.pipeline,
            "gait": self.gait.to_json(), "events_check": self.events_check, "model_sha256": self.model_sha256,
            "version": self.version,
        }
        if self.personal is not None:
            out["personal"] = self.personal.to_json()
        if self.apd_label:
            out |= {"apd_label": self.apd_label, "label_reason": self.label_reason,
                    "apd_phase_threshold": list(self.apd_phase_threshold),
                    "kinematics": None if self.kinematics is None else deviation_to_json(self.kinematics)}
        return jsonable(out)

    @classmethod
    def from_json(cls, row: Any, *, file: str, line: int) -> "SubjectScore":
        """A checked score from one parsed JSON line.

        Raises
        ------
        GaitDataError
            Not an object, a missing key, a value of the wrong kind, or values
            that contradict each other (an APD outside its own interval, a
            label that does not follow from the APD and the threshold, per-phase
            lists of different lengths), naming the file and line.
        """
        where = f"line {line}"
        _check_fields(row, FIELDS, file, line)
        k = len(row["phases"])
        for key in ("apd_phase", "constraint_theta_deg", "constraint_ci_deg", "identifiable"):
            if len(row[key]) != k:
                raise GaitDataError(f"{len(row[key])} {key} values for {k} phases; expected one per phase",
                                    file=file, where=where)
        low, high = row["apd_ci"]
        if not low <= row["apd"] <= high:
            raise GaitDataError(f"apd {row['apd']:.6g} lies outside its own interval [{low:.6g}, {high:.6g}]",
                                file=file, where=where)
        apd_label = "abnormal" if row["apd"] > row["threshold"] else "normal"
        kinematics = _check_label(row, apd_label, k, file, where)
        gait = _gait_from_json(row, k, file, line)
        _check_counts(row, gait, file, line)
        if row["n_cycles"] > row["n_samples"]:
            raise GaitDataError(f"n_cycles {_count_text(row['n_cycles'])} is more than n_samples "
                                f"{_count_text(row['n_samples'])}; every scored cycle has samples",
                                file=file, where=where)
        personal = _personal_from_json(row, k, file, line)
        return cls(
            subject=row["subject"], side=row["side"], group=row["group"], n_cycles=row["n_cycles"],
            n_samples=row["n_samples"], apd=float(row["apd"]), apd_ci=(float(low), float(high)),
            apd_phase=tuple(float(v) for v in row["apd_phase"]), phases=tuple(row["phases"]),
            z=float("nan") if row["z"] is None else float(row["z"]), label=row["label"],
            threshold=float(row["threshold"]), false_alarm_rate=float(row["false_alarm_rate"]),
            false_alarm_interval=tuple(float(v) for v in row["false_alarm_interval"]),
            limit_subjects=row["limit_subjects"], cycles_outside_reference=row["cycles_outside_reference"],
            baselines={k: float(v) for k, v in row["baselines"].items()},
            constraint_theta_deg=tuple(float(v) for v in row["constraint_theta_deg"]),
            constraint_ci_deg=tuple(float(v) for v in row["constraint_ci_deg"]),
            identifiable=tuple(row["identifiable"]), label_reason=row.get("label_reason", ""),
            apd_label=row.get("apd_label", ""), apd_phase_threshold=tuple(row.get("apd_phase_threshold", ())),
            kinematics=kinematics, files=tuple(row["files"]), file_sha256=tuple(row["file_sha256"]), pipeline=row["pipeline"], gait=gait,
            model_sha256=row["model_sha256"], version=row["version"], personal=personal,
            events_check=row.get("events_check", ""),
        )


def _check_label(row: dict, apd_label: str, n_phases: int, file: str, where: str) -> KinematicDeviation | None:
    """The labels of a score row follow from its numbers; returns its kinematic deviation.

    A row written before issue #33 (no ``apd_label``) is labelled by the whole
    APD; a newer one carries every key of :data:`LABEL_FIELDS`, ``apd_label``
    follows from the whole APD and ``label`` from the per-phase terms and the
    kinematic features (:func:`gaitcli.labels.findings`).
    """
    present = [key for key in LABEL_FIELDS if key in row]
    if not present:
        if row["label"] != apd_label:
            raise GaitDataError(f"label {row['label']!r} contradicts apd {row['apd']:.6g} against threshold "
                                f"{row['threshold']:.6g} (expected {apd_label!r})", file=file, where=where)
        return None
    if len(present) != len(LABEL_FIELDS):
        missing = next(key for key in LABEL_FIELDS if key not in row)
        raise GaitDataError(f"no key {missing!r} beside {present[0]!r}; expected the score of gait score "
                            "--format json", file=file, where=where)
    if row["apd_label"] != apd_label:
        raise GaitDataError(f"apd_label {row['apd_label']!r} contradicts apd {row['apd']:.6g} against threshold "
                            f"{row['threshold']:.6g} (expected {apd_label!r})", file=file, where=where)
    if len(row["apd_phase_threshold"]) != n_phases:
        raise GaitDataError(f"{len(row['apd_phase_threshold'])} apd_phase_threshold values for {n_phases} phases; "
                            "expected one per phase", file=file, where=where)
    kinematics = None if row["kinematics"] is None else _kinematics_from_json(row["kinematics"], file, where)
    label, _ = label_of(findings(row["apd"], row["threshold"], row["apd_phase"], row["apd_phase_threshold"],
                                 row["phases"], kinematics))
    if row["label"] != label:
        raise GaitDataError(f"label {row['label']!r} contradicts the per-phase APD limits and the kinematic "
                            f"features (expected {label!r})", file=file, where=where)
    return kinematics


def _personal_from_json(row: dict, n_phases: int, file: str, line: int) -> PersonalReference | None:
    """The optional ``personal`` block (issue #22), checked."""
    if row.get("personal") is None:
        return None
    try:
        personal = PersonalReference.from_json(row["personal"])
    except (KeyError, TypeError, ValueError) as exc:
        raise GaitDataError(f"personal block malformed ({type(exc).__name__}: {exc}); expected the output of "
                            "gait score", file=file, where=f"line {line}: personal") from None
    if list(personal.phases) != list(row["phases"]):
        raise GaitDataError(f"personal block has phases {list(personal.phases)}, the row {row['phases']}",
                            file=file, where=f"line {line}: personal")
    return personal


NOT_ASSESSABLE = "not assessable"
#: Keys of a "not assessable" row, with (check, what is expected).
NOT_ASSESSABLE_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    key: FIELDS[key] for key in ("subject", "side", "group", "n_cycles", "files", "file_sha256", "pipeline", "gait",
                                 "events_check", "model_sha256", "version")
} | {
    "label": (lambda v: v == NOT_ASSESSABLE, f'"{NOT_ASSESSABLE}"'),
    "reason": (lambda v: isinstance(v, str) and bool(v), "a non-empty string"),
    "advice": (lambda v: isinstance(v, str), "a string"),
    # issue #33: optional (rows written before it, or legs without cycles or a kinematic reference)
    "kinematic_label": (lambda v: v in ("normal", "abnormal"), '"normal" or "abnormal"'),
    "kinematic_reason": (lambda v: isinstance(v, str) and bool(v), "a non-empty string"),
    "kinematics": FIELDS["kinematics"],
}
#: The keys a not-assessable row carries when its joint curves could be compared (all or none).
KINEMATIC_ONLY_FIELDS = ("kinematic_label", "kinematic_reason", "kinematics")


@dataclass(frozen=True, eq=False, kw_only=True)
class NotAssessable(ScoreRow):
    """A subject and side that could not be scored, with the reason and what to record instead.

    ``gait score`` writes it as its own row (``label: "not assessable"``), so
    one such subject never stops a batch: the others are scored exactly as if
    it were absent.

    Attributes (beyond :class:`ScoreRow`)
    -------------------------------------
    reason : str
        Why no APD could be computed.
    advice : str
        What to record instead, in plain words.
    kinematics : KinematicDeviation or None
        The joint curves against the healthy reference at the leg's cadence
        (:mod:`gaitcli.bands`), which needs only one accepted cycle; None
        without accepted cycles or a kinematic reference in the model.
    kinematic_label, kinematic_reason : str
        The label those curves give alone, and why (``""`` without them).
    """

    reason: str
    advice: str
    kinematics: KinematicDeviation | None = None
    kinematic_label: str = ""
    kinematic_reason: str = ""
    label = NOT_ASSESSABLE

    def to_json(self) -> dict:
        out = {
            "subject": self.subject, "side": self.side, "group": self.group, "label": self.label,
            "reason": self.reason, "advice": self.advice, "n_cycles": self.n_cycles, "files": list(self.files),
            "file_sha256": list(self.file_sha256), "pipeline": self.pipeline, "gait": self.gait.to_json(),
            "events_check": self.events_check, "model_sha256": self.model_sha256, "version": self.version,
        }
        if self.kinematics is not None:
            out |= {"kinematic_label": self.kinematic_label, "kinematic_reason": self.kinematic_reason,
                    "kinematics": deviation_to_json(self.kinematics)}
        return jsonable(out)

    @classmethod
    def from_json(cls, row: dict, *, file: str, line: int) -> "NotAssessable":
        """A checked not-assessable row (raises GaitDataError naming the file and line)."""
        _check_fields(row, NOT_ASSESSABLE_FIELDS, file, line)
        try:
            n_phases = Pipeline.from_dict(row["pipeline"]).phases.n_phases
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise GaitDataError(f"pipeline malformed ({exc}); expected the settings written by gait score",
                                file=file, where=f"line {line}: pipeline") from None
        gait = _gait_from_json(row, n_phases, file, line)
        _check_counts(row, gait, file, line)
        kinematics = _kinematic_only(row, file, f"line {line}")
        return cls(subject=row["subject"], side=row["side"], group=row["group"], n_cycles=row["n_cycles"],
                   reason=row["reason"], advice=row["advice"], kinematics=kinematics,
                   kinematic_label=row.get("kinematic_label", ""), kinematic_reason=row.get("kinematic_reason", ""),
                   files=tuple(row["files"]),
                   file_sha256=tuple(row["file_sha256"]), pipeline=row["pipeline"], gait=gait,
                   model_sha256=row["model_sha256"], version=row["version"], events_check=row.get("events_check", ""))


def _kinematics_from_json(block, file: str, where: str) -> KinematicDeviation:
    """A row's ``kinematics`` block (:func:`gaitcli.bands.deviation_from_json`), as a one-line data error."""
    try:
        return deviation_from_json(block)
    except (KeyError, TypeError, ValueError) as exc:
        raise GaitDataError(f"kinematics malformed ({type(exc).__name__}: {exc}); expected the output of gait score",
                            file=file, where=f"{where}: kinematics") from None


def _kinematic_only(row: dict, file: str, where: str) -> KinematicDeviation | None:
    """The kinematic block of a not-assessable row, checked: all of :data:`KINEMATIC_ONLY_FIELDS` or none,
    and a ``kinematic_label`` that follows from the features."""
    present = [key for key in KINEMATIC_ONLY_FIELDS if key in row]
    if not present:
        return None
    if len(present) != len(KINEMATIC_ONLY_FIELDS) or row["kinematics"] is None:
        raise GaitDataError(f"{', '.join(present)} without the other keys of {', '.join(KINEMATIC_ONLY_FIELDS)}; "
                            "expected the output of gait score", file=file, where=where)
    kinematics = _kinematics_from_json(row["kinematics"], file, where)
    label, _ = label_of(kinematic_findings(kinematics), apd=False)
    if row["kinematic_label"] != label:
        raise GaitDataError(f"kinematic_label {row['kinematic_label']!r} contradicts the kinematic features "
                            f"(expected {label!r})", file=file, where=where)
    return kinematics


def _check_fields(row, fields: dict, file: str, line: int) -> None:
    where = f"line {line}"
    if not isinstance(row, dict):
        raise GaitDataError(f"a JSON {type(row).__name__}; expected an object with the keys of gait score",
                            file=file, where=where)
    for key, (ok, expected) in fields.items():
        if key not in row and key in OPTIONAL_FIELDS:
            continue
        if key not in row:
            raise GaitDataError(f"no key {key!r}; expected the score of gait score --format json",
                                file=file, where=where)
        if not ok(row[key]):
            raise GaitDataError(f"{key} is {json.dumps(row[key])[:60]}; expected {expected}", file=file, where=where)
    if len(row["file_sha256"]) != len(row["files"]):
        raise GaitDataError(f"{len(row['file_sha256'])} file_sha256 values for {len(row['files'])} files; "
                            "expected one per file", file=file, where=where)


def _count_text(n: int) -> str:
    """A count for a message: a number of more than 12 digits is named by its length."""
    return str(n) if n < 10**12 else f"of {len(str(n))} digits"


def _check_counts(row: dict, gait: GaitSummary, file: str, line: int) -> None:
    """Cycle counts that cannot be true: ``n_cycles`` above the cycles the row carries curves of, or more
    accepted than candidate cycles (a 400-digit ``n_cycles`` is refused here, like any count no recording had)."""
    where = f"line {line}"
    curves = gait.curves.shape[0]
    if row["n_cycles"] > curves:
        raise GaitDataError(f"n_cycles {_count_text(row['n_cycles'])} is more than the {curves} accepted cycles whose "
                            "curves the row carries; expected the count written by gait score", file=file, where=where)
    if not curves <= gait.n_accepted <= gait.n_candidate:
        raise GaitDataError(f"gait counts {curves} curves, {_count_text(gait.n_accepted)} accepted and "
                            f"{_count_text(gait.n_candidate)} candidate cycles; expected curves <= accepted <= "
                            "candidates", file=file, where=f"{where}: gait")


def _gait_from_json(row: dict, n_phases: int, file: str, line: int) -> GaitSummary:
    try:
        return GaitSummary.from_json(row["gait"], n_phases)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise GaitDataError(f"gait summary malformed ({type(exc).__name__}: {exc}); expected the output of "
                            "gait score", file=file, where=f"line {line}: gait") from None


def score_from_json(row: Any, *, file: str, line: int) -> "SubjectScore | NotAssessable":
    """A checked score row: a :class:`SubjectScore`, or a :class:`NotAssessable` by its label."""
    if isinstance(row, dict) and row.get("label") == NOT_ASSESSABLE:
        return NotAssessable.from_json(row, file=file, line=line)
    return SubjectScore.from_json(row, file=file, line=line)


def load_model(path: str | Path, side: str | None = None) -> ReferenceModel:
    """Load and verify a model; check that the requested side is one it was trained for.

    Raises
    ------
    GaitDataError
        Checksum, schema, or a side the model was not trained for.
    """
    model = ReferenceModel.load(path)
    trained = ("left", "right") if model.side == "both" else (model.side,)
    asked = ("left", "right") if side == "both" else (side,) if side else trained
    if not set(asked) <= set(trained):
        raise GaitDataError(
            f"model was trained for side {model.side!r}; cannot score side {side!r}",
            file=str(path), where="meta.json: params.side",
        )
    return model


def score_subject(model: ReferenceModel, samples: Samples, *, subject: str, side: str, group: str = "",
                  gait: GaitSummary | None = None, events_check: str = "", files: tuple[str, ...] = (),
                  file_sha256: tuple[str, ...] = (), model_sha256: str = "", n_boot: int = 500, seed: int = 0,
                  rate_hz: float | None = None) -> SubjectScore:
    """Score one subject and side against a fitted reference model (module docstring).

    Parameters
    ----------
    model : ReferenceModel
        Fitted (or loaded) reference.
    samples : Samples
        The subject's accepted cycles of one side, labelled with the model's
        phase model (:func:`gaitcli.samples.collect_samples`).
    gait : GaitSummary, optional
        What the report shows of the recordings (:meth:`GaitSummary.from_legs`);
        default: curves from ``samples``, no spatiotemporal parameters.
    files, file_sha256 : tuple of str, optional
        Provenance of the recordings.
    model_sha256 : str, optional
        The model file's digest, recorded in the row.
    n_boot, seed : int
        Bootstrap draws and seed of the APD interval and the identifiability measure.
    rate_hz : float, optional
        Frame rate of the recordings; given, the row carries the personal
        healthy reference (issue #22), computed after and apart from the APD.
    """
    model.check_is_fitted()
    sigma2 = model.sigma2_ref_
    # the APD, its limit, the identifiability and the templates on the interior samples (Samples.interior)
    # of the cycles within the reference's speeds (ReferenceModel.within_speeds)
    interior = samples.interior_samples()
    inside = model.within_speeds(interior)
    if not inside.any():
        raise GaitDataError(f"subject {subject!r} {side}: every cycle is slower or faster than every walk of the "
                            "reference; expected some cycles at the reference's speeds (see assessment_problem)")
    scored = interior.select(inside)
    kept = samples.select(np.isin(samples.cycle, scored.cycle))
    window = model.scoring_window(samples)
    apd = cohort_policy_difference(scored, model.policy_.predict, model.constraint_, sigma2, window)
    ci = bootstrap_ci(apd, sigma2, n_boot=n_boot, seed=seed)
    limit = model.healthy_limit(scored)
    spread = speed_spread(kept.cycle)
    ident = [phase_identifiability(scored.X[m], scored.U[m], scored.cycle[m], spread=spread, phase=k, seed=seed,
                                   window=window) for k, m in ((k, scored.phase == k) for k in apd.phases)]
    baselines = {"linear": template_difference(scored, model.linear_.predict, sigma2, window).value,
                 "rbf": template_difference(scored, model.rbf_.predict, sigma2, window).value}
    phase_limits = model.phase_limits(scored, ALPHA_APD / len(apd.phases))
    kinematics = kinematic_deviation(model, samples)
    label, reason = label_of(findings(apd.value, limit.threshold, apd.phase_values,
                                      [lim.threshold for lim in phase_limits], apd.phases, kinematics,
                                      phase_names(model.pipeline.phase_spec, model.n_phases_)))
    if gait is None:
        curves, starts = cycle_curves(kept, CURVE_POINTS)
        gait = GaitSummary(np.round(curves, CURVE_DECIMALS), starts, (), (), "right" if side == "left" else "left",
                           apd.n_cycles, apd.n_cycles, ())
    return SubjectScore(
        subject=subject, side=side, group=group, n_cycles=apd.n_cycles, n_samples=apd.n_samples, apd=apd.value,
        apd_ci=ci, apd_phase=apd.phase_values, phases=apd.phases, z=limit.z(apd.value), label=label,
        label_reason=reason, apd_label=limit.label(apd.value),
        apd_phase_threshold=tuple(lim.threshold for lim in phase_limits), kinematics=kinematics,
        threshold=limit.threshold, false_alarm_rate=limit.alpha, false_alarm_interval=limit.fa_interval,
        limit_subjects=limit.n, cycles_outside_reference=sum(model.cycles_outside(interior)), baselines=baselines,
        constraint_theta_deg=tuple(model.constraint_[k].theta_deg for k in apd.phases),
        constraint_ci_deg=tuple(r.constraint_ci_deg for r in ident), identifiable=tuple(r.identifiable for r in ident),
        files=tuple(files), file_sha256=tuple(file_sha256), pipeline=model.pipeline.to_dict(), gait=gait,
        events_check=events_check,
        model_sha256=model_sha256,
        personal=None if rate_hz is None else personal_reference(samples, model.constraint_, model.policy_.predict,
                                                                 np.asarray(model.curves_["mean"]), rate_hz,
                                                                 basis=model.policy_.basis_)[0],
    )


def kinematic_deviation(model: ReferenceModel, samples: Samples) -> KinematicDeviation | None:
    """The leg's joint curves against the model's healthy reference at its cadence (:mod:`gaitcli.bands`).

    Every accepted cycle counts, also those outside the training speeds: the
    reference is evaluated at the leg's own cadence.  None when the model has
    no kinematic reference or the recordings share no frame rate.
    """
    cycles = cycle_set(samples)
    if model.kinematic_ is None or cycles is None:
        return None
    return model.kinematic_.deviation(cycles.curves, cycles.starts, cycles.cadence)


def assessment_problem(model: ReferenceModel, samples: Samples,
                       min_cycles: int = MIN_PHASE_CYCLES) -> tuple[str, str] | None:
    """Why ``samples`` (one subject and side, some accepted cycles) cannot give a valid APD, else None.

    Returns ``(reason, advice)`` when a phase has fewer than ``min_cycles``
    accepted cycles, or fewer than that within the reference's speeds
    (:meth:`ReferenceModel.within_speeds`: the cycles :func:`score_subject`
    scores).
    """
    for k in range(1, model.n_phases_ + 1):
        n = len(set(samples.cycle[samples.phase == k]))
        if n < min_cycles:
            return (f"phase {k} has {n} accepted cycles; the APD needs at least {min_cycles} in every phase",
                    "record more walking on this leg: at least 10 gait cycles")
    interior = samples.interior_samples()
    inside = model.within_speeds(interior)
    for k in range(1, model.n_phases_ + 1):
        n = len(set(interior.cycle[inside & (interior.phase == k)]))
        if n < min_cycles:
            slower, faster = model.cycles_outside(interior)
            which = " and ".join(w for w, c in (("slower", slower), ("faster", faster)) if c)
            if not which:  # every cycle within the speeds, but few samples of phase k away from its switches
                return (f"phase {k} has {n} cycles with samples away from its phase switches; the APD needs at "
                        f"least {min_cycles}", "record more walking on this leg: at least 10 gait cycles")
            return (f"{slower + faster} of {interior.n_cycles()} cycles are {which} than every walk of the healthy "
                    f"reference, so phase {k} has {n} cycles at the reference's speeds; the APD needs at least "
                    f"{min_cycles} "
                    "(the healthy APD changes with speed and is not known at speeds the reference never walked)",
                    "record this leg walking at a speed the reference was recorded at, or score against a "
                    "reference that includes healthy walks at this patient's speed")
    return None


def _group_key(lc: LegCycles, by: str) -> str:
    if by == "file":
        return lc.item.path.name
    if by in ("session", "condition"):
        return getattr(lc.item, by) or "(none)"
    return ""


@dataclass(frozen=True, eq=False)
class ScoreTask:
    """Worker task of ``gait score``: :func:`score_subject` for one subject, side and group."""

    model: ReferenceModel
    legs: list[LegCycles]
    context: list[LegCycles]
    subject: str
    side: str
    group: str
    model_sha256: str
    seed: int

    @property
    def files(self) -> tuple[str, ...]:
        return tuple(sorted({str(lc.item.path) for lc in self.legs}))

    def events_check(self) -> str:
        """The scored legs' event checks in words, distinct texts joined by `` | ``."""
        return " | ".join(sorted({lc.events_check() for lc in self.legs} - {""}))

    def gait(self) -> GaitSummary:
        return GaitSummary.from_legs(self.legs, self.context, self.side, self.model.n_phases_)

    def not_assessable_reason(self, min_cycles: int) -> tuple[str, str] | None:
        """(reason, advice) when the subject cannot be scored, else None."""
        samples = collect_samples(self.legs)
        if samples.n == 0:
            rejected = Counter([*(c.reason for lc in self.legs for c in lc.cycles if not c.accepted),
                                *(f"leg {lc.rejected}" for lc in self.legs if lc.rejected)])
            why = "; ".join(f"{n} {r}" for r, n in sorted(rejected.items(), key=lambda kv: (-kv[1], kv[0])))
            found = sum(lc.events.heel_strikes.size for lc in self.legs)
            return (f"no accepted gait cycles ({found} initial contacts found"
                    + (f"; rejected: {why}" if why else "") + ")",
                    "record at least 10 gait cycles of steady walking on this leg (for example a 10 m walkway "
                    "walked four times), with both feet visible to the system at every step")
        return assessment_problem(self.model, samples, min_cycles)

    def not_assessable(self, reason: str, advice: str) -> "_Ready":
        """The row of a leg the APD cannot score; its joint curves are still compared when it has cycles."""
        files = self.files
        samples = collect_samples(self.legs)
        kinematics = kinematic_deviation(self.model, samples) if samples.n else None
        label, why = ("", "") if kinematics is None else label_of(kinematic_findings(
            kinematics, phase_names(self.model.pipeline.phase_spec, self.model.n_phases_)), apd=False)
        row = NotAssessable(subject=self.subject, side=self.side, group=self.group,
                            n_cycles=sum(len(lc.accepted) for lc in self.legs), reason=reason, advice=advice,
                            kinematics=kinematics, kinematic_label=label, kinematic_reason=why,
                            files=files, file_sha256=tuple(sha256_file(f) for f in files),
                            pipeline=self.model.pipeline.to_dict(), gait=self.gait(), model_sha256=self.model_sha256,
                            events_check=self.events_check())
        return _Ready(row)

    def __call__(self) -> SubjectScore:
        files = self.files
        samples = collect_samples(self.legs)  # its rate_hz: the legs' one frame rate, else None (no personal)
        return score_subject(self.model, samples, subject=self.subject, side=self.side,
                             group=self.group, gait=self.gait(), events_check=self.events_check(), files=files,
                             file_sha256=tuple(sha256_file(f) for f in files), model_sha256=self.model_sha256,
                             seed=self.seed, rate_hz=samples.rate_hz)


@dataclass(frozen=True, eq=False)
class _Ready:
    """A task whose result is already known (a not-assessable row), so the result list keeps its order."""

    result: NotAssessable

    def __call__(self) -> NotAssessable:
        return self.result


def score_legs(model: ReferenceModel, legs: list[LegCycles], *, by: str = "subject", seed: int = 0,
               min_cycles: int = MIN_PHASE_CYCLES, model_sha256: str = "", backend: Backend | None = None,
               sides: tuple[str, ...] | None = None) -> list[SubjectScore | NotAssessable]:
    """One score per subject, side (and ``by`` group), in sorted order.

    The groups are scored as independent tasks on ``backend`` (default: in
    this process); the results do not depend on where they ran.  Legs of a
    side not in ``sides`` (default: the model's) are context only: the
    other-side column of the spatiotemporal parameters.

    A group without accepted cycles, or with fewer than ``min_cycles`` in a
    phase, gets a :class:`NotAssessable` row with the reason; the other groups
    are scored exactly as if it were absent.
    """
    sides = sides or (("left", "right") if model.side == "both" else (model.side,))
    groups: dict[tuple[str, str, str], list[LegCycles]] = {}
    for lc in legs:
        groups.setdefault((lc.item.subject, lc.leg.side, _group_key(lc, by)), []).append(lc)
    tasks = []
    for (subject, side, group), members in sorted(groups.items()):
        if side not in sides:
            continue
        other = "right" if side == "left" else "left"
        context = groups.get((subject, other, group), [])
        task = ScoreTask(model, members, context, subject, side, group, model_sha256, seed)
        reason = task.not_assessable_reason(min_cycles)
        tasks.append(task if reason is None else task.not_assessable(*reason))
    return parallel_map(call, tasks, backend)



