"""Readers and writers: file formats in, :class:`~gaitcli.recording.Recording` out."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from gaitcli.recording import Recording

#: Name endings read by the C3D reader (the rest go to the MVNX reader).
C3D_SUFFIXES = (".c3d", ".c3d.gz")


def read_recording(path: str | Path, *, vertical: str = "auto", channels: Iterable[str] | None = None) -> Recording:
    """Read any supported recording (``.mvnx``, ``.mvnx.gz``, ``.c3d``, ``.c3d.gz``, MVN Analyze ``.xlsx`` and
    ``*_Joint Angles ZXY.csv`` sets).

    Parameters
    ----------
    path : str or Path
    vertical : {"auto", "x", "y", "z", "-x", "-y", "-z"}, default="auto"
        The lab's vertical axis of a C3D file (:func:`gaitcli.io.c3d.read_c3d`);
        MVNX is Z up by definition and ignores it.
    channels : iterable of str or None, default None
        The MVNX channels to read (:func:`gaitcli.io.mvnx.read_mvnx`; None: all
        four); C3D ignores it; an MVN Excel export reads its position and
        quaternion sheets only when ``position`` or ``orientation`` is asked for.

    MVNX and Excel keep the angles of the hip and knee joints only (:data:`gaitcli.io.mvnx.LEG_JOINTS`).
    """
    if str(path).lower().endswith(C3D_SUFFIXES):
        from gaitcli.io.c3d import read_c3d

        return read_c3d(path, vertical=vertical)
    from gaitcli.io.mvn_excel import is_mvn_export, read_mvn_excel

    if is_mvn_export(path):
        wanted = set(channels) if channels is not None else {"position"}
        return read_mvn_excel(path, positions=bool(wanted & {"position", "orientation"}))
    from gaitcli.io.mvnx import DEFAULT_CHANNELS, LEG_JOINTS, read_mvnx

    return read_mvnx(path, channels=DEFAULT_CHANNELS if channels is None else channels, joints=LEG_JOINTS)
