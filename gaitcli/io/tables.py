"""Tabular output for every command: format from the extension, CSV on stdout by default."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

from gaitcli.errors import GaitUsageError
from gaitcli.io.atomic import atomic_path

if TYPE_CHECKING:
    import pandas as pd

TABLE_FORMATS = {".csv": "csv", ".jsonl": "jsonl", ".ndjson": "jsonl", ".parquet": "parquet"}


def table_format(out: str | None) -> str:
    """The output format for ``-o OUT`` (``None`` or ``-`` means CSV on stdout).

    Raises
    ------
    GaitUsageError
        For an unknown extension, or parquet without pyarrow.
    """
    if out is None or out == "-":
        return "csv"
    suffix = Path(out).suffix.lower()
    fmt = TABLE_FORMATS.get(suffix)
    if fmt is None:
        raise GaitUsageError(
            f"unknown output extension {suffix or '(none)'!r}; expected one of "
            + ", ".join(sorted(TABLE_FORMATS)),
            file=out,
        )
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise GaitUsageError(
                "writing .parquet needs pyarrow (pip install gaitcli[parquet]); use .csv or .jsonl",
                file=out,
            ) from None
    return fmt


def write_text(text: str | Iterable[str], out: str | None) -> None:
    """Write ``text`` (a string, or pieces written as they come) to ``out`` (atomically) or to stdout.

    ``out`` None or ``-`` means stdout.  With pieces, a file output is only
    renamed into place after the last one, so an interrupted run leaves none.
    """
    pieces = (text,) if isinstance(text, str) else text
    if out is None or out == "-":
        for piece in pieces:
            sys.stdout.write(piece)
        sys.stdout.flush()
        return
    with atomic_path(out) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        for piece in pieces:
            fh.write(piece)


def json_lines(rows) -> str:
    """One JSON object per line (strict JSON: a NaN or infinity is an error, not ``NaN``)."""
    import json

    return "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows)


def write_table(df: "pd.DataFrame", out: str | None) -> None:
    """Write ``df`` to ``out`` (atomically) or as CSV to stdout when ``out`` is None or ``-``.

    Missing values are blank in CSV and ``null`` in JSON lines.
    """
    fmt = table_format(out)
    if fmt == "csv":
        write_text(df.to_csv(index=False, lineterminator="\n"), out)
        return
    with atomic_path(out) as tmp:
        if fmt == "jsonl":
            df.to_json(tmp, orient="records", lines=True, double_precision=10)
        else:
            df.to_parquet(tmp, index=False)
