"""One recording to labelled cycles, with every setting in one serialisable :class:`Pipeline`.

This is the ``file -> recording -> cycles and phases`` part of the data flow,
shared by ``gait cycles``, ``gait train``, ``gait score`` and ``gait live``:
read a file, turn each leg into the two-link kinematics (derivative filter),
detect events, cut cycles between initial contacts (event offset, duration
bounds), and label each frame with its phase (phase model).

``gait train`` stores the pipeline in the model file (:meth:`Pipeline.to_dict`),
and ``gait score`` / ``gait report`` take it from there, so a patient cannot be
scored with settings other than the reference's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gaitcli.cycles import Cycle, CycleBounds, cycle_parameters, segment_cycles, symmetry_index
from gaitcli.dataset import InputFile
from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.events import (
    DETECTORS, KINEMATIC, SECOND_DETECTOR, AutoEvents, CalibratedEvents, CheckedEvents, EventCalibration, GaitEvents,
    choose_checked, describe_method, detect_with, forward_foot, walking_anywhere, walking_excursion,
)
from gaitcli.kinematics import DerivativeFilter, LegKinematics, leg_kinematics
from gaitcli.settings import EVENT_OFFSET_FRAMES, check, ranged
from gaitcli.phases import ContactPhases, EqualPhases, PhasedCycle, PhaseModel, TableIIPhases, assign_phases

#: Phase model classes by the name stored in model files.
PHASE_MODELS: dict[str, type] = {"table2": TableIIPhases, "contacts": ContactPhases, "equal": EqualPhases}
#: Event detector classes by name (``auto`` chooses per leg, see :class:`gaitcli.events.AutoEvents`).
EVENT_DETECTORS: dict[str, type] = {"auto": AutoEvents, **DETECTORS}
#: Largest K of ``equal:K`` (more phases than this leave too few samples per phase for Step 1).
MAX_EQUAL_PHASES = 20

#: Columns every cycles table has, in order (``phase2_s..phaseK_s`` follow ``duration_s``).
CYCLE_COLUMNS = (
    "file", "subject", "side", "cycle", "start_s", "end_s", "duration_s", "toe_off_s", "stance_pct",
    "cadence_spm", "stride_length_m", "speed_mps", "events", "events_check", "phase_rule", "accepted", "reason",
    "stride_time_si_pct", "stance_si_pct",
)


def _name_of(obj, registry: dict[str, type]) -> str:
    for name, cls in registry.items():
        if type(obj) is cls:
            return name
    raise TypeError(f"{type(obj).__name__} is not a registered class ({', '.join(registry)})")


def _params(obj) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def _build(registry: dict[str, type], kind: str, spec: dict) -> Any:
    """An instance from ``{"name": ..., "params": {...}}``, checking names and parameters."""
    if not isinstance(spec, dict) or spec.get("name") not in registry:
        raise ValueError(f"{kind} {spec!r}; expected one of {', '.join(registry)}")
    cls = registry[spec["name"]]
    params = spec.get("params") or {}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(params) - names
    if unknown:
        raise ValueError(f"{kind} {spec['name']!r} has no parameter {sorted(unknown)[0]!r}")
    return cls(**params)


def phase_model(spec: str) -> PhaseModel:
    """A phase model from its command-line name: ``table2``, ``contacts`` or ``equal:K``.

    Raises
    ------
    GaitUsageError
        An unknown name or a K outside 1..:data:`MAX_EQUAL_PHASES`.
    """
    if spec in ("table2", "contacts"):
        return PHASE_MODELS[spec]()
    if spec.startswith("equal:"):
        text = spec.split(":", 1)[1]
        k = int(text) if text.isdigit() else 0
        if 1 <= k <= MAX_EQUAL_PHASES:
            return EqualPhases(k)
    raise GaitUsageError(
        f"unknown phase model {spec!r}; expected table2, contacts or equal:K with K from 1 to {MAX_EQUAL_PHASES}"
    )


def event_detector(spec: str):
    """An event detector from its command-line form ``NAME`` or ``NAME:param=value,...``.

    Examples: ``auto``, ``zeni``, ``zeni:cutoff_hz=5,min_stride_s=0.4``.  Each
    parameter is one of the detector's ``__init__`` parameters, converted to
    the type of its default.

    Raises
    ------
    GaitUsageError
        An unknown name or parameter, or a value that is not a finite number.
    """
    name, _, text = spec.partition(":")
    if name not in EVENT_DETECTORS:
        raise GaitUsageError(f"unknown event detector {name!r}; expected one of {', '.join(EVENT_DETECTORS)}")
    cls = EVENT_DETECTORS[name]
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    params = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, eq, value = item.partition("=")
        if not eq or key not in defaults:
            raise GaitUsageError(f"--events {spec!r}: {key!r} is not a parameter of {name}; expected "
                                 + (", ".join(f"{k}=VALUE" for k in defaults) or "no parameters"))
        kind = type(defaults[key])
        try:
            params[key] = kind(value)
        except ValueError:
            params[key] = None
        if params[key] is None or (kind is float and not math.isfinite(params[key])) or params[key] < 0:
            raise GaitUsageError(f"--events {spec!r}: {key}={value!r}; expected a finite number >= 0")
    return cls(**params)


def detector_of(calibration: EventCalibration, *, source: str):
    """The detector a calibration was made for, with its parameters.

    Raises
    ------
    GaitDataError
        The calibration names a detector that is not kinematic, or parameters it does not have.
    """
    try:
        if calibration.detector not in KINEMATIC:
            raise ValueError(f"{calibration.detector!r} is not a kinematic detector ({', '.join(KINEMATIC)})")
        return _build(EVENT_DETECTORS, "event detector", {"name": calibration.detector,
                                                          "params": dict(calibration.params)})
    except (TypeError, ValueError) as exc:
        raise GaitDataError(f"detector: {exc}", file=source) from None


def calibrated(detector, calibration: EventCalibration | None, *, source: str):
    """``detector`` corrected by ``calibration`` (:class:`gaitcli.events.CalibratedEvents`); unchanged without one.

    Raises
    ------
    GaitUsageError
        A detector that is not kinematic (recorded events have no detector
        bias; ``auto`` merges several sources), or a calibration made for
        another detector or other parameters.
    """
    if calibration is None:
        return detector
    if detector.name not in KINEMATIC:
        raise GaitUsageError(f"--events {detector.name} with --event-calibration; a calibration corrects one "
                             f"kinematic detector ({', '.join(KINEMATIC)}); omit --events to use the calibration's "
                             f"({calibration.detector})", file=source)
    try:
        return CalibratedEvents(detector, calibration)
    except ValueError as exc:
        raise GaitUsageError(f"{exc} given by --events; omit --events to use the calibration's detector",
                             file=source) from None


def _events_to_dict(events) -> dict:
    if isinstance(events, CalibratedEvents):
        return {**_events_to_dict(events.detector), "calibration": events.calibration.to_dict()}
    return {"name": _name_of(events, EVENT_DETECTORS), "params": _params(events)}


def _events_from_dict(spec) -> Any:
    """Inverse of :func:`_events_to_dict`; ``calibration`` only with a kinematic detector of the same parameters."""
    if isinstance(spec, dict) and not set(spec) <= {"name", "params", "calibration"}:
        raise ValueError(f"event detector has no field {sorted(set(spec) - {'name', 'params', 'calibration'})[0]!r}")
    detector = _build(EVENT_DETECTORS, "event detector", spec)
    if spec.get("calibration") is None:
        return detector
    if detector.name not in KINEMATIC:
        raise ValueError(f"event detector {detector.name!r} with a calibration; expected one of {', '.join(KINEMATIC)}")
    return CalibratedEvents(detector, EventCalibration.from_dict(spec["calibration"]))


@dataclass(frozen=True)
class Pipeline:
    """Every setting between a file and its labelled cycles.

    Parameters
    ----------
    derivative : DerivativeFilter
        How ``u = dx/dt`` is computed (Savitzky-Golay window and order).
    events : event detector, default=AutoEvents()
        Object with ``available(leg)`` and ``detect(leg) -> GaitEvents``
        (:mod:`gaitcli.events`), parameters in its ``__init__``; a
        :class:`gaitcli.events.CalibratedEvents` carries its measured bias
        and per-side offsets (``--event-calibration``), stored with it.
    event_offset_frames : int, default=0
        Constant shift added to every event, set by hand (``--event-offset``;
        not measured, so never together with a calibration).
    bounds : CycleBounds
        Accepted cycle durations.
    phases : phase model, default=TableIIPhases()
        Object with ``n_phases`` and ``boundaries(leg, cycle)`` (:mod:`gaitcli.phases`).
    """

    derivative: DerivativeFilter = field(default_factory=DerivativeFilter)
    events: Any = field(default_factory=AutoEvents)
    event_offset_frames: int = ranged(0, EVENT_OFFSET_FRAMES)
    bounds: CycleBounds = field(default_factory=CycleBounds)
    phases: Any = field(default_factory=TableIIPhases)

    # ------------------------------------------------------------ (de)serialise
    def to_dict(self) -> dict:
        """Plain JSON types: ``{"derivative": {...}, "events": {"name", "params"}, ...}``."""
        return {
            "derivative": _params(self.derivative),
            "events": _events_to_dict(self.events),
            "event_offset_frames": int(self.event_offset_frames),
            "bounds": _params(self.bounds),
            "phases": {"name": _name_of(self.phases, PHASE_MODELS), "params": _params(self.phases)},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Pipeline":
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            An unknown detector or phase model, an unknown parameter, a missing key.
        """
        return cls(
            derivative=DerivativeFilter(**d["derivative"]),
            events=_events_from_dict(d["events"]),
            event_offset_frames=int(d["event_offset_frames"]),
            bounds=CycleBounds(**d["bounds"]),
            phases=_build(PHASE_MODELS, "phase model", d["phases"]),
        )

    def __post_init__(self):
        check(self)
        if isinstance(self.events, CalibratedEvents) and self.event_offset_frames:
            raise ValueError("an event offset set by hand and a calibration; expected one of them")

    def describe(self) -> str:
        """One line for messages and reports, e.g. ``events auto, phases table2, u by SG 0.075 s/3``."""
        d = self.to_dict()
        offset = f" {self.event_offset_frames:+d} frames" if self.event_offset_frames else ""
        offset += " (calibrated)" if isinstance(self.events, CalibratedEvents) else ""
        return (f"events {d['events']['name']}{offset}, phases {self.phase_spec}, cycles "
                f"{self.bounds.min_s:g}-{self.bounds.max_s:g} s, u = dq/dt by Savitzky-Golay "
                f"{self.derivative.window_s:g} s order {self.derivative.order}")

    def describe_events(self) -> str:
        """The event method and its known bias in a sentence (:func:`gaitcli.events.describe_method`).

        A hand-set ``event_offset_frames`` is named as such: it is not a measured bias.
        """
        text = describe_method(self.events)
        if self.event_offset_frames:
            text += (f" Every event is shifted by {self.event_offset_frames:+d} frames set by hand (--event-offset), "
                     "not by a measured bias.")
        return text

    @property
    def calibration(self) -> EventCalibration | None:
        """The event calibration (None when the detector is not calibrated)."""
        return self.events.calibration if isinstance(self.events, CalibratedEvents) else None

    @property
    def phase_spec(self) -> str:
        """The phase model's command-line name (``table2``, ``contacts``, ``equal:K``)."""
        return self.phases.spec

    # ------------------------------------------------------------ analysis
    def legs(self, item: InputFile, side: str = "both", *, context_side: bool = False,
             channels: tuple[str, ...] | None = None) -> list[LegKinematics]:
        """Read one file and return the two-link kinematics of the requested side(s).

        With ``context_side`` (and one side asked for) the other leg of the same
        read is appended when it can be built; a failure there is not an error.
        ``channels`` limits what is read of an MVNX file
        (:func:`gaitcli.io.read_recording`; None: everything the analysis uses).

        Raises
        ------
        GaitDataError
            The file is unreadable, or the derivative window holds no more
            frames than the polynomial order at its frame rate.
        """
        from gaitcli.io import read_recording

        rec = read_recording(item.path, channels=channels)
        frames = int(round(self.derivative.window_s * rec.meta.frame_rate_hz))
        if frames <= self.derivative.order:
            raise GaitDataError(
                f"--sg-window-s {self.derivative.window_s:g} s is {frames} frames at {rec.meta.frame_rate_hz:g} Hz; "
                f"expected more frames than --sg-order {self.derivative.order}", file=str(item.path))
        legs = [leg_kinematics(rec, s, derivative=self.derivative) for s in sides_of(side)]
        if context_side and side != "both":
            try:
                legs.append(leg_kinematics(rec, "right" if side == "left" else "left", derivative=self.derivative))
            except GaitDataError:
                pass
        return legs

    def detect(self, leg: LegKinematics) -> GaitEvents:
        """Events of one leg with this pipeline's detector and offset."""
        return detect_with(self.events, leg, offset_frames=self.event_offset_frames)

    def analyse_leg(self, item: InputFile, leg: LegKinematics, checked: CheckedEvents | None = None) -> "LegCycles":
        """Detect events (or take ``checked`` ones), segment cycles and assign phases for one leg.

        With ``checked`` (:meth:`check_events`) the cycles of events that
        failed their check are rejected with the reason (``auto``; a named
        detector's are kept, marked in ``events_check``), and every cycle whose
        foot does not move fore and aft as in walking
        (:func:`gaitcli.events.walking_excursion`) is rejected as not walking.
        A checked leg without an accepted cycle (no detector found contacts,
        or only cycles rejected for other reasons) is rejected as a whole when
        no stretch of it as long as the longest cycle is walking
        (:func:`gaitcli.events.walking_anywhere`, :attr:`LegCycles.rejected`).
        """
        events = self.detect(leg) if checked is None else checked.events
        cycles = segment_cycles(leg, events, self.bounds)
        rejected = ""
        if checked is not None:
            cycles = _plausible(leg, cycles, checked)
            if not any(c.accepted for c in cycles):
                rejected = walking_anywhere(forward_foot(leg), leg.pelvis_fwd,
                                            int(math.ceil(self.bounds.max_s * leg.rate_hz)))
        labels, cycles, phased = assign_phases(leg, cycles, self.phases)
        return LegCycles(item, leg, events, cycles, labels, phased, self.derivative.window_frames(leg.rate_hz),
                         checked, rejected)

    def attempts(self) -> list:
        """The event sources :meth:`check_events` tries, in order: this pipeline's detector, and for ``auto``
        every kinematic detector after the one ``auto`` uses (:data:`gaitcli.events.AUTO_ORDER`)."""
        def attempt(detector):
            return lambda leg: self.detect(leg) if detector is self.events else self._available(detector, leg)

        attempts = [attempt(self.events)]
        if isinstance(self.events, AutoEvents):
            attempts += [attempt(DETECTORS[name]()) for name in KINEMATIC]
        return attempts

    def _available(self, detector, leg: LegKinematics) -> GaitEvents | None:
        """The events of ``detector`` on ``leg`` with this pipeline's offset, None where it is not available."""
        return detect_with(detector, leg, offset_frames=self.event_offset_frames) if detector.available(leg) else None

    def second_events(self, leg: LegKinematics, source: str) -> GaitEvents | None:
        """The leg's events of the second detector of ``source`` (:data:`gaitcli.events.SECOND_DETECTOR`), for the
        ``agreement`` check; None when ``source`` has none or it is not available."""
        name = SECOND_DETECTOR.get(source)
        return None if name is None else self._available(DETECTORS[name](), leg)

    def check_events(self, legs: list[LegKinematics]) -> dict[str, CheckedEvents]:
        """Each leg's events of one recording, checked with the other leg's (:func:`gaitcli.events.choose_checked`).

        ``auto`` moves to the next detector when a detector's events fail (and
        rejects the cycles when every one fails); a named detector's events
        stay, their cycles marked as failing in their rows and on stderr.
        """
        return choose_checked(legs, self.attempts(), named=not isinstance(self.events, AutoEvents),
                              second=self.second_events)

    def analyse_file(self, item: InputFile, side: str = "both", *, context_side: bool = False) -> "list[LegCycles]":
        """Read one file once and analyse each requested leg (and the other one, see :meth:`legs`).

        The other leg is read in any case when it can be: the event checks
        compare both legs' initial contacts.
        """
        legs = self.legs(item, side, context_side=True)
        return self.analyse_legs(item, legs, sides_of("both" if context_side else side))

    def analyse_legs(self, item: InputFile, legs: list[LegKinematics],
                     sides: tuple[str, ...] = ("left", "right")) -> "list[LegCycles]":
        """The legs' events checked together (:meth:`check_events`), and the legs of ``sides`` analysed."""
        checked = self.check_events(legs)
        return [self.analyse_leg(item, leg, checked[leg.side]) for leg in legs if leg.side in sides]


def _plausible(leg: LegKinematics, cycles: list[Cycle], checked: CheckedEvents) -> list[Cycle]:
    """``cycles`` with the accepted ones rejected where the cycle is not walking or the events failed their check."""
    forward = forward_foot(leg)
    out = []
    for c in cycles:
        if c.accepted:
            reason = walking_excursion(forward, leg.pelvis_fwd, c.start, c.end) or (
                (f"events implausible ({checked.check.source}: {checked.check.reason}"
                 + (", no other detector passed)" if len(checked.failed) > 1 else ")")) if checked.rejects else "")
            c = dataclasses.replace(c, accepted=not reason, reason=reason)
        out.append(c)
    return out


def sides_of(side: str) -> tuple[str, ...]:
    """``"both"`` -> ("left", "right"); otherwise the side itself."""
    return ("left", "right") if side == "both" else (side,)


@dataclass(frozen=True)
class LegCycles:
    """A leg with its events, all candidate cycles, the phase label of every frame, and the derivative
    filter's window length in frames (``derivative_frames``); ``rejected``: why a leg without an accepted
    cycle is not walking ("" otherwise, :meth:`Pipeline.analyse_leg`)."""

    item: InputFile
    leg: LegKinematics
    events: GaitEvents
    cycles: list[Cycle]
    labels: np.ndarray
    phased: list[PhasedCycle]
    derivative_frames: int = 1
    checked: CheckedEvents | None = None
    rejected: str = ""

    def events_check(self) -> str:
        """The event check in words (``events checked: stance share, alternation; source velocity``), "" unchecked."""
        return self.checked.words() if self.checked is not None else ""

    @property
    def accepted(self) -> list[Cycle]:
        return [c for c in self.cycles if c.accepted]

    def no_cycles_note(self) -> str | None:
        """The message for a leg without accepted cycles (None when it has some)."""
        if self.accepted:
            return None
        return (f"{self.item.path}: {self.leg.side}: no accepted gait cycles (heel strikes found by "
                f"{self.events.method}: {self.events.heel_strikes.size}; candidate cycles: {len(self.cycles)})"
                + (f": {self.rejected}" if self.rejected else ""))

    def events_note(self) -> str | None:
        """The stderr line when a source's events failed their check (which, why, what was used), else None."""
        note = self.checked.note() if self.checked is not None else None
        return f"{self.item.path}: {self.leg.side}: {note}" if note else None


@dataclass(frozen=True)
class AnalyseTask:
    """Worker task of ``gait cycles`` and ``gait score``: read and analyse one file.

    Parameters
    ----------
    item : InputFile
    side : {"left", "right", "both"}
        The legs that must be read.
    pipeline : Pipeline
    context_side : bool, default=False
        Also analyse the other leg when it can be read (for the other-side
        column and symmetry of the report); a failure there is not an error.
    """

    item: InputFile
    side: str
    pipeline: Pipeline
    context_side: bool = False

    def __call__(self) -> "list[LegCycles] | GaitDataError":
        try:
            return self.pipeline.analyse_file(self.item, self.side, context_side=self.context_side)
        except GaitDataError as exc:
            return exc


def cycle_columns(n_phases: int) -> list[str]:
    """The columns of :func:`cycles_table` for a phase model of ``n_phases`` phases, in order."""
    at = CYCLE_COLUMNS.index("duration_s") + 1
    return [*CYCLE_COLUMNS[:at], *(f"phase{k}_s" for k in range(2, n_phases + 1)), *CYCLE_COLUMNS[at:]]


def cycles_table(legs: list[LegCycles], n_phases: int):
    """One row per candidate cycle: timing, phase starts, spatiotemporal parameters, acceptance.

    Columns (:func:`cycle_columns`, the same for every file whatever was
    accepted): ``file, subject, side, cycle, start_s, end_s, duration_s,
    phase2_s..phaseK_s`` (phase start times, blank for rejected cycles),
    ``toe_off_s, stance_pct, cadence_spm, stride_length_m, speed_mps, events,
    events_check`` (:meth:`LegCycles.events_check`), ``phase_rule`` (which rule set each phase boundary, e.g. ``table2+table2`` or
    ``fallback:most-posterior+table2``, :attr:`gaitcli.phases.PhasedCycle.rules`),
    ``accepted, reason``, and the file's left/right symmetry indices
    ``stride_time_si_pct, stance_si_pct`` (blank with one side).
    """
    import pandas as pd

    rows = []
    for lc in legs:
        t = lc.leg.time_s
        dt = 1.0 / lc.leg.rate_hz
        starts = {p.cycle.number: p.starts for p in lc.phased}
        rules = {p.cycle.number: "+".join(p.rules) for p in lc.phased}
        for c in lc.cycles:
            params = cycle_parameters(lc.leg, c)
            row = {
                "file": str(lc.item.path),
                "subject": lc.item.subject,
                "side": lc.leg.side,
                "cycle": c.number,
                "start_s": t[c.start],
                "end_s": t[c.start] + (c.end - c.start) * dt,
                "duration_s": params.stride_time_s,
            }
            for k, s in enumerate(starts.get(c.number, ())[1:], start=2):
                row[f"phase{k}_s"] = t[s]
            row.update(
                toe_off_s=t[c.toe_off] if c.toe_off is not None else np.nan,
                stance_pct=params.stance_pct,
                cadence_spm=params.cadence_spm,
                stride_length_m=params.stride_length_m,
                speed_mps=params.speed_mps,
                events=lc.events.cycle_source(c.start, c.end),
                events_check=lc.events_check(),
                phase_rule=rules.get(c.number, ""),
                accepted=c.accepted,
                reason=c.reason,
            )
            rows.append(row)
    columns = cycle_columns(n_phases)
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=columns)
    df = df.reindex(columns=columns)
    df["stride_time_si_pct"] = np.nan
    df["stance_si_pct"] = np.nan
    for _, group in df[df.accepted].groupby("file"):
        means = group.groupby("side")[["duration_s", "stance_pct"]].mean()
        if {"left", "right"} <= set(means.index):
            mask = df.file == group.file.iloc[0]
            df.loc[mask, "stride_time_si_pct"] = symmetry_index(means.loc["left", "duration_s"], means.loc["right", "duration_s"])
            df.loc[mask, "stance_si_pct"] = symmetry_index(means.loc["left", "stance_pct"], means.loc["right", "stance_pct"])
    return df


def check_consistent(pipeline: Pipeline, overrides: dict[str, Any], *, source: str) -> None:
    """Refuse command-line settings that differ from the pipeline a model was trained with.

    Parameters
    ----------
    pipeline : Pipeline
        The model's pipeline.
    overrides : dict
        Option name (e.g. ``"--sg-window-s"``) to the value given, or None when
        the option was not given; ``"--event-calibration"`` takes an
        :class:`gaitcli.events.EventCalibration`.
    source : str
        The model file, for the message.

    Raises
    ------
    GaitUsageError
        One line naming the option, the value given and the model's value.
    """
    overrides = dict(overrides)
    given = overrides.pop("--event-calibration", None)
    mine = pipeline.calibration
    if given is not None and (mine is None or given.to_dict() != mine.to_dict()):
        raise GaitUsageError(
            f"--event-calibration ({given.summary()}) differs from the model's "
            f"({mine.summary() if mine else 'no calibration'}); a subject is scored with the events the reference "
            "was trained with (omit the option, or train a model with it)", file=source)
    d = pipeline.to_dict()
    model_values = {
        "--sg-window-s": d["derivative"]["window_s"],
        "--sg-order": d["derivative"]["order"],
        "--events": d["events"]["name"],
        "--event-offset": d["event_offset_frames"],
        "--phases": pipeline.phase_spec,
        "--min-cycle-s": d["bounds"]["min_s"],
        "--max-cycle-s": d["bounds"]["max_s"],
    }
    for option, value in overrides.items():
        if value is not None and value != model_values[option]:
            raise GaitUsageError(
                f"{option} {value} differs from the model's {model_values[option]}; a subject is scored with the "
                "settings the reference was trained with (omit the option, or train a model with it)",
                file=source,
            )
