"""The ``--record`` file: the session's final frames as an MVNX that ``gait score`` reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitcli.io.mvnx_writer import SEGMENTS, MvnxFrames, MvnxHeader, write_mvnx
from gaitcli.stream._buffer import FILLED_ANGLES, FILLED_FLEXION, FILLED_POSE, FLEXION_FROM_POSE, FRAME_DTYPE


def write_record(spool: str | Path, out: str | Path, *, rate_hz: float, subject: str,
                 points: dict | None = None, note: str = "") -> int:
    """Write the spooled frames (:data:`FRAME_DTYPE` records) as MVNX version 4, atomically.

    The frames are read through a memory map and written in chunks, so memory
    stays flat for a long session.  Frame ``index`` attributes keep the
    stream's gaps; the ``<comment>`` says how many frames were interpolated.

    Returns
    -------
    int
        Frames written (0 writes nothing).
    """
    size = Path(spool).stat().st_size
    n = size // FRAME_DTYPE.itemsize
    if n == 0:
        return 0
    frames = np.memmap(spool, dtype=FRAME_DTYPE, mode="r", shape=(n,))
    filled = frames["filled"]
    comment = (f"Recorded by gait live from the MVN network stream: {n} frames, "
               f"{int(np.count_nonzero(filled & FILLED_ANGLES))} without received joint angles (interpolated; "
               f"hip and knee flexion from the segment pose in {int(np.count_nonzero(filled & FLEXION_FROM_POSE))}, "
               f"interpolated in {int(np.count_nonzero(filled & FILLED_FLEXION))}) and "
               f"{int(np.count_nonzero(filled & FILLED_POSE))} with interpolated segment pose (lost in the stream). "
               f"{note}").strip()
    body = {s: dict((points or {}).get(s, {})) for s in SEGMENTS}
    header = MvnxHeader(subject_label=subject, frame_rate_hz=rate_hz, points=body, comment=comment,
                        app_build="gaitcli live")
    data = MvnxFrames(
        orientation=frames["quat"], position=frames["pos"], joint_angle=frames["angles"],
        center_of_mass=np.broadcast_to(np.zeros(3), (n, 3)), foot_contacts=None,
        tpose_orientation=np.asarray(frames["quat"][0], dtype=float),
        tpose_position=np.asarray(frames["pos"][0], dtype=float),
        index=frames["index"],
    )
    write_mvnx(out, header, data)
    return int(n)
