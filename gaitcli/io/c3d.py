"""Reader for C3D motion-capture files (Plug-in Gait style outputs), via ezc3d.

What is read, and how it maps onto a :class:`~gaitcli.recording.Recording`
--------------------------------------------------------------------------
* **Angles.**  The model outputs ``LHipAngles``, ``LKneeAngles``,
  ``RHipAngles`` and ``RKneeAngles`` (matched by label suffix, so
  ``SI02:LHipAngles`` works) become ``joint_angles`` of shape (n, 4, 3) with
  ``meta.joints = ("jLeftHip", "jLeftKnee", "jRightHip", "jRightKnee")``.  Each
  triple is reordered to the MVNX order (abduction/adduction = PiG Y,
  rotation = PiG Z, flexion = PiG X), so :func:`gaitcli.kinematics.leg_kinematics`
  works unchanged.  Missing outputs are an error.
* **Markers.**  Heel, toe and pelvis markers, found by the case-insensitive
  fnmatch patterns of :data:`DEFAULT_MARKER_PATTERNS` (a subject prefix
  ``Name:`` is ignored), are stored in metres (from ``POINT:UNITS``) under the
  segment names kinematics expects: ``Pelvis`` = mean of both ASIS and the
  posterior markers (both PSIS, or the sacrum), ``LeftFoot``/``RightFoot`` =
  heel, ``LeftToe``/``RightToe`` = toe.  Missing markers are not an error; the
  positions are left out and a note says so (the Zeni detector then is not
  available).  Z is taken as vertical.
* **Gaps.**  A sample whose three coordinates are all exactly 0, or NaN (ezc3d
  writes NaN for a negative residual), is missing.  Interior gaps of at most
  ``max_gap_s`` (default 0.1 s, 10 frames at 100 Hz) are filled linearly; longer
  gaps and gaps at the start or end stay NaN and are counted in
  ``meta.notes``.  The same rule applies to the angle outputs; an angle left NaN
  makes :func:`~gaitcli.kinematics.leg_kinematics` refuse the leg with a
  one-line error.
* **Walking direction.**  On a treadmill the pelvis does not travel, so the
  heading is the horizontal projection of mean ASIS minus mean PSIS (or
  sacrum), written per frame as the yaw quaternion ``orientations["Pelvis"]``
  (w, x, y, z; segment X axis forward), which
  :func:`gaitcli.kinematics.walking_direction` reads.  Frames without a heading
  (pelvis markers missing) get the trial's mean heading.
* **Link lengths.**  ``meta.points`` stays empty: Plug-in Gait exports no hip
  joint centre, so the thigh length cannot be derived reliably.
* **Time.**  ``frame_index`` counts from the header's first frame (0-based),
  ``time_s = frame_index / POINT:RATE``, the time base of C3D event times.
* **Events** (:func:`read_c3d_events`): ``{source: {(side, kind): times}}`` with
  source ``"file"`` (the ``EVENT`` section: ``Foot Strike`` / ``Foot Off`` with
  context ``Left`` / ``Right``) or ``"forceplate"`` (vertical force threshold
  crossings, see :func:`forceplate_event_times`), side ``"left"``/``"right"``,
  kind ``"heel_strike"``/``"toe_off"`` and sorted times in seconds on the
  ``time_s`` axis.  :func:`side_events` turns them into row indices at the
  marker rate.
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.recording import Recording, RecordingMeta

#: Plug-in Gait angle outputs per MVNX joint label.
ANGLE_OUTPUTS: dict[str, str] = {
    "jLeftHip": "LHipAngles",
    "jLeftKnee": "LKneeAngles",
    "jRightHip": "RHipAngles",
    "jRightKnee": "RKneeAngles",
}
#: PiG component (X=0, Y=1, Z=2) for each position of an MVNX angle triple.
PIG_TO_MVNX = (1, 2, 0)

#: Marker roles and their label patterns (fnmatch, case-insensitive), tried in order.
DEFAULT_MARKER_PATTERNS: dict[str, tuple[str, ...]] = {
    "left_heel": ("LHEE", "L*HEE"),
    "right_heel": ("RHEE", "R*HEE"),
    "left_toe": ("LTOE", "LMT2", "L*TOE", "L*MT2"),
    "right_toe": ("RTOE", "RMT2", "R*TOE", "R*MT2"),
    "left_asis": ("LASI", "LASIS"),
    "right_asis": ("RASI", "RASIS"),
    "left_psis": ("LPSI", "LPSIS"),
    "right_psis": ("RPSI", "RPSIS"),
    "sacrum": ("SACR", "SACRUM"),
}
#: Segment name kinematics expects for each foot marker role.
FOOT_SEGMENTS = {
    "left_heel": "LeftFoot",
    "right_heel": "RightFoot",
    "left_toe": "LeftToe",
    "right_toe": "RightToe",
}
#: ``POINT:UNITS`` values and their factor to metres.
LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
#: C3D event labels and contexts understood, and their gaitcli names.
EVENT_LABELS = {"foot strike": "heel_strike", "foot off": "toe_off"}
EVENT_CONTEXTS = {"left": "left", "right": "right"}
#: Shortest force-plate contact kept, seconds (also the window merging events across plates).
MIN_CONTACT_S = 0.1

#: ``{(side, kind): sorted times in seconds}``.
EventTimes = dict[tuple[str, str], np.ndarray]


def _ezc3d():
    try:
        import ezc3d
    except ImportError:
        raise GaitUsageError("reading .c3d files needs the ezc3d package (pip install ezc3d)") from None
    return ezc3d


def _load(path: str) -> dict:
    """The ezc3d object of a file, force-plate data extracted when possible."""
    ezc3d = _ezc3d()
    if not Path(path).is_file():
        raise GaitDataError("no such file", file=path)
    try:
        return ezc3d.c3d(path, extract_forceplat_data=True)
    except Exception:  # noqa: BLE001 - malformed FORCE_PLATFORM: read without it
        pass
    try:
        return ezc3d.c3d(path)
    except Exception as exc:  # noqa: BLE001 - ezc3d raises bare RuntimeError/IOError
        raise GaitDataError(f"cannot read as C3D ({' '.join(str(exc).split())[:120]})", file=path) from None


def _param(c3d: dict, group: str, name: str, default=None):
    try:
        return c3d["parameters"][group][name]["value"]
    except KeyError:
        return default


def _bare(label: str) -> str:
    """A label without its ``Subject:`` prefix, stripped."""
    return label.rsplit(":", 1)[-1].strip()


def _shortened(labels: Iterable[str], limit: int = 12) -> str:
    labels = list(labels)
    text = ", ".join(labels[:limit])
    return text + (f", ... ({len(labels)} labels)" if len(labels) > limit else "")


def match_label(labels: list[str], patterns: Iterable[str]) -> int | None:
    """Index of the first label matching the first pattern that matches any label.

    Patterns are fnmatch patterns compared case-insensitively with the label
    both without and with its ``Subject:`` prefix.
    """
    for pattern in patterns:
        pat = pattern.upper()
        for i, label in enumerate(labels):
            if fnmatchcase(_bare(label).upper(), pat) or fnmatchcase(label.upper(), pat):
                return i
    return None


def _patterns(marker_patterns: Mapping[str, str | Iterable[str]] | None) -> dict[str, tuple[str, ...]]:
    out = dict(DEFAULT_MARKER_PATTERNS)
    for role, pats in (marker_patterns or {}).items():
        if role not in out:
            raise GaitUsageError(
                f"unknown marker role {role!r}; expected one of {', '.join(DEFAULT_MARKER_PATTERNS)}"
            )
        out[role] = (pats,) if isinstance(pats, str) else tuple(pats)
    return out


def fill_gaps(values: np.ndarray, max_gap: int) -> tuple[np.ndarray, int]:
    """Linearly fill interior NaN runs of at most ``max_gap`` frames along axis 0.

    Parameters
    ----------
    values : ndarray (n, k)
        Samples with NaN where missing (a row is missing as a whole).
    max_gap : int
        Longest run of missing frames that is filled.

    Returns
    -------
    filled : ndarray (n, k)
    unfilled : int
        Number of frames still missing (long gaps, gaps at either end).
    """
    out = values.copy()
    missing = np.isnan(out).any(axis=1)
    out[missing] = np.nan
    if not missing.any():
        return out, 0
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    good = np.flatnonzero(~missing)
    for s, e in zip(starts, ends):
        if s == 0 or e == out.shape[0] or e - s > max_gap:
            continue
        rows = np.arange(s, e)
        for k in range(out.shape[1]):
            out[rows, k] = np.interp(rows, good, out[good, k])
    return out, int(np.isnan(out).any(axis=1).sum())


def _point(c3d: dict, index: int) -> np.ndarray:
    """One point as (n, 3) with all-zero and NaN samples set to NaN."""
    xyz = np.array(c3d["data"]["points"][:3, index, :].T, dtype=float)
    xyz[np.all(xyz == 0, axis=1) | np.isnan(xyz).any(axis=1)] = np.nan
    return xyz


def _angles(c3d: dict, labels: list[str], path: str, max_gap: int, notes: list) -> np.ndarray:
    bare = [_bare(lab).upper() for lab in labels]
    found, missing = {}, []
    for joint, output in ANGLE_OUTPUTS.items():
        want = output.upper()
        exact = [i for i, lab in enumerate(bare) if lab == want]
        suffix = [i for i, lab in enumerate(bare) if lab.endswith(want)]
        if exact or suffix:
            found[joint] = (exact or suffix)[0]
        else:
            missing.append(output)
    if missing:
        raise GaitDataError(
            f"no Plug-in Gait angle output {', '.join(missing)}; the file has {_shortened(labels)}",
            file=path,
            where="POINT:LABELS",
        )
    factor = 1.0
    unit = str((_param(c3d, "POINT", "ANGLE_UNITS", ["deg"]) or ["deg"])[0]).strip().lower()
    if unit.startswith("rad"):
        factor = 180.0 / np.pi
    elif unit and not unit.startswith("deg"):
        raise GaitDataError(f"angle units {unit!r}, expected deg or rad", file=path, where="POINT:ANGLE_UNITS")
    out = []
    for joint, index in found.items():
        values, unfilled = fill_gaps(_point(c3d, index), max_gap)
        if unfilled:
            notes.append(f"{labels[index]}: {unfilled} frames missing after filling gaps up to {max_gap} frames")
        out.append(values[:, PIG_TO_MVNX] * factor)
    return np.stack(out, axis=1)


def _markers(c3d, labels, patterns, scale, max_gap, notes) -> dict[str, np.ndarray]:
    """Marker positions in metres by role, for the roles found in the file."""
    out = {}
    for role, pats in patterns.items():
        index = match_label(labels, pats)
        if index is None:
            continue
        values, unfilled = fill_gaps(_point(c3d, index) * scale, max_gap)
        if unfilled:
            notes.append(f"marker {labels[index]}: {unfilled} frames missing after filling gaps up to {max_gap} frames")
        out[role] = values
    return out


def yaw_quaternions(heading: np.ndarray) -> np.ndarray:
    """Yaw-only quaternions (w, x, y, z), shape (n, 4), whose X axis points along ``heading`` (n, 2)."""
    half = 0.5 * np.arctan2(heading[:, 1], heading[:, 0])
    zeros = np.zeros_like(half)
    return np.column_stack([np.cos(half), zeros, zeros, np.sin(half)])


def _segments(markers: dict[str, np.ndarray], path: str, notes: list) -> tuple[dict, dict]:
    """Positions and the pelvis orientation kinematics expects, from the marker roles."""
    positions = {seg: markers[role] for role, seg in FOOT_SEGMENTS.items() if role in markers}
    missing = [role for role in FOOT_SEGMENTS if role not in markers]
    if missing:
        notes.append(f"no marker for {', '.join(missing)}: those foot positions are absent")
    asis = [markers[r] for r in ("left_asis", "right_asis") if r in markers]
    posterior = [markers[r] for r in ("left_psis", "right_psis") if r in markers]
    if len(posterior) < 2:
        posterior = [markers["sacrum"]] if "sacrum" in markers else []
    if len(asis) < 2 or not posterior:
        notes.append("no pelvis (needs both ASIS and both PSIS or a sacrum marker): no walking direction")
        return positions, {}
    front = np.mean(asis, axis=0)
    back = np.mean(posterior, axis=0)
    pelvis = np.mean(asis + posterior, axis=0)
    heel_z = [markers[r][:, 2] for r in ("left_heel", "right_heel") if r in markers]
    if heel_z and np.nanmean(pelvis[:, 2]) <= np.nanmean(heel_z):
        raise GaitDataError(
            "pelvis markers are not above the heel markers along Z; expected Z vertical",
            file=path,
            where="POINT:DATA",
        )
    heading = (front - back)[:, :2]
    norm = np.hypot(heading[:, 0], heading[:, 1])
    ok = np.isfinite(norm) & (norm > 1e-6)
    if not ok.any():
        notes.append("pelvis markers never complete: no walking direction")
        return positions, {}
    heading[ok] /= norm[ok, None]
    if not ok.all():
        mean = heading[ok].mean(axis=0)
        heading[~ok] = mean / np.hypot(*mean)
        notes.append(f"{int((~ok).sum())} frames without pelvis markers use the mean heading")
    positions["Pelvis"] = pelvis
    return positions, {"Pelvis": yaw_quaternions(heading)}


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of the runs of True in a boolean array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _clean(mask: np.ndarray, min_on: int, min_off: int) -> np.ndarray:
    """Close interior off-runs shorter than ``min_off``, then drop interior on-runs shorter than ``min_on``."""
    out = mask.copy()
    starts, ends = _runs(~out)
    for s, e in zip(starts, ends):
        if 0 < s and e < out.size and e - s < min_off:
            out[s:e] = True
    starts, ends = _runs(out)
    for s, e in zip(starts, ends):
        if 0 < s and e < out.size and e - s < min_on:
            out[s:e] = False
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal distance from points ``p`` to segments ``a``-``b`` (all (n, 2))."""
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def forceplate_event_times(
    vertical_n: np.ndarray,
    cop_m: np.ndarray,
    analog_time_s: np.ndarray,
    feet: Mapping[str, tuple[np.ndarray, np.ndarray]],
    time_s: np.ndarray,
    *,
    threshold_n: float = 20.0,
    min_contact_s: float = MIN_CONTACT_S,
    min_gap_s: float = 0.02,
    window_s: float = 0.05,
) -> tuple[EventTimes, int]:
    """Heel strikes and toe-offs seen by one force plate, each assigned to a foot.

    A contact is a run of samples with vertical force at or above
    ``threshold_n``; dips shorter than ``min_gap_s`` are bridged and contacts
    shorter than ``min_contact_s`` dropped.  The foot on the plate is the one
    whose heel-toe line is nearest to the centre of pressure, force-weighted
    over the first (last) ``window_s`` of the contact.  The first sample of a
    contact is a heel strike of the first foot; the first sample below the
    threshold again is a toe-off only when the same foot is still the one on
    the plate.  When the other foot has stepped onto the plate (a cross-over
    step on a split-belt treadmill) the toe-off and the other foot's strike are
    not visible on this plate and no event is made from them.  A contact
    already on at the first sample (still on at the last) gives no heel strike
    (toe-off).

    Parameters
    ----------
    vertical_n : ndarray (m,)
        Vertical ground reaction force in newtons, positive when loaded.
    cop_m : ndarray (m, 2)
        Horizontal centre of pressure in metres.
    analog_time_s : ndarray (m,)
        Time of each force sample on the recording's time axis.
    feet : mapping of side to (heel, toe) ndarrays (n, 3)
        Marker positions in metres at the marker rate.
    time_s : ndarray (n,)
        Marker frame times.
    threshold_n, min_contact_s, min_gap_s, window_s : float

    Returns
    -------
    events : EventTimes
        Only the sides that received an event.
    shared : int
        Number of contacts shared by both feet (toe-off left out).
    """
    rate = 1.0 / np.median(np.diff(analog_time_s))
    on = _clean(vertical_n >= threshold_n, int(round(min_contact_s * rate)), int(round(min_gap_s * rate)))
    window = max(int(round(window_s * rate)), 1)
    marker_rate = 1.0 / np.median(np.diff(time_s))
    out: dict[tuple[str, str], list] = {}
    shared = 0

    def foot_at(part: slice) -> str | None:
        rows = np.round((analog_time_s[part] - time_s[0]) * marker_rate).astype(int)
        rows = np.clip(rows, 0, time_s.size - 1)
        weight = vertical_n[part]
        scores = {}
        for side, (heel, toe) in feet.items():
            d = _segment_distance(cop_m[part], heel[rows, :2], toe[rows, :2])
            ok = np.isfinite(d) & np.isfinite(weight)
            if ok.any():
                scores[side] = float(np.sum(weight[ok] * d[ok]) / np.sum(weight[ok]))
        return min(scores, key=scores.get) if scores else None

    for s, e in zip(*_runs(on)):
        first = foot_at(slice(s, min(s + window, e)))
        last = foot_at(slice(max(e - window, s), e))
        if first is None:
            continue
        if s > 0:
            out.setdefault((first, "heel_strike"), []).append(analog_time_s[s])
        if last != first:
            shared += 1
        elif e < on.size:
            out.setdefault((first, "toe_off"), []).append(analog_time_s[e])
    return {key: np.sort(np.asarray(v, dtype=float)) for key, v in out.items()}, shared


def _merge(times: np.ndarray, kind: str, min_s: float) -> np.ndarray:
    """One event per foot contact across plates: the earliest strike, the latest toe-off."""
    keep: list[float] = []
    for t in np.sort(times):
        if keep and t - keep[-1] < min_s:
            if kind == "toe_off":
                keep[-1] = t
            continue
        keep.append(t)
    return np.asarray(keep, dtype=float)


def _forceplate_events(c3d, markers, time_s, threshold_n, notes) -> EventTimes:
    plates = c3d["data"].get("platform", [])
    feet = {
        side: (markers[f"{side}_heel"], markers[f"{side}_toe"])
        for side in ("left", "right")
        if f"{side}_heel" in markers and f"{side}_toe" in markers
    }
    if not plates:
        return {}
    if not feet:
        notes.append("force plates not assigned to feet: heel or toe markers missing")
        return {}
    header = c3d["header"]["analogs"]
    analog_rate = float(header["frame_rate"])
    out: dict[tuple[str, str], list] = {}
    shared = 0
    for plate in plates:
        force = np.asarray(plate["force"], dtype=float)
        analog_time = (header["first_frame"] + np.arange(force.shape[1])) / analog_rate
        scale = LENGTH_UNITS.get(str(plate.get("unit_position", "mm")).strip().lower(), 1e-3)
        cop = np.asarray(plate["center_of_pressure"], dtype=float)[:2].T * scale
        found, n_shared = forceplate_event_times(force[2], cop, analog_time, feet, time_s, threshold_n=threshold_n)
        shared += n_shared
        for key, times in found.items():
            out.setdefault(key, []).extend(times)
    if shared:
        notes.append(f"{shared} force-plate contacts shared by both feet (cross-over steps): their toe-offs left out")
    return {key: _merge(np.asarray(v, dtype=float), key[1], MIN_CONTACT_S) for key, v in out.items()}


def _file_events(c3d: dict, path: str, notes: list) -> EventTimes:
    """``Foot Strike`` / ``Foot Off`` events of the ``EVENT`` section, in seconds."""
    labels = list(_param(c3d, "EVENT", "LABELS", []) or [])
    if not labels:
        return {}
    contexts = list(_param(c3d, "EVENT", "CONTEXTS", []) or [])
    times = np.asarray(_param(c3d, "EVENT", "TIMES", np.zeros((2, 0))), dtype=float).reshape(2, -1)
    if len(contexts) != len(labels) or times.shape[1] < len(labels):
        raise GaitDataError(
            f"{len(labels)} labels, {len(contexts)} contexts and {times.shape[1]} times; expected one each per event",
            file=path,
            where="EVENT",
        )
    seconds = 60.0 * times[0] + times[1]
    out: dict[tuple[str, str], list] = {}
    skipped = 0
    for label, context, t in zip(labels, contexts, seconds):
        kind = EVENT_LABELS.get(label.strip().lower())
        side = EVENT_CONTEXTS.get(context.strip().lower())
        if kind is None or side is None:
            skipped += 1
            continue
        out.setdefault((side, kind), []).append(t)
    if skipped:
        notes.append(f"{skipped} C3D events other than Foot Strike/Foot Off Left/Right ignored")
    return {key: np.sort(np.asarray(v, dtype=float)) for key, v in out.items()}


def _read(path, marker_patterns, max_gap_s, force_threshold_n) -> tuple[dict, dict[str, EventTimes]]:
    """Everything a Recording is made of, and the events by source."""
    path_s = str(path)
    patterns = _patterns(marker_patterns)
    c3d = _load(path_s)
    rate = float(c3d["header"]["points"]["frame_rate"])
    if not np.isfinite(rate) or rate <= 0:
        raise GaitDataError(f"point rate is {rate!r}, expected a positive number", file=path_s, where="POINT:RATE")
    labels = [str(lab) for lab in (_param(c3d, "POINT", "LABELS", []) or [])]
    n = int(c3d["data"]["points"].shape[2])
    if len(labels) < c3d["data"]["points"].shape[1]:
        labels += [f"unlabelled{i}" for i in range(len(labels), c3d["data"]["points"].shape[1])]
    unit = str((_param(c3d, "POINT", "UNITS", ["mm"]) or ["mm"])[0]).strip().lower()
    if unit not in LENGTH_UNITS:
        raise GaitDataError(f"length units {unit!r}, expected mm, cm or m", file=path_s, where="POINT:UNITS")
    max_gap = int(round(max_gap_s * rate))
    notes: list[str] = []
    joint_angles = _angles(c3d, labels, path_s, max_gap, notes)
    markers = _markers(c3d, labels, patterns, LENGTH_UNITS[unit], max_gap, notes)
    positions, orientations = _segments(markers, path_s, notes)
    frame_index = int(c3d["header"]["points"]["first_frame"]) + np.arange(n, dtype=np.int64)
    time_s = frame_index / rate
    events = {"file": _file_events(c3d, path_s, notes)}
    plates = _forceplate_events(c3d, markers, time_s, force_threshold_n, notes)
    if plates:
        events["forceplate"] = plates
    subjects = _param(c3d, "SUBJECTS", "NAMES", []) or []
    manufacturer = c3d["parameters"].get("MANUFACTURER", {})
    meta = RecordingMeta(
        source_format="c3d",
        version="",
        frame_rate_hz=rate,
        subject_label=str(subjects[0]) if subjects else "",
        configuration="",
        segments=tuple(positions),
        joints=tuple(ANGLE_OUTPUTS),
        contact_labels=None,
        points={},
        app_version=str((manufacturer.get("VERSION_LABEL", {}).get("value") or [""])[0]),
        app_build=str((manufacturer.get("SOFTWARE", {}).get("value") or [""])[0]),
        notes=tuple(notes),
    )
    fields = dict(
        path=path_s,
        meta=meta,
        frame_index=frame_index,
        time_s=time_s,
        joint_angles=joint_angles,
        positions=positions,
        orientations=orientations,
        contacts=None,
    )
    return fields, {source: times for source, times in events.items() if times}


def read_c3d(
    path: str | Path,
    *,
    marker_patterns: Mapping[str, str | Iterable[str]] | None = None,
    max_gap_s: float = 0.1,
    force_threshold_n: float = 20.0,
) -> Recording:
    """Read a C3D file with Plug-in Gait style angle outputs into a :class:`Recording`.

    Parameters
    ----------
    path : str or Path
    marker_patterns : mapping of role to pattern(s), optional
        Overrides of :data:`DEFAULT_MARKER_PATTERNS` (roles ``left_heel``,
        ``right_heel``, ``left_toe``, ``right_toe``, ``left_asis``,
        ``right_asis``, ``left_psis``, ``right_psis``, ``sacrum``); fnmatch
        patterns, case-insensitive, tried in order.
    max_gap_s : float, default=0.1
        Longest marker or angle gap filled by linear interpolation.
    force_threshold_n : float, default=20.0
        Vertical force threshold of the force-plate event detector.

    Returns
    -------
    Recording
        ``meta.source_format == "c3d"``, with the events of
        :func:`read_c3d_events` as ``events``.

    Raises
    ------
    GaitDataError
        Unreadable file, missing angle outputs (naming them and the labels the
        file has), unknown length or angle units, Z not vertical, malformed
        ``EVENT`` section.
    GaitUsageError
        ezc3d not installed, or an unknown marker role.
    """
    fields, events = _read(path, marker_patterns, max_gap_s, force_threshold_n)
    return Recording(**fields, events=events or None)


def read_c3d_events(
    path: str | Path,
    *,
    marker_patterns: Mapping[str, str | Iterable[str]] | None = None,
    force_threshold_n: float = 20.0,
) -> dict[str, EventTimes]:
    """Gait events of a C3D file by source, as described in the module docstring.

    Parameters
    ----------
    path : str or Path
    marker_patterns : mapping, optional
        As for :func:`read_c3d` (the feet are needed to assign force plates).
    force_threshold_n : float, default=20.0

    Returns
    -------
    dict
        ``{"file": EventTimes, "forceplate": EventTimes}``; a source without any
        event is left out.
    """
    return _read(path, marker_patterns, 0.1, force_threshold_n)[1]


def event_rows(times: np.ndarray, time_s: np.ndarray) -> np.ndarray:
    """Event times (seconds) to the nearest row indices of ``time_s``; times outside it are dropped."""
    times = np.asarray(times, dtype=float)
    if time_s.size == 0 or times.size == 0:
        return np.zeros(0, dtype=int)
    rate = (time_s.size - 1) / (time_s[-1] - time_s[0]) if time_s.size > 1 else 1.0
    rows = np.round((times - time_s[0]) * rate).astype(int)
    return np.unique(rows[(rows >= 0) & (rows < time_s.size)])


def side_events(events: EventTimes, side: str, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heel-strike and toe-off row indices of one side at the marker rate.

    Parameters
    ----------
    events : EventTimes
        One source of :func:`read_c3d_events` (e.g. ``events["file"]``).
    side : {"left", "right"}
    time_s : ndarray
        The recording's (or leg's) time axis.

    Returns
    -------
    heel_strikes, toe_offs : ndarray of int
    """
    empty = np.zeros(0)
    return (
        event_rows(events.get((side, "heel_strike"), empty), time_s),
        event_rows(events.get((side, "toe_off"), empty), time_s),
    )
