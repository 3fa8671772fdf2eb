"""Heel-strike and toe-off detection per leg.

Every detector shares one interface, ``available(leg) -> bool`` and
``detect(leg) -> GaitEvents``; :data:`DETECTORS` lists them in the order
``--events auto`` tries them (:data:`AUTO_ORDER`, best first):

1. :class:`FileEvents`: the events stored in the file (C3D ``EVENT`` section).
2. :class:`ForcePlateEvents`: force-plate threshold crossings (C3D analog data,
   per foot by the lever rule on the centre of pressure).
3. :class:`ContactEvents`: MVNX ``footContacts``; heel contact rising edge =
   heel strike, toe contact falling edge = toe-off, after removing contact
   flickers shorter than ``debounce_frames``.
4. :class:`FootVelocityEvents` (``velocity``): contact while the heel or toe
   moves with the ground (O'Connor et al. 2007 family, thresholds after
   Ghoussayni et al. 2004 / Bruening & Ridge 2014); needs foot and pelvis
   positions.
5. :class:`HighPassEvents` (``highpass``): extrema of the high-pass filtered
   forward heel and toe positions (Desailly et al. 2009); needs the same.
6. :class:`ZeniEvents` (``zeni``): foot furthest ahead of / toe furthest behind
   the pelvis (Zeni et al. 2008); needs foot positions relative to the pelvis.
7. :class:`ShankEvents` (``shank``): shank angular velocity from hip and knee
   flexion (after Aminian et al. 2002); joint angles only.
8. :class:`HeightEvents` (``height``): Zeni's rule on the two-link foot
   position from the joint angles (paper Sec. 2.2); joint angles only.

The kinematic detectors (4-8) are ranked by their accuracy against force
plates and file events on the real C3D trials of ``benchmarks/events.py``
(docs/validation.md, "Event detection"): heel-strike mean absolute error
without calibration.  Each has a systematic offset; :func:`calibrate_offsets`
estimates it per detector and side from trials with reference events and
:class:`OffsetEvents` applies it; :func:`calibrate` makes the stored
:class:`EventCalibration` of one detector (``gait calibrate-events``) and
:class:`CalibratedEvents` is that detector corrected (``--event-calibration``).
:func:`describe_method` says in a sentence what a detector is and its known bias.

Event positions are row indices into the leg's arrays (not file frame numbers).
:class:`AutoEvents` is the ``auto`` choice as a detector object (what a
:class:`gaitcli.pipeline.Pipeline` holds), :func:`detect_with` applies any
detector object with an offset.

References
----------
Zeni JA, Richards JG, Higginson JS (2008). Two simple methods for determining
gait events during treadmill and overground walking using kinematic data.
Gait & Posture 27(4):710-714.  Others: see each detector's module.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

from gaitcli.errors import GaitUsageError
from gaitcli.events._base import DEFAULT_LINKS_M, GaitEvents, debounce, lowpass, runs, shift
from gaitcli.events._angular import ShankEvents
from gaitcli.events._calibrate import (
    ERROR_COLUMNS, CalibratedEvents, ErrorStats, EventCalibration, EventOffset, OffsetEvents, calibrate,
    calibrate_offsets, error_rows, error_table, match_errors, read_calibration, reference_times,
)
from gaitcli.events._contacts import ContactEvents
from gaitcli.events._highpass import HighPassEvents
from gaitcli.events._kinematic import HeightEvents, ZeniEvents
from gaitcli.events._velocity import FootVelocityEvents
from gaitcli.events._recorded import FileEvents, ForcePlateEvents, choose_events
from gaitcli.events._plausibility import (
    SECOND_DETECTOR, CheckedEvents, EventCheck, check_events, choose_checked, forward_foot, walking_anywhere,
    walking_excursion,
)
from gaitcli.kinematics import LegKinematics

__all__ = [
    "AUTO_ORDER", "DEFAULT_LINKS_M", "DETECTORS", "ERROR_COLUMNS", "EVENT_METHODS", "KINEMATIC", "SECOND_DETECTOR",
    "AutoEvents",
    "CalibratedEvents", "CheckedEvents", "ContactEvents", "EventCheck", "check_events", "choose_checked",
    "forward_foot", "walking_anywhere", "walking_excursion", "ErrorStats", "EventCalibration", "EventDetector",
    "EventOffset", "FileEvents", "FootVelocityEvents", "ForcePlateEvents", "GaitEvents", "HeightEvents",
    "HighPassEvents", "OffsetEvents", "ShankEvents", "ZeniEvents", "calibrate", "calibrate_offsets", "choose_detector",
    "debounce", "describe_method", "detect_events", "detect_with", "error_rows", "error_table", "lowpass",
    "match_errors", "read_calibration", "reference_times", "runs",
]

#: Detector classes by ``--events`` name, in the ``auto`` order (best first; see the module docstring).
DETECTORS = {
    "file": FileEvents,
    "forceplate": ForcePlateEvents,
    "contacts": ContactEvents,
    "velocity": FootVelocityEvents,
    "highpass": HighPassEvents,
    "zeni": ZeniEvents,
    "shank": ShankEvents,
    "height": HeightEvents,
}
AUTO_ORDER = tuple(DETECTORS)
#: The detectors that use kinematics only (candidates for calibration).
KINEMATIC = ("velocity", "highpass", "zeni", "shank", "height")
NEEDS = {
    "file": "events in the file (C3D EVENT section)",
    "forceplate": "force plates with heel and toe markers",
    "contacts": "footContacts",
    "velocity": "complete foot and pelvis positions",
    "highpass": "complete foot and pelvis positions over at least 3 strides",
    "zeni": "complete segment positions",
    "shank": "at least 3 strides of joint angles",
}
EVENT_METHODS = ("auto", *DETECTORS)
#: What each detector is, in words, and its reference (reports).
DESCRIPTIONS = {
    "file": ("the events stored in the file (C3D EVENT section)", ""),
    "forceplate": ("force-plate threshold crossings", ""),
    "contacts": ("the MVNX footContacts of the Xsens software", ""),
    "velocity": ("the foot-velocity detector", "O'Connor et al. 2007 family"),
    "highpass": ("the high-pass heel and toe position detector", "Desailly et al. 2009"),
    "zeni": ("the foot-position detector", "Zeni et al. 2008"),
    "shank": ("the shank angular-velocity detector", "after Aminian et al. 2002"),
    "height": ("Zeni's rule on the two-link foot position from the joint angles", ""),
}
#: Uncalibrated heel-strike bias (mean error, ms; negative = early) of each kinematic detector on the real trials
#: of docs/validation.md, "Event detection" (left/right, treadmill SI02 and the children's straight walks,
#: against their file events): the known bias a report states when no calibration was made.
VALIDATED_HEEL_STRIKE_BIAS_MS = {
    "velocity": (-11.5, 0.9),
    "highpass": (-32.5, -24.0),
    "zeni": (-39.2, -27.0),
    "shank": (-31.1, -22.7),
    "height": (-41.7, -29.0),
}


class EventDetector(Protocol):
    """What every detector offers: ``name``, ``available(leg)`` and ``detect(leg) -> GaitEvents``."""

    name: str

    def available(self, leg: LegKinematics) -> bool: ...

    def detect(self, leg: LegKinematics) -> GaitEvents: ...


def choose_detector(leg: LegKinematics, method: str = "auto"):
    """The detector ``method`` names, or for ``auto`` the first of :data:`AUTO_ORDER` available on ``leg``.

    Wrap the result in :class:`OffsetEvents` to apply calibrated offsets.

    Raises
    ------
    GaitUsageError
        Unknown method, or a forced method whose data the recording lacks.
    """
    if method == "auto":
        return next(d() for d in DETECTORS.values() if d().available(leg))
    if method not in DETECTORS:
        raise GaitUsageError(f"unknown event method {method!r}; expected one of {', '.join(EVENT_METHODS)}")
    detector = DETECTORS[method]()
    if not detector.available(leg):
        raise GaitUsageError(f"--events {method} needs {NEEDS[method]}, which this file lacks", file=leg.path)
    return detector


#: Detectors whose events are measured alongside the recording (used wherever they have events).
RECORDED = ("file", "forceplate")


@dataclass(frozen=True)
class AutoEvents:
    """Events chosen per cycle, not per file: recorded events where they exist, the best detector elsewhere.

    The candidates, in priority order, are the recorded sources the leg has
    (:data:`RECORDED`: file events, force plates) and the first available of
    the other detectors of :data:`AUTO_ORDER` (foot contacts, then the
    kinematic detectors ranked by accuracy).  With one candidate its events
    are used as they are.  With several they are merged by
    :func:`gaitcli.events._recorded.choose_events`: every file event is kept,
    a force-plate event is added where no file event lies within 0.3 s (a foot
    on a plate), and the kinematic events fill the rest, each later source
    first shifted onto the earlier ones' time base by its median offset where
    they overlap.  ``GaitEvents.method`` names the sources used
    (``file+velocity``) and each heel strike keeps its own, so every cycle row
    says where its events came from.  An overground trial thus keeps its
    file or plate events and still gets the cycles the plates do not see.
    """

    name = "auto"

    def available(self, leg: LegKinematics) -> bool:
        return True

    def candidates(self, leg: LegKinematics) -> list[EventDetector]:
        """The detectors merged for this leg, in priority order."""
        recorded = [DETECTORS[name]() for name in RECORDED if DETECTORS[name]().available(leg)]
        rest = next(d for d in (DETECTORS[n]() for n in AUTO_ORDER if n not in RECORDED) if d.available(leg))
        return [*recorded, rest]

    def detect(self, leg: LegKinematics) -> GaitEvents:
        detectors = self.candidates(leg)
        if len(detectors) == 1:
            return detectors[0].detect(leg)
        found = [f for f in (d.detect(leg) for d in detectors) if f.heel_strikes.size]
        if len(found) <= 1:
            return found[0] if found else detectors[-1].detect(leg)
        return choose_events(found, leg.rate_hz, leg.n_frames).as_gait_events()


def detect_with(detector: EventDetector, leg: LegKinematics, *, offset_frames: int = 0) -> GaitEvents:
    """Events of one leg from a detector object, shifted by ``offset_frames``.

    Raises
    ------
    GaitUsageError
        When the detector needs data the recording does not have.
    """
    if not detector.available(leg):
        need = NEEDS.get(detector.name, "data")
        raise GaitUsageError(f"--events {detector.name} needs {need}, which this file lacks", file=leg.path)
    events = detector.detect(leg)
    if offset_frames:
        events = replace(
            events,
            heel_strikes=shift(events.heel_strikes, offset_frames, leg.n_frames),
            toe_offs=shift(events.toe_offs, offset_frames, leg.n_frames),
            offset_frames=offset_frames,
        )
    return events


def detect_events(leg: LegKinematics, method: str = "auto", *, offset_frames: int = 0) -> GaitEvents:
    """Detect heel strikes and toe-offs of one leg with a detector named on the command line.

    Parameters
    ----------
    leg : LegKinematics
    method : {"auto", "file", "forceplate", "contacts", "velocity", "highpass", "zeni", "shank", "height"}
        ``auto`` (default) uses the first available detector of
        :data:`AUTO_ORDER` (:func:`choose_detector`).  ``GaitEvents.method``
        records which.
    offset_frames : int, default=0
        Constant shift added to every event (e.g. to match force plates).

    Raises
    ------
    GaitUsageError
        An unknown method, or one whose data the recording lacks.
    """
    return detect_with(choose_detector(leg, method), leg, offset_frames=offset_frames)


def _named(name: str) -> str:
    """``the foot-velocity detector (velocity; O'Connor et al. 2007 family)``."""
    what, ref = DESCRIPTIONS.get(name, (name, ""))
    return f"{what} ({name}{'; ' + ref if ref else ''})"


def describe_method(detector) -> str:
    """What a detector object is and its known heel-strike bias, in one sentence (for reports).

    A :class:`CalibratedEvents` states its measured bias per side and that it
    is corrected; a kinematic detector without calibration states that its bias
    here is unknown and the range measured on the validation trials
    (:data:`VALIDATED_HEEL_STRIKE_BIAS_MS`); recorded events state their source.
    """
    if isinstance(detector, CalibratedEvents):
        cal = detector.calibration
        trials = f"{len(cal.files)} trial{'s' if len(cal.files) != 1 else ''}"
        return (f"Gait events by {_named(cal.detector)} from kinematics, calibrated on the "
                f"{cal.reference.replace('+', ' or ').replace('forceplate', 'force-plate')} events of {trials}: "
                f"before correction its {cal.bias_words()}; every event is shifted by its side's mean error.")
    if isinstance(detector, AutoEvents):
        ranges = ", ".join(f"{name} {lo:+.0f} to {hi:+.0f} ms"
                           for name, (lo, hi) in VALIDATED_HEEL_STRIKE_BIAS_MS.items())
        return ("Gait events per cycle from the recording's own events where it has them (file events, else force "
                "plates, else MVNX foot contacts), else by the most accurate kinematic detector the file allows, "
                f"not calibrated (heel-strike bias on the validation trials: {ranges}).")
    name = detector.name
    if name in VALIDATED_HEEL_STRIKE_BIAS_MS:
        lo, hi = VALIDATED_HEEL_STRIKE_BIAS_MS[name]
        return (f"Gait events by {_named(name)} from kinematics, not calibrated: its bias in this laboratory is "
                f"unknown; on the validation trials its heel strikes were {lo:+.1f} to {hi:+.1f} ms from the "
                "recorded events (gait calibrate-events measures and corrects it).")
    return f"Gait events from {_named(name)}."
