"""Heel-strike and toe-off detection per leg.

Five detectors share one interface, ``detect(leg) -> GaitEvents``:

* :class:`FileEvents`: the events stored in the file (C3D ``EVENT`` section).
* :class:`ForcePlateEvents`: force-plate threshold crossings (C3D analog data,
  see :func:`gaitcli.io.c3d.forceplate_event_times`).
* :class:`ContactEvents`: from MVNX ``footContacts``; heel contact rising
  edge = heel strike, toe contact falling edge = toe-off, after removing
  contact flickers shorter than ``debounce_frames``.
* :class:`ZeniEvents`: the coordinate method of Zeni et al. (2008): heel strike
  when the foot is furthest ahead of the pelvis along the walking direction,
  toe-off when the toe is furthest behind it.  The walking direction comes from
  the pelvis orientation (see :func:`gaitcli.kinematics.walking_direction`), so
  it works on a treadmill.  Signals are low-pass filtered (zero-phase
  Butterworth) first.
* :class:`HeightEvents`: fallback without positions: the two-link foot
  position from the joint angles (paper Sec. 2.2) with Zeni's rule applied to
  it, toe-off at the most backward foot position.

Event positions are row indices into the leg's arrays (not file frame numbers).

References
----------
Zeni JA, Richards JG, Higginson JS (2008). Two simple methods for determining
gait events during treadmill and overground walking using kinematic data.
Gait & Posture 27(4):710-714.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt

from gaitcli.errors import GaitUsageError
from gaitcli.io.c3d import side_events
from gaitcli.kinematics import LegKinematics, foot_position

#: Link lengths assumed when a file gives none (only their ratio matters here).
DEFAULT_LINKS_M = (0.45, 0.45)


@dataclass(frozen=True)
class GaitEvents:
    """Heel strikes and toe-offs of one leg.

    Attributes
    ----------
    heel_strikes, toe_offs : ndarray of int
        Sorted row indices.
    method : str
        Detector that produced them (``file``, ``forceplate``, ``contacts``,
        ``zeni`` or ``height``).
    offset_frames : int
        Constant offset that was added to every event.
    """

    heel_strikes: np.ndarray
    toe_offs: np.ndarray
    method: str
    offset_frames: int = 0


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of the runs of True in a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def debounce(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """Remove runs of True, then runs of False, shorter than ``min_frames``."""
    out = mask.astype(bool).copy()
    for value in (True, False):
        starts, ends = _runs(out == value)
        for s, e in zip(starts, ends):
            if e - s < min_frames and s > 0 and e < out.size:
                out[s:e] = not value
    return out


def lowpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (unchanged if too short)."""
    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2 or signal.shape[0] < 20:
        return signal
    sos = butter(order, cutoff_hz, fs=rate_hz, output="sos")
    return sosfiltfilt(sos, signal, axis=0)


@dataclass(frozen=True)
class ContactEvents:
    """Events from foot-contact flags.

    Parameters
    ----------
    debounce_frames : int, default=3
        Contact changes that last fewer frames are treated as flicker.
    """

    debounce_frames: int = 3
    name = "contacts"

    def available(self, leg: LegKinematics) -> bool:
        return leg.heel_contact is not None and leg.toe_contact is not None

    def detect(self, leg: LegKinematics) -> GaitEvents:
        heel = debounce(leg.heel_contact, self.debounce_frames)
        toe = debounce(leg.toe_contact, self.debounce_frames)
        hs, _ = _runs(heel)
        _, to = _runs(toe)
        hs = hs[hs > 0]  # a contact already on at the first frame is not a strike
        to = to[to < leg.n_frames]
        return GaitEvents(hs, to, self.name)


@dataclass(frozen=True)
class ZeniEvents:
    """Zeni et al. (2008) coordinate method on foot/toe positions relative to the pelvis.

    Parameters
    ----------
    cutoff_hz : float, default=6.0
        Low-pass cut-off applied to the forward foot and toe positions.
    min_stride_s : float, default=0.5
        Minimum time between two heel strikes of the same foot.
    """

    cutoff_hz: float = 6.0
    min_stride_s: float = 0.5
    name = "zeni"

    def available(self, leg: LegKinematics) -> bool:
        return leg.foot_rel is not None and bool(np.isfinite(leg.foot_rel[:, 0]).all())

    def forward_signals(self, leg: LegKinematics) -> tuple[np.ndarray, np.ndarray]:
        foot = leg.foot_rel[:, 0]
        toe = leg.toe_rel[:, 0] if leg.toe_rel is not None else foot
        return foot, toe

    def detect(self, leg: LegKinematics) -> GaitEvents:
        foot, toe = self.forward_signals(leg)
        foot = lowpass(foot, leg.rate_hz, self.cutoff_hz)
        toe = lowpass(toe, leg.rate_hz, self.cutoff_hz)
        distance = max(int(self.min_stride_s * leg.rate_hz), 1)
        prominence = 0.25 * np.ptp(foot) if foot.size else 0.0
        hs, _ = find_peaks(foot, distance=distance, prominence=prominence or None)
        to, _ = find_peaks(-toe, distance=distance, prominence=(0.25 * np.ptp(toe)) or None)
        return GaitEvents(hs, to, self.name)


@dataclass(frozen=True)
class HeightEvents(ZeniEvents):
    """Zeni's rule on the two-link foot position computed from the joint angles.

    Used when a recording has no segment positions; needs no walking direction.
    """

    name = "height"

    def available(self, leg: LegKinematics) -> bool:
        return True

    def forward_signals(self, leg: LegKinematics) -> tuple[np.ndarray, np.ndarray]:
        r = foot_position(leg.x, leg.link_lengths_m or DEFAULT_LINKS_M)
        return r[:, 0], r[:, 0]


@dataclass(frozen=True)
class FileEvents:
    """Events recorded in the file (``Recording.events["file"]``), at the marker frames nearest to them."""

    name = "file"

    def available(self, leg: LegKinematics) -> bool:
        return bool(leg.recorded_events) and self.name in leg.recorded_events

    def detect(self, leg: LegKinematics) -> GaitEvents:
        return GaitEvents(*side_events(leg.recorded_events[self.name], leg.side, leg.time_s), self.name)


@dataclass(frozen=True)
class ForcePlateEvents(FileEvents):
    """Force-plate threshold events (``Recording.events["forceplate"]``)."""

    name = "forceplate"


DETECTORS = {
    "file": FileEvents,
    "forceplate": ForcePlateEvents,
    "contacts": ContactEvents,
    "zeni": ZeniEvents,
    "height": HeightEvents,
}
NEEDS = {
    "file": "events in the file (C3D EVENT section)",
    "forceplate": "force plates with heel and toe markers",
    "contacts": "footContacts",
    "zeni": "complete segment positions",
}
EVENT_METHODS = ("auto", *DETECTORS)


def detect_events(leg: LegKinematics, method: str = "auto", *, offset_frames: int = 0) -> GaitEvents:
    """Detect heel strikes and toe-offs of one leg.

    Parameters
    ----------
    leg : LegKinematics
    method : {"auto", "file", "forceplate", "contacts", "zeni", "height"}, default="auto"
        ``auto`` uses, in this order, the first available of: events stored
        in the file, force plates, foot contacts, Zeni (positions without
        gaps), the angle-based fallback.  ``GaitEvents.method`` records which.
    offset_frames : int, default=0
        Constant shift added to every event (e.g. to match force plates).

    Raises
    ------
    GaitUsageError
        When the forced method needs data the recording does not have.
    """
    if method == "auto":
        detector = next(d() for d in DETECTORS.values() if d().available(leg))
    else:
        if method not in DETECTORS:
            raise GaitUsageError(f"unknown event method {method!r}; expected one of {', '.join(EVENT_METHODS)}")
        detector = DETECTORS[method]()
        if not detector.available(leg):
            raise GaitUsageError(f"--events {method} needs {NEEDS[method]}, which this file lacks", file=leg.path)
    events = detector.detect(leg)
    if offset_frames:
        events = replace(
            events,
            heel_strikes=_shift(events.heel_strikes, offset_frames, leg.n_frames),
            toe_offs=_shift(events.toe_offs, offset_frames, leg.n_frames),
            offset_frames=offset_frames,
        )
    return events


def _shift(index: np.ndarray, offset: int, n: int) -> np.ndarray:
    moved = index + offset
    return moved[(moved >= 0) & (moved < n)]
