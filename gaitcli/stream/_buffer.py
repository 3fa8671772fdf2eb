"""Received frames to a bounded history of contiguous frames, with short gaps filled.

Real streams drop frames (whole samples, or one message type of a sample).
The hip and knee flexion, which the analysis uses, are recovered first from
the other message: when a frame's joint angles (type 20) are lost but its
segment pose (type 02) arrived, the flexion is computed from the segments'
quaternions (:func:`gaitcli.stream._frames.leg_flexion_from_pose`, MVN's own
definition), once the stream has shown that the two agree (the last
:data:`AGREE_FRAMES` frames with both messages within ``pose_flexion_tol_deg``).
What is still missing is interpolated: :class:`FrameBuffer` fills a gap of at
most ``max_gap_frames`` frames in a channel (joint angles; segment pose; leg
flexion) once the second received frame after it has arrived, with the smoother
of the two parabolas through received frames on either side (:func:`eno_fill`;
quaternions normalised afterwards), and marks those frames as filled.
:func:`one_sided_refill` and :func:`turn_distance` read the filled frames a
second way, from one side, which ``gait live`` uses to find the cycles whose
lost frames may have taken what no interpolation restores.  A longer gap is not
bridged: the frames whose channel cannot be filled are left out, so the frame
numbers jump there and
:func:`gaitcli.cycles.segment_cycles` rejects any cycle across it ("gap in frame
numbers"): a cycle is never scored from gapped data silently.

Implausible values (hip or knee flexion outside the ranges of
:mod:`gaitcli.kinematics`, segments more than 1 km away, quaternions far from
unit norm) count as missing.

Only the last ``history_frames`` contiguous frames are kept in memory; every
frame is also appended to an optional spool file (for ``--record``), so memory
does not grow with the session's length.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.kinematics import HIP_RANGE_DEG, KNEE_RANGE_DEG
from gaitcli.recording import LEG_SEGMENTS
from gaitcli.stream._frames import FLEXION_JOINTS, leg_flexion_from_pose

N_SEG, N_JOINT = len(SEGMENTS), len(JOINTS)
#: Rows of :data:`~gaitcli.stream._frames.FLEXION_JOINTS` (left hip, left knee, right hip, right knee) in the
#: frames' joint order, and of :data:`gaitcli.recording.LEG_SEGMENTS` in their segment order.
FLEXION_ROWS = np.array([list(JOINTS).index(j) for j in FLEXION_JOINTS])
LEG_SEGMENT_ROWS = np.array([SEGMENTS.index(s) for s in LEG_SEGMENTS])
_LO = np.array([HIP_RANGE_DEG[0], KNEE_RANGE_DEG[0]] * 2)  # hip, knee, hip, knee flexion bounds
_HI = np.array([HIP_RANGE_DEG[1], KNEE_RANGE_DEG[1]] * 2)


def angles_usable(angles: np.ndarray) -> bool:
    """Hip and knee angles present, finite and flexion within the plausible range of :mod:`gaitcli.kinematics`."""
    leg = angles.take(FLEXION_ROWS, axis=0)  # (take: a few times faster than fancy indexing on tiny arrays)
    return bool(np.isfinite(leg).all()) and flexion_usable(leg[:, 2])


def flexion_usable(flex: np.ndarray) -> bool:
    """Hip, knee, hip, knee flexion finite and within the plausible ranges of :mod:`gaitcli.kinematics`."""
    return bool(((flex >= _LO) & (flex <= _HI)).all())

#: One frame as spooled to disk (little-endian, fixed size).
FRAME_DTYPE = np.dtype([
    ("index", "<i8"), ("filled", "u1"), ("angles", "<f4", (N_JOINT, 3)), ("pos", "<f4", (N_SEG, 3)),
    ("quat", "<f4", (N_SEG, 4)),
])
#: ``filled`` bits: joint angles not received (all joints but the leg flexion interpolated), segment pose
#: interpolated, hip and knee flexion interpolated, hip and knee flexion computed from the received pose.
FILLED_ANGLES, FILLED_POSE, FILLED_FLEXION, FLEXION_FROM_POSE = 1, 2, 4, 8
#: Consecutive frames with both messages whose flexion agrees before the pose stands in for lost joint angles.
AGREE_FRAMES = 5


@dataclass(frozen=True)
class BufferStats:
    """What the buffer did with the frames it was given."""

    frames: int
    filled_angles: int
    filled_pose: int
    filled_flexion: int
    flexion_from_pose: int
    dropped: int
    breaks: int

    def to_json(self) -> dict:
        return {"frames_kept": self.frames, "frames_filled_angles": self.filled_angles,
                "frames_filled_pose": self.filled_pose, "frames_filled_flexion": self.filled_flexion,
                "frames_flexion_from_pose": self.flexion_from_pose, "frames_dropped": self.dropped,
                "breaks": self.breaks}


def interpolate(t: int, before, left, right) -> np.ndarray:
    """Values at frame ``t`` inside a gap: the quadratic through ``before``, ``left`` and ``right``.

    ``left`` and ``right`` are the received ``(index, values)`` on either side
    of the gap, ``before`` the one received before ``left`` (None: a straight
    line from ``left`` to ``right``).  A parabola follows the curvature of
    joint angles, which a straight line cuts (its error is of order ``h^2``,
    the parabola's ``h^3``, for a gap of ``h`` frames).
    """
    (t1, v1), (t2, v2) = left, right
    if before is None:
        w = (t - t1) / (t2 - t1)
        return (1.0 - w) * v1 + w * v2
    t0, v0 = before
    l0, l1, l2 = _lagrange3(t, t0, t1, t2)
    return l0 * v0 + l1 * v1 + l2 * v2


def _lagrange3(t, t0, t1, t2):
    """The Lagrange weights of three nodes ``t0, t1, t2`` at ``t`` (scalars or arrays that broadcast)."""
    return ((t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2)),
            (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2)),
            (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1)))


def _curvature(a, b, c) -> np.ndarray:
    """Absolute second divided difference of three ``(index, values)`` points (per component)."""
    (t0, v0), (t1, v1), (t2, v2) = a, b, c
    return np.abs(((v2 - v1) / (t2 - t1) - (v1 - v0) / (t1 - t0)) / (t2 - t0))


def eno_fill(t, before, left, right, after) -> np.ndarray:
    """Values at frame(s) ``t`` inside a gap: per component the smoother of two parabolas.

    The parabola through ``before``, ``left``, ``right`` (:func:`interpolate`)
    and the one through ``left``, ``right``, ``after`` (``after``: the first
    frame received after ``right``); for each component the one whose second
    divided difference is smaller (the ENO choice of stencil, Harten, Engquist,
    Osher & Chakravarthy 1987).  Where the motion turns sharply next to the
    gap, e.g. the simulated knee that starts extending 25 deg per frame after
    its swing peak, the parabola across the turn is off by up to 12 deg and the
    one on the smooth side of it by about 1 deg.  With ``before`` or ``after``
    None the other parabola is used; with both None, a straight line.
    """
    if after is None:
        return interpolate(t, before, left, right)
    nxt = interpolate(t, after, left, right)  # a parabola through three points: their order is free
    if before is None:
        return nxt
    smoother = _curvature(left, right, after) < _curvature(before, left, right)
    return np.where(smoother, nxt, interpolate(t, before, left, right))


def _quadratic_at(t: np.ndarray, ts: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """Row by row, the parabola through ``(ts[i, j], vs[i, j])``, j = 0..2, at ``t[i]``: shape (m, c)."""
    w = np.stack(_lagrange3(t, ts[:, 0], ts[:, 1], ts[:, 2]), axis=1)  # (m, 3)
    return np.einsum("mj,mjc->mc", w, vs)


def one_sided_refill(values: np.ndarray, filled: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``values`` (n, m) with each filled frame refilled from one side of it.

    For a filled frame, the parabolas through the three received frames
    before it and through the three after it are extended to it; per
    component the one nearer the frame's fill replaces it.  Where the motion
    is smooth both continuations pass close to the fill.  Where a lost frame
    is the corner of a sharp turn (the simulated knee's swing peak, the toe
    leaving the ground), every interpolation cuts the corner and the nearer
    continuation is still far from it: the difference (:func:`turn_distance`)
    measures what the gap may have taken, and the refilled values are a
    second, equally plausible reading of the lost frames (``gait live``
    re-detects the events on them).  Frames without three received frames on
    both sides keep their values.
    """
    out = values.copy()
    known = np.flatnonzero(~filled)
    lost = np.flatnonzero(filled)
    k = np.searchsorted(known, lost)
    ok = (k >= 3) & (k + 3 <= known.size)
    lost, k = lost[ok], k[ok]
    if not lost.size:
        return out
    t = index[lost].astype(np.float64)
    before = known[k[:, None] + np.arange(-3, 0)]
    after = known[k[:, None] + np.arange(0, 3)]
    ext = np.stack([_quadratic_at(t, index[js].astype(np.float64), values[js].astype(np.float64))
                    for js in (before, after)])  # (2, m, c)
    near = np.abs(ext[1] - values[lost]) < np.abs(ext[0] - values[lost])
    out[lost] = np.where(near, ext[1], ext[0])
    return out


def turn_distance(values: np.ndarray, filled: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Per frame, the largest component of ``|one_sided_refill - values|`` (0 on received frames)."""
    return np.abs(one_sided_refill(values, filled, index) - values).max(axis=1, initial=0.0)


def pose_usable(pos: np.ndarray, quat: np.ndarray) -> bool:
    """Leg segments present, within 1 km of the origin, with quaternions of norm 0.9-1.1."""
    # NaN fails every comparison and min/max keep it, so the bounds also reject non-finite values
    p = pos.take(LEG_SEGMENT_ROWS, axis=0)
    q = quat.take(LEG_SEGMENT_ROWS, axis=0).astype(np.float64)
    norm2 = (q * q).sum(axis=1)  # 0.9 < |q| < 1.1
    return bool(-1000.0 < p.min() and p.max() < 1000.0 and 0.81 < norm2.min() and norm2.max() < 1.21)


def _store_finite(out: np.ndarray, values: np.ndarray) -> None:
    """``out[...] = values`` with NaN as 0 and infinities as the largest floats (``np.nan_to_num``)."""
    out[...] = values
    if not np.isfinite(out).all():
        out[...] = np.nan_to_num(values, nan=0.0)


class _Row:
    __slots__ = ("index", "angles", "pos", "quat", "flex", "from_pose", "state")

    def __init__(self, index, angles, pos, quat, flex, from_pose, state):
        self.index, self.angles, self.pos, self.quat, self.state = index, angles, pos, quat, state
        self.flex, self.from_pose = flex, from_pose


# channels: joint angles, segment pose, hip and knee flexion (received or from the pose)
_ANGLES, _POSE, _FLEX = 0, 1, 2
# channel states in _Row.state[c]: 0 missing (may still be filled), 1 received, 2 filled, 3 unfillable,
# 4 in a gap whose far side has arrived (filled when the frame after that arrives: eno_fill)
_MISSING, _OK, _FILLED, _DEAD, _AWAIT = 0, 1, 2, 3, 4


class FrameBuffer:
    """Contiguous frames of one avatar, in MVNX order.

    Parameters
    ----------
    max_gap_frames : int, default=6
        Longest run of missing frames of a channel that is interpolated.
    history_frames : int, default=2400
        Frames kept in memory (the analysis window).
    spool : binary file, optional
        Every kept frame is appended to it as a :data:`FRAME_DTYPE` record.
    pose_flexion_tol_deg : float or None, default=0.5
        Largest difference between received and pose-computed flexion for the
        two to count as agreeing (None: never use the pose for lost angles).
    angles_gap_frames : int or None, default=None
        Longest run of frames without joint angles (type 20) that is bridged
        when their hip and knee flexion is known otherwise (from the pose, or
        interpolated within ``max_gap_frames``); a run longer than
        ``max_gap_frames`` is bridged with straight lines.  Only hip and knee
        flexion are analysed; the other angles are kept for ``--record``.
        None: ``max_gap_frames``.
    """

    def __init__(self, max_gap_frames: int = 6, history_frames: int = 2400, spool: BinaryIO | None = None,
                 pose_flexion_tol_deg: float | None = 0.5, angles_gap_frames: int | None = None):
        self.max_gap_frames = max_gap_frames
        angles_gap = max_gap_frames if angles_gap_frames is None else max(angles_gap_frames, max_gap_frames)
        self._gap_limit = {_ANGLES: angles_gap, _POSE: max_gap_frames, _FLEX: max_gap_frames}
        self.history_frames = history_frames
        self.spool = spool
        self.pose_flexion_tol_deg = pose_flexion_tol_deg
        # the last AGREE_FRAMES frames with both messages: [received flexion, quaternions, agreed (None: not checked)]
        self._both: deque = deque(maxlen=AGREE_FRAMES)
        self.first_sample: int | None = None  # sample counter of frame index 0
        self._cap = 2 * history_frames
        self._data = np.zeros(self._cap, dtype=FRAME_DTYPE)
        self._n = 0
        self._pending: list[_Row] = []
        self._last_index: int | None = None
        self._last_sample: int | None = None
        self._offset = 0
        self._valid: list[tuple[int, np.ndarray] | None] = [None] * 3  # last received (index, values) per channel
        self._before: list[tuple[int, np.ndarray] | None] = [None] * 3  # the one received before it
        self._gap: list[tuple | None] = [None] * 3  # per channel: (rows, before, left, right) awaiting `after`
        self._counts = {"frames": 0, "filled_angles": 0, "filled_pose": 0, "filled_flexion": 0,
                        "flexion_from_pose": 0, "dropped": 0, "breaks": 0}
        self.total = 0

    @property
    def stats(self) -> BufferStats:
        return BufferStats(**self._counts)

    def push(self, sample: int, angles: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> int:
        """Add one received frame (NaN marks absent values); return how many frames became final."""
        if self._last_sample is not None and sample <= self._last_sample:  # counter restarted
            self._offset = self._last_index + self.max_gap_frames + 2 - sample
            self._counts["breaks"] += 1
        elif self._last_sample is not None and sample - self._last_sample - 1 > self.max_gap_frames:
            self._counts["breaks"] += 1
        index = sample + self._offset if self._last_index is not None else 0
        if self._last_index is None:
            self._offset = -sample
            self.first_sample = sample
        self._last_sample = sample
        if self._last_index is not None:
            missing = index - self._last_index - 1
            if 0 < missing <= self.max_gap_frames:
                for k in range(self._last_index + 1, index):
                    self._pending.append(_Row(k, None, None, None, None, False, [_MISSING] * 3))
        self._last_index = index
        angles_ok = angles_usable(angles)
        pose_ok = pose_usable(pos, quat)
        flex, from_pose = self._flexion(angles, quat, angles_ok, pose_ok)
        oks = (angles_ok, pose_ok, flex is not None)
        row = _Row(index, angles, pos, quat, flex, from_pose, [_OK if ok else _MISSING for ok in oks])
        self._pending.append(row)
        for c, ok in enumerate(oks):
            self._resolve(c, index, ok, row)
        return self._finalise(final=False)

    def _flexion(self, angles: np.ndarray, quat: np.ndarray, angles_ok: bool, pose_ok: bool):
        """The frame's hip and knee flexion and whether it comes from the pose (None: neither message has it)."""
        tol = self.pose_flexion_tol_deg
        if angles_ok:
            flex = angles[FLEXION_ROWS, 2].astype(np.float64)
            if pose_ok and tol is not None:
                self._both.append([flex, quat, None])
            return flex, False
        if pose_ok and tol is not None and self._pose_agrees(tol):
            flex = leg_flexion_from_pose(quat)
            if flexion_usable(flex):
                return flex, True
        return None, False

    def _pose_agrees(self, tol: float) -> bool:
        """The last :data:`AGREE_FRAMES` frames with both messages agree (checked when first needed, so a
        stream that loses nothing never pays for the check)."""
        if len(self._both) < AGREE_FRAMES:
            return False
        for entry in self._both:
            if entry[2] is None:
                entry[2] = bool(np.abs(leg_flexion_from_pose(entry[1]) - entry[0]).max() <= tol)
            if not entry[2]:
                return False
        return True

    def flush(self) -> int:
        """End of stream: frames still waiting for a channel are dropped; return frames made final."""
        for c, gap in enumerate(self._gap):
            if gap is not None:
                self._fill_gap(c, gap, None)
        for row in self._pending:
            row.state = [_DEAD if s == _MISSING else s for s in row.state]
        return self._finalise(final=True)

    def _values(self, row: _Row, c: int) -> np.ndarray:
        if c == _ANGLES:
            return row.angles.reshape(-1)
        if c == _FLEX:
            return row.flex
        return np.concatenate([row.pos.reshape(-1), row.quat.reshape(-1)])

    def _resolve(self, c: int, index: int, ok: bool, row: _Row) -> None:
        last, near = self._valid[c], self._gap_limit[c]
        gap = self._gap[c]
        if gap is not None and (ok or index - gap[3][0] > near):  # the gap's frame `after` is here or never comes
            after = (index, self._values(row, c)) if ok and index - gap[3][0] - 1 <= near else None
            self._fill_gap(c, gap, after)
        waiting = [r for r in self._pending if r.state[c] == _MISSING and r is not row]
        if ok:
            now = self._values(row, c)
            bridged = last is not None and index - last[0] - 1 <= near
            if waiting and bridged:
                for r in waiting:
                    r.state[c] = _AWAIT
                self._gap[c] = (waiting, self._before[c], last, (index, now))
            else:
                for r in waiting:
                    r.state[c] = _DEAD
            self._before[c] = last if bridged else None
            self._valid[c] = (index, now)
        elif last is None or index - last[0] > near:
            for r in waiting + [row]:
                r.state[c] = _DEAD

    def _fill_gap(self, c: int, gap: tuple, after) -> None:
        rows, before, left, right = gap
        if right[0] - left[0] - 1 > self.max_gap_frames:  # a long gap of the joint angles: straight lines
            before = after = None
        for r in rows:
            self._fill(r, c, eno_fill(r.index, before, left, right, after))
        self._gap[c] = None

    def _fill(self, r: _Row, c: int, values: np.ndarray) -> None:
        if c == _FLEX:
            r.flex = values
        elif c == _ANGLES:
            keep = r.angles
            r.angles = values.reshape(N_JOINT, 3).astype(np.float32)
            if keep is not None:  # joints that did arrive stay as received
                r.angles = np.where(np.isfinite(keep), keep, r.angles)
        else:
            r.pos = values[: 3 * N_SEG].reshape(N_SEG, 3).astype(np.float32)
            q = values[3 * N_SEG:].reshape(N_SEG, 4)
            norm = np.linalg.norm(q, axis=1, keepdims=True)
            r.quat = (q / np.where(norm > 0, norm, 1.0)).astype(np.float32)
        r.state[c] = _FILLED

    def _finalise(self, final: bool) -> int:
        done = 0
        while self._pending and all(s != _MISSING and s != _AWAIT for s in self._pending[0].state):
            row = self._pending.pop(0)
            if _DEAD in row.state:
                self._counts["dropped"] += 1
                continue
            self._append(row)
            done += 1
        return done

    def _append(self, row: _Row) -> None:
        if self._n == self._cap:
            keep = self.history_frames
            self._data[:keep] = self._data[self._n - keep:self._n]
            self._n = keep
        rec = self._data[self._n]
        filled = ((FILLED_ANGLES if row.state[_ANGLES] == _FILLED else 0)
                  | (FILLED_POSE if row.state[_POSE] == _FILLED else 0)
                  | (FILLED_FLEXION if row.state[_FLEX] == _FILLED else 0)
                  | (FLEXION_FROM_POSE if row.from_pose else 0))
        rec["index"], rec["filled"] = row.index, filled
        _store_finite(rec["angles"], row.angles)
        rec["angles"][FLEXION_ROWS, 2] = row.flex
        _store_finite(rec["pos"], row.pos)
        quat = rec["quat"]
        quat[...] = row.quat
        if not np.isfinite(quat).all():
            quat[~np.isfinite(quat).all(axis=1)] = (1.0, 0.0, 0.0, 0.0)
        self._n += 1
        self.total += 1
        counts = self._counts
        counts["frames"] += 1
        counts["filled_angles"] += bool(filled & FILLED_ANGLES)
        counts["filled_pose"] += bool(filled & FILLED_POSE)
        counts["filled_flexion"] += bool(filled & FILLED_FLEXION)
        counts["flexion_from_pose"] += bool(filled & FLEXION_FROM_POSE)
        if self.spool is not None:
            self.spool.write(self._data[self._n - 1:self._n].tobytes())

    @property
    def newest_index(self) -> int | None:
        """Frame index of the newest final frame (None before the first)."""
        return int(self._data["index"][self._n - 1]) if self._n else None

    def window(self) -> np.ndarray:
        """The last ``history_frames`` final frames (a copy, :data:`FRAME_DTYPE` records)."""
        return self._data[max(0, self._n - self.history_frames):self._n].copy()
