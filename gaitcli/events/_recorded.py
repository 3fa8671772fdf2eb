"""Events recorded with the file: the C3D ``EVENT`` section and force plates."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from gaitcli.events._base import GaitEvents, runs
from gaitcli.io.c3d import EventTimes, read_c3d, side_events
from gaitcli.kinematics import LegKinematics, foot_lines
from gaitcli.recording import SIDES, ForcePlate, Recording

#: ``{side: (heel, toe)}`` horizontal marker positions (n, 2) in metres at the marker frames.
FootLines = Mapping[str, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class FileEvents:
    """Events recorded in the file (``Recording.events["file"]``), at the marker frames nearest to them."""

    name = "file"

    def available(self, leg: LegKinematics) -> bool:
        return bool(leg.recorded_events) and self.name in leg.recorded_events

    def detect(self, leg: LegKinematics) -> GaitEvents:
        return GaitEvents(*side_events(leg.recorded_events[self.name], leg.side, leg.time_s), self.name)


def _clean(mask: np.ndarray, min_on: int, min_off: int) -> np.ndarray:
    """Close interior off-runs shorter than ``min_off``, then drop interior on-runs shorter than ``min_on``."""
    out = mask.copy()
    for value, shortest in ((False, min_off), (True, min_on)):
        for s, e in zip(*runs(out == value)):
            if 0 < s and e < out.size and e - s < shortest:
                out[s:e] = not value
    return out


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to the segments ``a``-``b`` (all (m, 2)); NaN where any is missing."""
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def _fill_within(values: np.ndarray, on: np.ndarray) -> np.ndarray:
    """NaN inside each run of ``on`` replaced by the previous valid value of that run (the next one at its start)."""
    out = values.copy()
    for s, e in zip(*runs(on)):
        part = out[s:e]
        valid = np.isfinite(part)
        if not valid.any():
            continue
        index = np.where(valid, np.arange(part.size), -1)
        index = np.maximum.accumulate(index)
        index[index < 0] = np.flatnonzero(valid)[0]
        out[s:e] = part[index]
    return out


@dataclass(frozen=True)
class ForcePlateEvents:
    """Heel strikes and toe-offs from force plates, each given to the foot standing on the plate.

    A foot's load on a plate is the vertical force times its share by the
    lever rule on the centre of pressure (COP): with ``d_L``, ``d_R`` the
    horizontal distances of the COP from each foot's heel-toe marker line,
    less ``tolerance_m`` (the markers sit above and inside the sole) and
    floored at 0, the left share is ``d_R / (d_L + d_R)``.  So a foot alone
    on the plate carries all of it, and when both feet share a plate (a
    crossing step on a split-belt treadmill, two feet on one overground plate)
    the force moves from the trailing to the leading foot as the COP does.
    Where both distances are 0 (the feet overlap seen from above) or a marker
    is missing, the share of the previous sample of the contact is kept.

    A heel strike is the first sample of a run of a foot's load at or above
    ``threshold_n``, a toe-off the first sample below it again; dips shorter
    than ``min_gap_s`` are bridged, runs shorter than ``min_contact_s``
    dropped, and a run already on at the first sample (still on at the last)
    gives no strike (toe-off).  A foot's loads on all plates are summed
    first, so a foot standing on two plates (straddling the belts) gives one
    strike and one toe-off.

    Parameters
    ----------
    threshold_n : float, default=20.0
        Vertical load threshold in newtons.
    min_contact_s, min_gap_s : float, default=0.1, 0.02
    tolerance_m : float, default=0.02
        COP distance from a foot's marker line still counted as under that
        foot; also how far beyond a plate's edge the toe tip may be.
    heel_margin_m : float, default=0.05
        How far outside a plate's corners the heel marker may be at a strike
        (it sits on the back of the heel, behind the contact area).
    toe_reach_m : float, default=0.05
        How far the toe tip lies ahead of the toe marker (on the heel-toe
        line); the tip must be over a plate (within ``tolerance_m``) at a
        toe-off.
    min_separation_m : float, default=0.25
        Shortest lever (distance between the feet through the COP) for an
        event inside a shared contact: the share is uncertain by about
        ``tolerance_m / lever`` (8 % at the defaults).
    """

    threshold_n: float = 20.0
    min_contact_s: float = 0.1
    min_gap_s: float = 0.02
    tolerance_m: float = 0.02
    min_separation_m: float = 0.25
    heel_margin_m: float = 0.05
    toe_reach_m: float = 0.05
    name = "forceplate"

    def available(self, leg: LegKinematics) -> bool:
        return bool(leg.forceplates) and leg.feet is not None and set(SIDES) <= set(leg.feet)

    def detect(self, leg: LegKinematics) -> GaitEvents:
        times = self.event_times(leg.forceplates, leg.feet, leg.time_s)
        return GaitEvents(*side_events(times, leg.side, leg.time_s), self.name)

    def recording_events(self, rec: Recording) -> EventTimes:
        """Both sides' events of a whole recording (empty without plates or both feet's markers)."""
        feet = foot_lines(rec.positions)
        if not rec.forceplates or not set(SIDES) <= set(feet):
            return {}
        return self.event_times(rec.forceplates, feet, rec.time_s)

    def foot_loads(self, plate: ForcePlate, feet: FootLines, time_s: np.ndarray) -> dict[str, np.ndarray]:
        """Vertical load (N) of each foot on one plate, per analog sample (0 off contact)."""
        return self._loads(plate, feet, time_s)[0]

    def _loads(self, plate: ForcePlate, feet: FootLines, time_s: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """:meth:`foot_loads` and the COP's summed distance from both feet's lines (the lever's length)."""
        force = plate.force_n[:, 2]
        rate = 1.0 / np.median(np.diff(plate.time_s))
        loaded = np.nan_to_num(force, nan=0.0) >= self.threshold_n
        on = _clean(loaded, int(round(self.min_contact_s * rate)), int(round(self.min_gap_s * rate)))
        marker_rate = (time_s.size - 1) / (time_s[-1] - time_s[0]) if time_s.size > 1 else 1.0
        rows = np.clip(np.round((plate.time_s - time_s[0]) * marker_rate).astype(int), 0, time_s.size - 1)
        cop = plate.cop_m[:, :2]
        raw = [segment_distance(cop, heel[rows], toe[rows]) for heel, toe in (feet["left"], feet["right"])]
        left, right = (np.maximum(d - self.tolerance_m, 0.0) for d in raw)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = np.where(left + right > 0, right / (left + right), np.nan)
        share = _fill_within(np.where(on, share, np.nan), on)
        load = np.where(on, np.nan_to_num(force, nan=0.0), 0.0)
        loads = {"left": load * np.nan_to_num(share, nan=0.0), "right": load * np.nan_to_num(1.0 - share, nan=0.0)}
        return loads, np.nan_to_num(raw[0] + raw[1], nan=0.0)

    def event_times(self, plates: tuple[ForcePlate, ...], feet: FootLines, time_s: np.ndarray) -> EventTimes:
        """Strikes and toe-offs of both feet, in seconds on the plates' time axis.

        Each foot's loads on all plates are summed (on the first plate's time
        axis), so a foot standing on two plates at once gives one strike (its
        first load) and one toe-off (its last).  A strike is kept only with
        the heel marker over a plate (``heel_margin_m``), a toe-off only with
        the toe tip (``toe_reach_m`` ahead of the toe marker) over one, so a
        foot rolling off the edge of a plate gives no toe-off.  An event
        inside a contact another foot shares (a plate loaded on both sides of
        it) is kept only when the lever, the COP's summed distance from both
        feet's lines, is at least ``min_separation_m`` there.
        """
        if not plates:
            return {}
        axis = plates[0].time_s
        total = {side: np.zeros(axis.size) for side in SIDES}
        loaded = np.zeros((len(plates), axis.size), dtype=bool)
        lever = np.zeros((len(plates), axis.size))
        for k, plate in enumerate(plates):
            same = plate.time_s.size == axis.size and np.array_equal(plate.time_s, axis)
            loads, distance = self._loads(plate, feet, time_s)
            lever[k] = distance if same else np.interp(axis, plate.time_s, distance, left=0.0, right=0.0)
            for side, load in loads.items():
                on_axis = load if same else np.interp(axis, plate.time_s, load, left=0.0, right=0.0)
                total[side] += on_axis
                loaded[k] |= on_axis > 0
        rate = 1.0 / np.median(np.diff(axis))
        marker_rate = (time_s.size - 1) / (time_s[-1] - time_s[0]) if time_s.size > 1 else 1.0
        corners = [plate.corners_m[:, :2] for plate in plates]
        out = {}
        for side, load in total.items():
            on = _clean(load >= self.threshold_n, int(round(self.min_contact_s * rate)),
                        int(round(self.min_gap_s * rate)))
            starts, ends = runs(on)
            for kind, rows, part in (("heel_strike", starts[starts > 0], 0), ("toe_off", ends[ends < on.size], 1)):
                frames = np.clip(np.round((axis[rows] - time_s[0]) * marker_rate).astype(int), 0, time_s.size - 1)
                heel, toe = feet[side][0][frames], feet[side][1][frames]
                if part == 0:
                    point, margin = heel, self.heel_margin_m
                else:
                    ahead = toe - heel
                    ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9)
                    point, margin = toe + self.toe_reach_m * ahead, self.tolerance_m
                over = np.zeros(rows.size, dtype=bool)
                for quad in corners:
                    over |= _inside(point, quad, margin)
                shared = loaded[:, rows] & loaded[:, rows - 1]
                short = (shared & (lever[:, rows] < self.min_separation_m)).any(axis=0)
                keep = over & ~short
                if keep.any():
                    out[(side, kind)] = axis[rows[keep]]
        return out


def _inside(points: np.ndarray, corners: np.ndarray, margin: float) -> np.ndarray:
    """Points (k, 2) inside the convex polygon ``corners`` (c, 2), grown by ``margin``; False for NaN points."""
    edges = np.roll(corners, -1, axis=0) - corners
    length = np.linalg.norm(edges, axis=1)
    if not (length > 0).all():  # a plate without area in this plane (seen edge-on, e.g. a Y-up file): no point in it
        return np.zeros(points.shape[0], dtype=bool)
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / length[:, None]
    if np.sum((corners.mean(axis=0) - corners) * normals, axis=1).mean() < 0:
        normals = -normals  # normals point inwards
    depth = np.einsum("kcd,cd->kc", points[:, None, :] - corners[None, :, :], normals)
    with np.errstate(invalid="ignore"):
        return np.all(depth >= -margin, axis=1)


@dataclass(frozen=True)
class ChosenEvents:
    """Heel strikes and toe-offs merged from several detectors (:func:`choose_events`), with each one's source.

    Attributes
    ----------
    heel_strikes, toe_offs : ndarray of int
        Sorted row indices.
    heel_strike_sources, toe_off_sources : tuple of str
        The detector (``GaitEvents.method``) each event came from.
    shifts : dict
        ``{method: (heel-strike shift, toe-off shift)}`` in frames, added to
        that detector's events to put them on the first detector's time base.
    """

    heel_strikes: np.ndarray
    toe_offs: np.ndarray
    heel_strike_sources: tuple[str, ...]
    toe_off_sources: tuple[str, ...]
    shifts: dict[str, tuple[int, int]]

    @property
    def method(self) -> str:
        """The sources used, in priority order, joined by ``+`` (e.g. ``file+zeni``)."""
        used = set(self.heel_strike_sources) | set(self.toe_off_sources)
        return "+".join(m for m in self.shifts if m in used)

    def as_gait_events(self) -> GaitEvents:
        """The merged events with the source of each heel strike (:meth:`GaitEvents.cycle_source`)."""
        return GaitEvents(self.heel_strikes, self.toe_offs, self.method,
                          heel_strike_sources=self.heel_strike_sources)


def _shift(reference: np.ndarray, events: np.ndarray, match: int, min_matches: int) -> int:
    """Median frames from ``events`` to their nearest ``reference`` event within ``match`` (0 with too few)."""
    if reference.size == 0 or events.size == 0:
        return 0
    diff = reference[np.abs(reference[None, :] - events[:, None]).argmin(axis=1)] - events
    diff = diff[np.abs(diff) <= match]
    return int(np.round(np.median(diff))) if diff.size >= min_matches else 0


def choose_events(
    candidates: list[GaitEvents],
    rate_hz: float,
    n_frames: int,
    *,
    exclusion_s: float = 0.3,
    match_s: float = 0.15,
    min_matches: int = 2,
) -> ChosenEvents:
    """Merge detectors by priority: each event from the first that has one there.

    All events of ``candidates[0]`` are kept; a later detector adds only the
    events (of each kind) farther than ``exclusion_s`` from every event kept
    so far, so file events are used where the file has them, force-plate
    events where a foot is on a plate, and a kinematic detector elsewhere.
    Before that, each later detector is put on the time base of the events
    kept so far: its events are shifted by the median difference to the kept
    events they match within ``match_s`` (when at least ``min_matches`` do;
    e.g. Zeni's heel strikes are about 3 frames early against force plates).

    Parameters
    ----------
    candidates : list of GaitEvents
        In priority order (e.g. file, forceplate, zeni); their ``method`` names
        the source.
    rate_hz : float
    n_frames : int
        Rows of the leg; shifted events outside ``[0, n_frames)`` are dropped.
    exclusion_s, match_s : float, default=0.3, 0.15
        ``exclusion_s`` stays below half the shortest accepted stride (0.6 s).
    min_matches : int, default=2

    Returns
    -------
    ChosenEvents
    """
    exclusion, match = exclusion_s * rate_hz, int(round(match_s * rate_hz))
    kept = {"hs": (np.zeros(0, dtype=int), []), "to": (np.zeros(0, dtype=int), [])}
    shifts: dict[str, tuple[int, int]] = {}
    for cand in candidates:
        moved = []
        for kind, events in (("hs", cand.heel_strikes), ("to", cand.toe_offs)):
            rows, sources = kept[kind]
            events = np.asarray(events, dtype=int)
            shift = _shift(rows, events, match, min_matches) if rows.size else 0
            events = events + shift
            events = events[(events >= 0) & (events < n_frames)]
            if rows.size:
                events = events[np.min(np.abs(events[:, None] - rows[None, :]), axis=1) > exclusion] if events.size else events
            merged = np.concatenate([rows, events])
            order = np.argsort(merged, kind="stable")
            kept[kind] = (merged[order], [(sources + [cand.method] * events.size)[i] for i in order])
            moved.append(shift)
        shifts.setdefault(cand.method, (moved[0], moved[1]))
    return ChosenEvents(kept["hs"][0], kept["to"][0], tuple(kept["hs"][1]), tuple(kept["to"][1]), shifts)


def read_c3d_events(
    path: str | Path,
    *,
    marker_patterns: Mapping[str, str | Iterable[str]] | None = None,
    vertical: str = "auto",
    forceplate=None,
) -> dict[str, EventTimes]:
    """Gait events of a C3D file by source: ``"file"`` and ``"forceplate"``.

    Parameters
    ----------
    path : str or Path
    marker_patterns, vertical
        As for :func:`gaitcli.io.c3d.read_c3d` (the feet are needed to assign force plates).
    forceplate : gaitcli.events.ForcePlateEvents, optional
        The force-plate detector (default settings when omitted).

    Returns
    -------
    dict
        ``{"file": EventTimes, "forceplate": EventTimes}``; a source without any
        event is left out.
    """
    rec = read_c3d(path, marker_patterns=marker_patterns, max_gap_s=0.1, vertical=vertical)
    plates = (forceplate or ForcePlateEvents()).recording_events(rec)
    out = dict(rec.events or {})
    if plates:
        out["forceplate"] = plates
    return out
