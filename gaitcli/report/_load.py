"""Read the JSON lines of ``gait score`` from files or standard input, checking every field.

Each non-blank line must be one JSON object with the keys written by
:meth:`gaitcli.scoring.SubjectScore.to_json` plus ``model_sha256`` and
``version`` (:func:`gaitcli.assess.scores_to_rows`).  A bad line raises a
:class:`~gaitcli.errors.GaitDataError` naming the file, the line number and
what was expected.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Callable, Iterable, TextIO

from gaitcli.dataset import is_recording
from gaitcli.errors import GaitDataError, GaitUsageError

#: Name used for standard input in error messages.
STDIN = "<stdin>"


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _is_positive(v) -> bool:
    return _is_number(v) and v > 0


def _is_ci(v) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v) and v[0] <= v[1]


def _is_str_list(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _is_baselines(v) -> bool:
    return isinstance(v, dict) and bool(v) and all(isinstance(k, str) and _is_number(x) for k, x in v.items())


#: Required keys and (check, what is expected) for each.
FIELDS: dict[str, tuple[Callable[[object], bool], str]] = {
    "subject": (lambda v: isinstance(v, str) and bool(v), "a non-empty string"),
    "side": (lambda v: v in ("left", "right"), '"left" or "right"'),
    "group": (lambda v: isinstance(v, str), 'a string ("" without sessions)'),
    "n_cycles": (_is_count, "a whole number >= 0"),
    "n_samples": (_is_count, "a whole number >= 0"),
    "apd": (_is_positive, "a positive number"),
    "apd_ci": (_is_ci, "[low, high], two numbers with low <= high"),
    "apd_phase": (lambda v: isinstance(v, list) and bool(v) and all(_is_positive(x) for x in v),
                  "a list of positive numbers, one per phase"),
    "phases": (lambda v: isinstance(v, list) and bool(v) and all(_is_count(x) and x >= 1 for x in v),
               "a list of phase numbers 1..K"),
    "z": (lambda v: v is None or _is_number(v), "a number or null"),
    "label": (lambda v: v in ("normal", "abnormal"), '"normal" or "abnormal"'),
    "threshold": (_is_positive, "a positive number"),
    "baselines": (_is_baselines, 'an object of numbers, e.g. {"linear": 0.1, "rbf": 0.2}'),
    "files": (lambda v: _is_str_list(v) and bool(v), "a non-empty list of file paths"),
    "model_sha256": (lambda v: isinstance(v, str) and len(v) == 64, "the model's SHA-256 (64 hex digits)"),
    "version": (lambda v: isinstance(v, str), "the gaitcli version string"),
}


def parse_score_line(text: str, *, file: str, line: int) -> dict:
    """One JSON line of ``gait score`` as a checked dict.

    Raises
    ------
    GaitDataError
        Not JSON, not an object, a missing key or a value of the wrong kind.
    """
    where = f"line {line}"
    try:
        row = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GaitDataError(
            f"not valid JSON ({exc.msg} at column {exc.colno}); expected one JSON object per line "
            "as written by gait score --format json", file=file, where=where,
        ) from None
    if not isinstance(row, dict):
        raise GaitDataError(f"a JSON {type(row).__name__}; expected an object with the keys of gait score",
                            file=file, where=where)
    for key, (ok, expected) in FIELDS.items():
        if key not in row:
            raise GaitDataError(f"no key {key!r}; expected the score of gait score --format json",
                                file=file, where=where)
        if not ok(row[key]):
            raise GaitDataError(f"{key} is {json.dumps(row[key])[:60]}; expected {expected}", file=file, where=where)
    if len(row["apd_phase"]) != len(row["phases"]):
        raise GaitDataError(
            f"{len(row['apd_phase'])} apd_phase values for {len(row['phases'])} phases; expected one per phase",
            file=file, where=where,
        )
    return row


def _read_stream(stream: TextIO, file: str) -> list[dict]:
    rows = []
    for number, text in enumerate(stream, start=1):
        if text.strip():
            rows.append(parse_score_line(text, file=file, line=number))
    return rows


def load_score_rows(sources: Iterable[str | Path], *, stdin: TextIO | None = None) -> list[dict]:
    """Read score rows from JSON-lines files and/or ``"-"`` (standard input), in order.

    Parameters
    ----------
    sources : iterable of str or Path
        Files written by ``gait score --format json``; ``"-"`` reads ``stdin``.
    stdin : text stream, optional
        Used for ``"-"`` (default :data:`sys.stdin`).

    Returns
    -------
    list of dict
        One checked dict per non-blank line.

    Raises
    ------
    GaitUsageError
        No source, a missing file, or a recording given instead of scores.
    GaitDataError
        A line that is not a score (names the file and line), or no score at all.
    """
    rows: list[dict] = []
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
