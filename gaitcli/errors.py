"""User-facing errors: each names the file, the place in it and what was expected.

The CLI maps :class:`GaitDataError` to exit code 1 and :class:`GaitUsageError`
to exit code 2, printing ``gait: error: <file>: <where>: <what>`` on one line.
"""

from __future__ import annotations


class GaitError(Exception):
    """Base class of every error meant for the user (never a traceback).

    Parameters
    ----------
    message : str
        What was wrong and what was expected.
    file : str, optional
        The file (or model, or manifest) the problem is in.
    where : str, optional
        The frame, field, row or element, e.g. ``"frame 12: jointAngle"``.
    """

    exit_code = 1

    def __init__(self, message: str, *, file: str | None = None, where: str | None = None):
        self.message = message
        self.file = file
        self.where = where
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message as ``<file>: <where>: <what>`` on a single line."""
        parts = [p for p in (self.file, self.where, self.message) if p]
        return ": ".join(" ".join(str(p).split()) for p in parts)


class GaitDataError(GaitError):
    """The input data (a recording, manifest or model file) is unusable; exit 1."""

    exit_code = 1


class GaitUsageError(GaitError):
    """The command line asks for something impossible; exit 2."""

    exit_code = 2
