"""Read the JSON lines of ``gait score`` from files or standard input, checking every field.

Each non-blank line must be one JSON object written by
:meth:`gaitcli.scoring.SubjectScore.to_json` (the one score schema,
:data:`gaitcli.scoring.FIELDS`).  A bad line raises a
:class:`~gaitcli.errors.GaitDataError` naming the file, the line number and
what was expected.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Iterable, TextIO

from gaitcli.dataset import is_recording
from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.scoring import NotAssessable, SubjectScore, score_from_json

#: Name used for standard input in error messages.
STDIN = "<stdin>"


def parse_score_line(text: str, *, file: str, line: int) -> SubjectScore | NotAssessable:
    """One JSON line of ``gait score`` as a checked :class:`~gaitcli.scoring.SubjectScore` (or
    :class:`~gaitcli.scoring.NotAssessable`).

    Raises
    ------
    GaitDataError
        Not JSON, not an object, a missing key, a value of the wrong kind, or
        values that contradict each other.
    """
    try:
        row = json.loads(text)
    except (json.JSONDecodeError, RecursionError, ValueError) as exc:  # ValueError: a number of > 4300 digits
        msg = (f"{exc.msg} at column {exc.colno}" if isinstance(exc, json.JSONDecodeError)
               else "nested too deeply" if isinstance(exc, RecursionError) else "a number with too many digits")
        raise GaitDataError(
            f"not valid JSON ({msg}); expected one JSON object per line as written by gait score --format json",
            file=file, where=f"line {line}",
        ) from None
    return score_from_json(row, file=file, line=line)


def _read_stream(stream: TextIO, file: str) -> list[SubjectScore | NotAssessable]:
    rows = []
    for number, text in enumerate(stream, start=1):
        if text.strip():
            rows.append(parse_score_line(text, file=file, line=number))
    return rows


def load_score_rows(sources: Iterable[str | Path], *, stdin: TextIO | None = None) -> list[SubjectScore | NotAssessable]:
    """Read score rows from JSON-lines files and/or ``"-"`` (standard input), in order.

    Parameters
    ----------
    sources : iterable of str or Path
        Files written by ``gait score --format json``; ``"-"`` reads ``stdin``.
    stdin : text stream, optional
        Used for ``"-"`` (default :data:`sys.stdin`).

    Returns
    -------
    list of SubjectScore
        One checked score per non-blank line.

    Raises
    ------
    GaitUsageError
        No source, a missing file, or a recording given instead of scores.
    GaitDataError
        A line that is not a score (names the file and line), or no score at all.
    """
    rows: list[SubjectScore | NotAssessable] = []
    sources = list(sources)
    if not sources:
        raise GaitUsageError("no score files given; pass files from gait score --format json or - for stdin")
    for source in sources:
        if str(source) == "-":
            rows.extend(_read_stream(stdin if stdin is not None else sys.stdin, STDIN))
            continue
        path = Path(source)
        if is_recording(path):
            raise GaitUsageError(
                "is a recording, not scores; run gait score MODEL FILES --format json first "
                "and pass its output (or - to read it from a pipe)", file=str(path),
            )
        try:
            with open(path, encoding="utf-8") as fh:
                rows.extend(_read_stream(fh, str(path)))
        except FileNotFoundError:
            raise GaitUsageError("no such file", file=str(path)) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise GaitDataError(f"cannot read score file: {exc}", file=str(path)) from None
    if not rows:
        raise GaitDataError("no scores found; expected JSON lines from gait score --format json",
                            file=", ".join(map(str, sources)))
    return rows
