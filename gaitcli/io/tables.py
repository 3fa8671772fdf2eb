"""Tabular output for every command: format from the extension, CSV on stdout by default.

CSV cells are spreadsheet-safe (:func:`spreadsheet_safe`): a text cell that
starts with ``= + - @``, a tab or a carriage return, which a spreadsheet would
run as a formula (``=HYPERLINK(...)``), is written with a leading ``'``.
Numbers are never changed; JSON lines and parquet keep the text as it is.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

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


#: First characters that make a spreadsheet read a cell as a formula.
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def spreadsheet_safe_text(value: str) -> str:
    """``value`` with a leading ``'`` when it starts like a formula (see :data:`FORMULA_STARTS`)."""
    return "'" + value if value.startswith(FORMULA_STARTS) else value


def spreadsheet_safe(df: "pd.DataFrame") -> "pd.DataFrame":
    """A copy of ``df`` whose text cells are :func:`spreadsheet_safe_text` (numbers and missing values unchanged)."""
    out = df.copy()
    for name in out.columns:
        column = out[name]
        if column.dtype == object or str(column.dtype) in ("string", "str"):
            out[name] = column.map(lambda v: spreadsheet_safe_text(v) if isinstance(v, str) else v)
    return out


def csv_text(df: "pd.DataFrame", header: bool = True) -> str:
    """``df`` as spreadsheet-safe CSV (``\\n`` line ends, missing values blank)."""
    return spreadsheet_safe(df).to_csv(index=False, header=header, lineterminator="\n")


def csv_fields(values: Sequence[str]) -> str:
    """One CSV line prefix for text fields, quoted as pandas and :mod:`csv` quote (minimal), spreadsheet-safe."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([spreadsheet_safe_text(v) for v in values])
    return buffer.getvalue()[:-1]


def number_cells(values: np.ndarray) -> list[str]:
    """Numbers as pandas' ``to_csv`` writes them: shortest round-trip floats, blank for NaN or a missing value.

    ``values`` is a float or integer array, or a boolean/integer array with
    ``None`` for missing (object dtype).
    """
    values = np.asarray(values)
    if values.dtype == object:  # nullable integers: None for missing
        return ["" if v is None else str(int(v)) for v in values]
    if values.dtype.kind == "f":  # Python's repr is numpy's shortest round-trip str, at twice the speed
        cells = list(map(repr, values.astype(np.float64).tolist()))
        for i in np.flatnonzero(np.isnan(values)).tolist():
            cells[i] = ""
        return cells
    return list(map(str, values.tolist()))


def csv_block(prefix: str, columns: Sequence[Sequence[str]]) -> str:
    """Rows of ``prefix`` followed by the given cell columns, each row ending in ``\\n``."""
    if not columns or not len(columns[0]):
        return ""
    start = prefix + "," if prefix else ""
    return start + ("\n" + start).join(map(",".join, zip(*columns))) + "\n"


def write_table(df: "pd.DataFrame", out: str | None) -> None:
    """Write ``df`` to ``out`` (atomically) or as CSV to stdout when ``out`` is None or ``-``.

    Missing values are blank in CSV and ``null`` in JSON lines; CSV text cells
    are spreadsheet-safe (:func:`spreadsheet_safe`).
    """
    fmt = table_format(out)
    if fmt == "csv":
        write_text(csv_text(df), out)
        return
    with atomic_path(out) as tmp:
        if fmt == "jsonl":
            df.to_json(tmp, orient="records", lines=True, double_precision=10)
        else:
            df.to_parquet(tmp, index=False)
