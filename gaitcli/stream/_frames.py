"""Stream items to MVNX-ordered arrays and back: segment IDs, joint point pairs, body layout.

Segments are numbered as in MVNX ``<segments>`` (ID = index + 1, 23 for a full
body; props and fingers have higher IDs and are ignored).  A type-20 joint is
identified by the segments of its two points (``point ID // 256``): the
right hip connects Pelvis (1) and RightUpperLeg (16), the right knee
RightUpperLeg (16) and RightLowerLeg (17), and so on for the 22 joints of
:data:`gaitcli.io.mvnx_writer.JOINTS`; the ergonomic joints of MVN 2019+
streams connect other segment pairs and are ignored.  The segment pair does
not depend on the local point index, which the specification leaves to the
body model.  One passage of the specification encodes point IDs as
``100 x segment ID``; the decoder uses the base under which more of a
datagram's pairs are body joints.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.kinematics import JOINTS as LEG_JOINTS
from gaitcli.stream._protocol import Items, point_segment

N_SEGMENTS = len(SEGMENTS)
N_JOINTS = len(JOINTS)
#: (parent segment ID, child segment ID) -> index into :data:`JOINTS`.
JOINT_BY_SEGMENTS: dict[tuple[int, int], int] = {
    (SEGMENTS.index(a) + 1, SEGMENTS.index(b) + 1): i for i, (a, b) in enumerate(JOINTS.values())
}
_PAIR_CODES = np.array([p * 256 + c for p, c in JOINT_BY_SEGMENTS], dtype=np.int64)
_PAIR_INDEX = np.array(list(JOINT_BY_SEGMENTS.values()), dtype=np.int64)
_ORDER = np.argsort(_PAIR_CODES)
_PAIR_CODES, _PAIR_INDEX = _PAIR_CODES[_ORDER], _PAIR_INDEX[_ORDER]


#: Segment IDs 1..23 in order, as a full-body type 02 datagram carries them (uint32 bytes).
_EVERY_SEGMENT = np.arange(1, N_SEGMENTS + 1, dtype=np.uint32).tobytes()


def pose_arrays(items: Items | None) -> tuple[np.ndarray, np.ndarray]:
    """Type 02 items to positions (23, 3) and quaternions (23, 4) in segment order; NaN where absent."""
    if items is not None and items.ids.shape == (N_SEGMENTS, 1) and items.ids.tobytes() == _EVERY_SEGMENT:
        return items.values[:, :3].copy(), items.values[:, 3:7].copy()  # the usual full body, in order
    pos = np.full((N_SEGMENTS, 3), np.nan, dtype=np.float32)
    quat = np.full((N_SEGMENTS, 4), np.nan, dtype=np.float32)
    if items is not None:
        seg = items.ids[:, 0].astype(np.int64) - 1
        ok = (seg >= 0) & (seg < N_SEGMENTS)
        pos[seg[ok]] = items.values[ok, :3]
        quat[seg[ok]] = items.values[ok, 3:7]
    return pos, quat


#: Hip and knee of each leg in :mod:`gaitcli.kinematics` order (left hip, left knee, right hip, right knee).
FLEXION_JOINTS: tuple[str, ...] = tuple(j for pair in LEG_JOINTS.values() for j in pair)
_FLEX_SEGS = sorted({SEGMENTS.index(s) for j in FLEXION_JOINTS for s in JOINTS[j]})
_FLEX_PARENT = np.array([_FLEX_SEGS.index(SEGMENTS.index(JOINTS[j][0])) for j in FLEXION_JOINTS])
_FLEX_CHILD = np.array([_FLEX_SEGS.index(SEGMENTS.index(JOINTS[j][1])) for j in FLEXION_JOINTS])
_FLEX_SIGN = np.array([-1.0 if j.endswith("Knee") else 1.0 for j in FLEXION_JOINTS])


def leg_flexion_from_pose(quat: np.ndarray) -> np.ndarray:
    """Hip and knee flexion (degrees, :data:`FLEXION_JOINTS` order) from segment quaternions (..., 23, 4).

    MVN's ``jointAngle`` is the ZXY decomposition (ISB) of the child
    segment's orientation relative to its parent, in joint axes whose Z is
    the segments' lateral axis (MVN segment -Y).  The Z angle of
    ``R = R_parent^T R_child`` is ``atan2(-x_p . z_c, z_p . z_c)`` with
    ``x_p, z_p`` the parent's and ``z_c`` the child's axes (columns of the
    rotation matrices); MVN reports hip flexion as that angle and knee
    flexion as its negative (flexion positive for both).  On a real MVN
    Studio 4.2.4 export this reproduces the file's hip and knee flexion
    within 1e-4 deg (``tests/test_stream_protocol.py``).
    """
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=np.float64)[..., _FLEX_SEGS, :], -1, 0)
    axis_x = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)
    axis_z = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    child_z = axis_z[..., _FLEX_CHILD, :]
    num = (axis_x[..., _FLEX_PARENT, :] * child_z).sum(axis=-1)
    den = (axis_z[..., _FLEX_PARENT, :] * child_z).sum(axis=-1)
    return _FLEX_SIGN * np.degrees(np.arctan2(-num, den))


def _joint_rows(parent: np.ndarray, child: np.ndarray, base: int) -> np.ndarray:
    code = point_segment(parent, base) * 256 + point_segment(child, base)
    at = np.clip(np.searchsorted(_PAIR_CODES, code), 0, _PAIR_CODES.size - 1)
    return np.where(_PAIR_CODES[at] == code, _PAIR_INDEX[at], -1)


@lru_cache(maxsize=8)
def _rows_of(pairs: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Joint rows of a datagram's (parent, child) point IDs (uint32 pairs as bytes) and the items that are body
    joints.  A stream sends the same pairs every frame, so this runs once per stream, not per frame."""
    ids = np.frombuffer(pairs, dtype=np.uint32).reshape(-1, 2).astype(np.int64)
    rows = _joint_rows(ids[:, 0], ids[:, 1], 256)
    if np.count_nonzero(rows >= 0) < ids.shape[0] // 2:
        alt = _joint_rows(ids[:, 0], ids[:, 1], 100)
        if np.count_nonzero(alt >= 0) > np.count_nonzero(rows >= 0):
            rows = alt
    ok = rows >= 0
    rows = rows[ok]
    rows.setflags(write=False)
    ok.setflags(write=False)
    return rows, ok


def joint_angle_array(items: Items | None) -> np.ndarray:
    """Type 20 items to joint angles (22, 3) in :data:`JOINTS` order (degrees); NaN where absent."""
    out = np.full((N_JOINTS, 3), np.nan, dtype=np.float32)
    if items is None or items.ids.shape[0] == 0:
        return out
    rows, ok = _rows_of(np.ascontiguousarray(items.ids, dtype=np.uint32).tobytes())
    out[rows] = items.values[ok]
    return out


def joint_point_ids(points: dict[str, dict[str, np.ndarray]] | None = None) -> np.ndarray:
    """(parent, child) point IDs of the 22 joints, shape (22, 2).

    The local point index is the joint's point in its segment's point list
    (``points``, as :attr:`gaitcli.recording.RecordingMeta.points`), 0 when the
    body model does not list it.
    """
    points = points or {}
    ids = np.empty((N_JOINTS, 2), dtype=np.int64)
    for i, (label, segs) in enumerate(JOINTS.items()):
        for j, seg in enumerate(segs):
            local = list(points.get(seg, {}))
            ids[i, j] = 256 * (SEGMENTS.index(seg) + 1) + (local.index(label) if label in local else 0)
    return ids
