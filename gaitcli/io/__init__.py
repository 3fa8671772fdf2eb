"""Readers and writers: file formats in, :class:`~gaitcli.recording.Recording` out."""

from __future__ import annotations

from pathlib import Path

from gaitcli.recording import Recording


def read_recording(path: str | Path) -> Recording:
    """Read any supported recording (``.mvnx``, ``.mvnx.gz``, ``.c3d``)."""
    if str(path).lower().endswith(".c3d"):
        from gaitcli.io.c3d import read_c3d

        return read_c3d(path)
    from gaitcli.io.mvnx import read_mvnx

    return read_mvnx(path)
