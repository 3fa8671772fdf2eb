"""Writer of MVN-style Excel workbooks and per-sheet CSV sets, for tests and benchmarks.

It writes what :mod:`gaitcli.io.mvn_excel` reads, laid out as MVN Analyze's
"Export > Excel" (names: :mod:`gaitcli.io.mvn_sheets`): ``General
Information`` (label/value rows), then data sheets whose first row is the
header (``Frame``, then one column per segment or joint and axis) and one row
per frame.  The workbook is a minimal Office Open XML package written
directly with :mod:`zipfile` (headers as inline strings, numbers with
``repr``, so every float is read back exactly); same arrays, same bytes.
:func:`mvn_sheets_of` turns a :class:`~gaitcli.recording.Recording` read from
MVNX (all 23 segments and 22 joints) into the sheets, so a simulated trial can
be written both ways.
"""

from __future__ import annotations

import csv
import zipfile
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from gaitcli.io import mvn_sheets as names
from gaitcli.io.atomic import atomic_path
from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.recording import Recording

#: A data sheet: (column names after ``Frame``, values (n, columns)).
Sheet = tuple[Sequence[str], np.ndarray]

_DATE = (2024, 1, 1, 0, 0, 0)
_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="xml" ContentType="application/xml"/>'
    '<Override PartName="/xl/workbook.xml" '
    'ContentType="application/vnd.openxmlformats-officedocument.spreadsheetml.sheet.main+xml"/>{sheets}</Types>'
)
_SHEET_TYPE = "application/vnd.openxmlformats-officedocument.spreadsheetml.worksheet+xml"
_ROOT_RELS = (
    '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Id="rId1" Type="http://schemas.openxmlformats.org/officeDocument/2006/relationships/'
    'officeDocument" Target="xl/workbook.xml"/></Relationships>'
)
_SHEET_REL = ('<Relationship Id="rId{i}" Type="http://schemas.openxmlformats.org/officeDocument/2006/'
              'relationships/worksheet" Target="worksheets/sheet{i}.xml"/>')
_MAIN = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"


def mvn_sheets_of(rec: Recording, sheets: Iterable[str] = (names.ANGLES, names.POSITION, names.ORIENTATION)
                  ) -> dict[str, Sheet]:
    """The data sheets of a recording with every MVNX segment and joint, MVN-named.

    Raises
    ------
    ValueError
        When the recording lacks a segment or joint the sheets need.
    """
    out: dict[str, Sheet] = {}
    for sheet in sheets:
        if sheet == names.ANGLES:
            missing = [j for j in JOINTS if j not in rec.meta.joints]
            if missing or rec.joint_angles is None:
                raise ValueError(f"the recording lacks joints {missing}")
            cols = [c for j in JOINTS for c in names.joint_columns(j)]
            order = [rec.meta.joints.index(j) for j in JOINTS]
            out[sheet] = (cols, rec.joint_angles[:, order, :].reshape(rec.n_frames, -1))
        else:
            source, axes = ((rec.positions, names.POSITION_AXES) if sheet == names.POSITION
                            else (rec.orientations, names.QUATERNION_AXES))
            missing = [s for s in SEGMENTS if s not in source]
            if missing:
                raise ValueError(f"the recording lacks segments {missing}")
            cols = [c for s in SEGMENTS for c in names.segment_columns(s, axes)]
            out[sheet] = (cols, np.concatenate([source[s] for s in SEGMENTS], axis=1))
    return out


def info_rows(frame_rate_hz: float, *, version: str = "2022.0.0", label: str = "") -> list[tuple[str, object]]:
    """The label/value rows of ``General Information`` (the frame rate among them)."""
    return [(names.MVN_VERSION, version), ("Original Filename", label), ("Suit Label", "gaitcli"),
            ("Recording Date", "2024-01-01 00:00:00"), (names.FRAME_RATE, frame_rate_hz),
            ("Processing Quality", "HD")]


def write_workbook(path: str | Path, frames: np.ndarray, sheets: Mapping[str, Sheet],
                   info: Sequence[tuple[str, object]] | None) -> Path:
    """Write an ``.xlsx``: ``General Information`` (unless ``info`` is None), then ``sheets`` in order."""
    path = Path(path)
    parts: list[tuple[str, Iterable[str]]] = []
    if info is not None:
        parts.append((names.INFO, _rows_xml([[label, value] for label, value in info])))
    for name, (cols, values) in sheets.items():
        parts.append((name, _data_xml(frames, cols, values)))
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        overrides = "".join(f'<Override PartName="/xl/worksheets/sheet{i}.xml" ContentType="{_SHEET_TYPE}"/>'
                            for i in range(1, len(parts) + 1))
        _put(zf, "[Content_Types].xml", _CONTENT_TYPES.format(sheets=overrides))
        _put(zf, "_rels/.rels", _ROOT_RELS)
        sheet_list = "".join(f'<sheet name="{_esc(name)}" sheetId="{i}" r:id="rId{i}"/>'
                             for i, (name, _) in enumerate(parts, start=1))
        _put(zf, "xl/workbook.xml", '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
             f'<workbook xmlns="{_MAIN}" xmlns:r="http://schemas.openxmlformats.org/officeDocument/2006/'
             f'relationships"><sheets>{sheet_list}</sheets></workbook>')
        rels = "".join(_SHEET_REL.format(i=i) for i in range(1, len(parts) + 1))
        _put(zf, "xl/_rels/workbook.xml.rels", '<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n'
             f'<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">{rels}'
             "</Relationships>")
        for i, (_, rows) in enumerate(parts, start=1):
            info_ = zipfile.ZipInfo(f"xl/worksheets/sheet{i}.xml", _DATE)
            info_.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info_, "w", force_zip64=True) as fh:
                fh.write(f'<?xml version="1.0" encoding="UTF-8" standalone="yes"?>\n<worksheet xmlns="{_MAIN}">'
                         "<sheetData>".encode())
                for text in rows:
                    fh.write(text.encode())
                fh.write(b"</sheetData></worksheet>")
    return path


def write_csv_set(folder: str | Path, trial: str, frames: np.ndarray, sheets: Mapping[str, Sheet],
                  info: Sequence[tuple[str, object]] | None) -> Path:
    """Write ``<folder>/<trial>_<sheet>.csv`` per sheet (and ``General Information`` unless None); the key file."""
    folder = Path(folder)
    if info is not None:
        with atomic_path(folder / f"{trial}_{names.INFO}.csv") as tmp, open(tmp, "w", newline="") as fh:
            csv.writer(fh).writerows(info)
    for name, (cols, values) in sheets.items():
        with atomic_path(folder / f"{trial}_{name}.csv") as tmp, open(tmp, "w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow([names.FRAME, *cols])
            for frame, row in zip(frames.tolist(), values.tolist()):
                out.writerow([frame, *map(repr, row)])
    return folder / f"{trial}_{names.ANGLES}.csv"


def _put(zf: zipfile.ZipFile, name: str, text: str) -> None:
    info = zipfile.ZipInfo(name, _DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    zf.writestr(info, text)


def _col(i: int) -> str:
    """0 -> A, 25 -> Z, 26 -> AA."""
    out = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        out = chr(65 + r) + out
    return out


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _cell(ref: str, value) -> str:
    if isinstance(value, str):
        return f'<c r="{ref}" t="inlineStr"><is><t>{_esc(value)}</t></is></c>'
    return f'<c r="{ref}"><v>{value!r}</v></c>'


def _rows_xml(rows: Sequence[Sequence]) -> Iterable[str]:
    for r, row in enumerate(rows, start=1):
        cells = "".join(_cell(f"{_col(c)}{r}", v) for c, v in enumerate(row))
        yield f'<row r="{r}">{cells}</row>'


def _data_xml(frames: np.ndarray, cols: Sequence[str], values: np.ndarray) -> Iterable[str]:
    yield from _rows_xml([[names.FRAME, *cols]])
    letters = [_col(c) for c in range(len(cols) + 1)]
    for r, (frame, row) in enumerate(zip(frames.tolist(), values.tolist()), start=2):
        cells = "".join(f'<c r="{c}{r}"><v>{v!r}</v></c>' for c, v in zip(letters, (frame, *row)))
        yield f'<row r="{r}">{cells}</row>'
