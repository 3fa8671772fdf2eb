"""Reader for MVN Analyze "Export > Excel" workbooks (``.xlsx``) and the per-sheet CSV files saved from them.

Names of sheets and columns: :mod:`gaitcli.io.mvn_sheets`.  A trial is either
one workbook or a set of CSV files ``<trial>_<sheet>.csv`` in one folder,
named by its ``<trial>_Joint Angles ZXY.csv`` (:func:`gaitcli.dataset.csv_set_key`).  Only the
sheets and columns needed are read: the frame rate from ``General
Information``, the hip and knee triples from ``Joint Angles ZXY`` and, where
the export has them, the leg segments' positions and quaternions.

Workbooks are read with python-calamine (Rust), two sheets at a time, each after
:mod:`gaitcli.io.xlsx_guard` has checked the archive and measured the grid
each sheet spans (calamine allocates that grid densely); CSV files with
pandas' C parser, only the wanted columns.  MVN Excel exports have no foot
contacts and no body model: events come from a kinematic detector, and the
thigh and shank lengths are estimated from the segment positions (the median
hip-knee and knee-ankle offsets in the parent segment's frame, stored as the
knee and ankle points of ``meta.points``).  Without ``Segment Position``
(an angles-only export) the angle-based detectors are used and the
recording's notes say so.

Every problem is a one-line :class:`~gaitcli.errors.GaitDataError` naming the
file, the sheet and the column (and the row of a bad value).
"""

from __future__ import annotations

import csv
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterable

import numpy as np

from gaitcli.dataset import CSV_KEY_SUFFIX, check_input_file
from gaitcli.errors import GaitDataError
from gaitcli.io import mvn_sheets as names
from gaitcli.io.mvnx import FRAME_RATE_RANGE, LEG_JOINTS, MAX_INDEX
from gaitcli.io.xlsx_guard import MAX_CELLS, MAX_ROWS, open_workbook_zip, scan_sheet, sheet_parts
from gaitcli.recording import LEG_SEGMENTS, Recording, RecordingMeta

#: Largest per-sheet CSV file, bytes, and largest ``General Information`` file or sheet grid.
MAX_CSV_BYTES = 2 << 30
MAX_INFO_BYTES = 1 << 20
_INFO_CELLS = 10_000
#: Rows converted at a time from a workbook sheet.
_BLOCK_ROWS = 4096
#: Sheets read at once: calamine's parse, zlib and pandas' C parser release the GIL (two cores: about 1.6 x).
_READERS = 2

#: What an absent optional sheet means for the analysis (note text).
ABSENT_MEANS = {
    names.POSITION: ("segment positions were not exported: events come from the angle-based detectors "
                     "(shank angular velocity, or Zeni's rule on the two-link foot when there are under 3 strides), "
                     "and the foot-position detectors (--events velocity, highpass, zeni) are not available; thigh "
                     "and shank lengths are the defaults"),
    names.ORIENTATION: "segment orientations were not exported: no walking direction, so the foot-position "
                       "detectors (--events velocity, highpass, zeni) are not available",
}


def is_mvn_export(path: str | Path) -> bool:
    """True for ``*.xlsx`` and ``*_Joint Angles ZXY.csv`` (case-insensitive)."""
    name = Path(path).name.lower()
    return name.endswith(".xlsx") or name.endswith(CSV_KEY_SUFFIX)


def read_mvn_excel(
    path: str | Path,
    *,
    segments: Iterable[str] = LEG_SEGMENTS,
    joints: Iterable[str] | None = LEG_JOINTS,
    positions: bool = True,
) -> Recording:
    """Read an MVN Analyze Excel export (``.xlsx``) or CSV set into a :class:`Recording`.

    Parameters
    ----------
    path : str or Path
        The workbook, or the set's ``<trial>_Joint Angles ZXY.csv``.
    segments : iterable of str, default :data:`gaitcli.recording.LEG_SEGMENTS`
        MVNX labels of the segments whose position and orientation are read
        (when the export has those sheets).
    joints : iterable of str or None, default :data:`gaitcli.io.mvnx.LEG_JOINTS`
        MVNX labels of the joints whose ``Joint Angles ZXY`` triples are read
        (None: all 22).
    positions : bool, default True
        False reads neither ``Segment Position`` nor the quaternions (``gait ingest``).

    Raises
    ------
    GaitDataError
        One line naming the file, sheet and column: a missing sheet or column,
        a value that is not a number, frames that are not increasing integers
        or differ between sheets, a frame rate out of range, or a workbook the
        guard refuses (:mod:`gaitcli.io.xlsx_guard`).
    """
    path_s = str(path)
    joints = tuple(names.JOINT_NAMES) if joints is None else tuple(joints)
    segments = tuple(segments)
    source = _CsvSet(Path(path)) if path_s.lower().endswith(".csv") else _Workbook(path_s)
    try:
        return _read(source, path_s, segments, joints, positions)
    finally:
        source.close()


def _read(source, path: str, segments: tuple[str, ...], joints: tuple[str, ...], want_positions: bool) -> Recording:
    rate, version = _info(source.info_rows(), source.where(names.INFO), path)
    wanted = {names.ANGLES: [c for j in joints for c in names.joint_columns(j)]}
    notes = ["no foot contacts in MVN Excel exports: events come from a kinematic detector"]
    found = source.sheets()
    optional = ((names.POSITION, names.POSITION_AXES), (names.ORIENTATION, names.QUATERNION_AXES))
    for sheet, axes in optional if want_positions else ():
        if sheet in found:
            wanted[sheet] = [c for s in segments for c in names.segment_columns(s, axes)]
        else:
            notes.append(f"no {source.where(sheet)}: {ABSENT_MEANS[sheet]}")
    tables = _tables(source, wanted)
    frames, values = tables[names.ANGLES]
    joint_angles = values.reshape(values.shape[0], len(joints), 3)
    pos: dict[str, np.ndarray] = {}
    ori: dict[str, np.ndarray] = {}
    for (sheet, axes), out in zip(optional, (pos, ori)):
        if sheet in tables:
            sheet_frames, vals = tables[sheet]
            _same_frames(frames, sheet_frames, path, source.where(sheet))
            out.update((s, vals[:, i * len(axes):(i + 1) * len(axes)]) for i, s in enumerate(segments))
    points = _leg_points(pos, ori)
    if points:
        notes.append("thigh and shank lengths estimated from the segment positions (an Excel export has no body "
                     "model)")
    meta = RecordingMeta(
        source_format=source.format, version=version, frame_rate_hz=rate, segments=tuple(pos or ori),
        joints=joints, contact_labels=None, points=points, app_version=version, notes=tuple(notes),
        joint_outputs=tuple(f'{names.ANGLES} "{names.JOINT_NAMES[j]}"' for j in joints),
    )
    return Recording(path=path, meta=meta, frame_index=frames, time_s=frames / rate, joint_angles=joint_angles,
                     positions=pos, orientations=ori, contacts=None)


def _tables(source, wanted: dict[str, list[str]]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``source.table`` of every wanted sheet, :data:`_READERS` at a time; the first failing sheet in order raises.

    The largest sheets start first (longest-processing-time order: the readers finish closer together).
    """
    with ThreadPoolExecutor(max_workers=min(_READERS, len(wanted))) as pool:
        started = {sheet: pool.submit(source.table, sheet, wanted[sheet])
                   for sheet in sorted(wanted, key=source.size, reverse=True)}
        jobs = {sheet: started[sheet] for sheet in wanted}
        try:
            return {sheet: job.result() for sheet, job in jobs.items()}
        finally:
            for job in jobs.values():
                job.cancel()


def _info(rows: list[list], where: str, path: str) -> tuple[float, str]:
    """(frame rate, MVN version) from the label/value rows of ``General Information``."""
    found = {}
    for row in rows:
        if len(row) >= 2 and isinstance(row[0], str):
            found.setdefault(row[0].strip().rstrip(":").strip().lower(), row[1])
    raw = found.get(names.FRAME_RATE.lower())
    if raw is None:
        raise GaitDataError(f'no "{names.FRAME_RATE}" row; expected the label in column A and the rate in Hz '
                            "in column B", file=path, where=where)
    rate = _number(raw.strip().removesuffix("Hz").strip() if isinstance(raw, str) else raw)
    lo, hi = FRAME_RATE_RANGE
    if rate is None or not lo <= rate <= hi:
        raise GaitDataError(f'"{names.FRAME_RATE}" is {str(raw)[:20]!r}, expected a sampling rate of {lo:g} to '
                            f"{hi:g} Hz", file=path, where=where)
    version = found.get(names.MVN_VERSION.lower(), "")
    return rate, str(version).strip()[:80]


def _number(value) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    try:
        return float(str(value))
    except ValueError:
        return None


def _same_frames(frames: np.ndarray, other: np.ndarray, path: str, where: str) -> None:
    if frames.shape != other.shape or not np.array_equal(frames, other):
        n = min(frames.size, other.size)
        bad = np.flatnonzero(frames[:n] != other[:n])
        what = (f"row {bad[0] + 2} has frame {other[bad[0]]}, {names.ANGLES} frame {frames[bad[0]]}" if bad.size
                else f"{other.size} frames, {names.ANGLES} {frames.size}")
        raise GaitDataError(f"frames differ from {names.ANGLES} ({what}); expected the sheets of one export",
                            file=path, where=where)


def _frames(values: np.ndarray, path: str, where: str) -> np.ndarray:
    """The ``Frame`` column as increasing int64 (``where``: the sheet, or "" for a CSV file)."""
    where = f'{where}: column "{names.FRAME}"' if where else f'column "{names.FRAME}"'
    bad = ~np.isfinite(values) | (values != np.round(values)) | (np.abs(values) > MAX_INDEX)
    if bad.any():
        i = int(np.argmax(bad))
        shown = "an empty cell" if np.isnan(values[i]) else repr(float(values[i]))
        raise GaitDataError(f"{shown} is not a frame number; expected integers", file=path,
                            where=f"{where}: row {i + 2}")
    frames = values.astype(np.int64)
    step = np.diff(frames)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise GaitDataError(f"frame {frames[i]} after {frames[i - 1]}; expected increasing frame numbers",
                            file=path, where=f"{where}: row {i + 2}")
    if frames.size == 0:
        raise GaitDataError("no data rows under the header; expected one row per frame", file=path, where=where)
    return frames


def _columns(header: list, wanted: list[str], path: str, where: str) -> list[int]:
    """Positions of ``Frame`` and the wanted columns in a header row."""
    labels = [str(h).strip() if h is not None else "" for h in header]
    index: dict[str, int] = {}
    for i, label in enumerate(labels):
        if label in index and label in (names.FRAME, *wanted):
            raise GaitDataError(f'column "{label}" appears twice; expected unique column names', file=path,
                                where=where)
        index.setdefault(label, i)
    out = []
    for name in (names.FRAME, *wanted):
        if name not in index:
            shown = ", ".join(f'"{h}"' for h in labels[:4] if h) + (", ..." if len(labels) > 4 else "")
            raise GaitDataError(f'no column "{name}" (the header has {len(labels)} columns: {shown or "none"}); '
                                "expected the MVN Analyze column names", file=path, where=where)
        out.append(index[name])
    return out


class _Workbook:
    """An ``.xlsx`` export: sheets by name, read with calamine after the guard's checks."""

    format = "mvn-xlsx"

    def __init__(self, path: str):
        check_input_file(path, "workbook")
        self.path = path
        self._zip = open_workbook_zip(path)
        try:
            self._parts = sheet_parts(self._zip, path)
            from python_calamine import CalamineWorkbook

            CalamineWorkbook.from_path(path).close()  # readable at all: one error here, not one per sheet
        except GaitDataError:
            self._zip.close()
            raise
        except Exception as exc:  # calamine's errors (ZipError, XmlError, CalamineError) share no base class
            self._zip.close()
            raise GaitDataError(f"not a readable .xlsx workbook ({_short(exc)})", file=path) from None

    def close(self) -> None:
        self._zip.close()

    def sheets(self) -> tuple[str, ...]:
        return tuple(self._parts)

    def where(self, sheet: str) -> str:
        return f'sheet "{sheet}"'

    def size(self, sheet: str) -> int:
        """The sheet part's declared size, bytes (0 for a sheet the workbook lacks)."""
        return self._zip.getinfo(self._parts[sheet]).file_size if sheet in self._parts else 0

    def _rows(self, sheet: str, max_cells: int):
        if sheet not in self._parts:
            shown = ", ".join(f'"{s}"' for s in list(self._parts)[:6]) + (", ..." if len(self._parts) > 6 else "")
            raise GaitDataError(f"no such sheet (the workbook has {shown or 'none'}); expected an MVN Analyze "
                                "Excel export", file=self.path, where=self.where(sheet))
        extent = scan_sheet(self._zip, self._parts[sheet], self.path, sheet)
        if extent.rows * extent.columns > max_cells:
            raise GaitDataError(f"cells span {extent.rows} rows x {extent.columns} columns; expected at most "
                                f"{max_cells} cells", file=self.path, where=self.where(sheet))
        try:  # a workbook object of its own: sheets are read on several threads (:func:`_tables`)
            from python_calamine import CalamineWorkbook

            book = CalamineWorkbook.from_path(self.path)
            try:
                return book.get_sheet_by_name(sheet).iter_rows()
            finally:
                book.close()
        except Exception as exc:  # calamine's own errors
            raise GaitDataError(f"unreadable sheet ({_short(exc)})", file=self.path, where=self.where(sheet)) from None

    def info_rows(self) -> list[list]:
        return [list(r) for r in self._rows(names.INFO, _INFO_CELLS)]

    def table(self, sheet: str, wanted: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """(frames, values (n, len(wanted))) of a data sheet."""
        where = self.where(sheet)
        rows = self._rows(sheet, MAX_CELLS)
        header = next(rows, None)
        if header is None:
            raise GaitDataError("empty sheet; expected a header row and one row per frame", file=self.path,
                                where=where)
        cols = _columns(list(header), wanted, self.path, where)
        blocks, block = [], []
        for row in rows:
            block.append([row[i] for i in cols])
            if len(block) == _BLOCK_ROWS:
                blocks.append(self._convert(block, sum(len(b) for b in blocks), [names.FRAME, *wanted], where))
                block = []
        if block:
            blocks.append(self._convert(block, sum(len(b) for b in blocks), [names.FRAME, *wanted], where))
        data = np.concatenate(blocks) if blocks else np.empty((0, len(cols)))
        data = _drop_empty_tail(data)
        return _frames(data[:, 0], self.path, where), data[:, 1:]

    def _convert(self, block: list[list], first: int, labels: list[str], where: str) -> np.ndarray:
        """A block of cell values as floats; '' (an empty cell) is NaN; anything but a number is an error."""
        obj = np.array(block, dtype=object)
        kinds = np.frompyfunc(type, 1, 1)(obj)
        empty = obj == ""
        ok = (kinds == float) | (kinds == int) | empty
        if not ok.all():
            r, c = np.argwhere(~ok)[0]
            value = obj[r, c]
            what = "text" if isinstance(value, str) else type(value).__name__
            raise GaitDataError(f"{what} {str(value)[:20]!r}, expected a number", file=self.path,
                                where=f'{where}: column "{labels[c]}": row {first + r + 2}')
        obj[empty] = np.nan
        return obj.astype(float)


def _drop_empty_tail(data: np.ndarray) -> np.ndarray:
    """Without the rows at the end whose cells are all empty (formatting left below the data)."""
    filled = ~np.isnan(data).all(axis=1)
    return data[: int(filled.nonzero()[0][-1]) + 1] if filled.any() else data[:0]


class _CsvSet:
    """A set of per-sheet CSV files ``<trial>_<sheet>.csv`` in one folder."""

    format = "mvn-csv"

    def __init__(self, key: Path):
        self.key = key
        if not key.name.lower().endswith(CSV_KEY_SUFFIX):
            raise GaitDataError(f'a CSV set is named by its "<trial>_{names.ANGLES}.csv"', file=str(key))
        self.stem = key.name[: -len(CSV_KEY_SUFFIX)]
        self._files = {}
        for sheet in names.EXPORT_SHEETS:
            wanted = f"{self.stem}_{sheet}.csv".lower()
            try:
                match = next((p for p in key.parent.iterdir() if p.name.lower() == wanted), None)
            except OSError as exc:
                raise GaitDataError(f"cannot list the folder ({exc.strerror})", file=str(key.parent)) from None
            if match is not None:
                self._files[sheet] = match

    def close(self) -> None:
        pass

    def sheets(self) -> tuple[str, ...]:
        return tuple(self._files)

    def where(self, sheet: str) -> str:
        return f'sheet "{sheet}"'

    def size(self, sheet: str) -> int:
        """The sheet's CSV file size, bytes (0 when it is absent or unreadable: :meth:`table` says why)."""
        try:
            return self._files[sheet].stat().st_size if sheet in self._files else 0
        except OSError:
            return 0

    def _file(self, sheet: str, max_bytes: int) -> Path:
        if sheet not in self._files:
            raise GaitDataError(f'no "{self.stem}_{sheet}.csv" beside it; expected the CSV files of every sheet '
                                "read (the frame rate is in General Information)", file=str(self.key),
                                where=self.where(sheet))
        check_input_file(self._files[sheet], "CSV", max_bytes)
        return self._files[sheet]

    def info_rows(self) -> list[list]:
        path = self._file(names.INFO, MAX_INFO_BYTES)
        try:
            with open(path, encoding="utf-8-sig", newline="") as fh:
                text = fh.read()
            return [row for row in csv.reader(text.splitlines(), _dialect(text))]
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise GaitDataError(f"unreadable CSV ({_short(exc)})", file=str(path)) from None

    def table(self, sheet: str, wanted: list[str]) -> tuple[np.ndarray, np.ndarray]:
        import pandas as pd

        path = self._file(sheet, MAX_CSV_BYTES)
        file = str(path)
        try:
            with open(path, encoding="utf-8-sig", newline="") as fh:
                head = fh.readline(1 << 20)
        except (OSError, UnicodeDecodeError) as exc:
            raise GaitDataError(f"unreadable CSV ({_short(exc)})", file=file) from None
        dialect = _dialect(head)
        header = next(csv.reader([head], dialect), [])
        cols = _columns(header, wanted, file, self.where(sheet))
        labels = [names.FRAME, *wanted]
        try:
            frame = pd.read_csv(path, sep=dialect.delimiter, usecols=cols, dtype=str, encoding="utf-8-sig",
                                nrows=MAX_ROWS + 1, engine="c", keep_default_na=False, na_filter=False)
        except (ValueError, OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
            raise GaitDataError(f"unreadable CSV ({_short(exc)})", file=file) from None
        if len(frame) > MAX_ROWS:
            raise GaitDataError(f"more than {MAX_ROWS} rows; expected one row per frame (at most {MAX_ROWS})",
                                file=file)
        order = [header[i].strip() for i in cols]
        frame.columns = [c.strip() for c in frame.columns]
        data = np.empty((len(frame), len(labels)))
        for j, label in enumerate(labels):
            text = frame[order[j]].str.strip()
            nums = pd.to_numeric(text.where(text != "", "nan"), errors="coerce").to_numpy(dtype=float)
            bad = np.isnan(nums) & (text != "").to_numpy() & (text.str.lower() != "nan").to_numpy()
            if bad.any():
                i = int(np.argmax(bad))
                raise GaitDataError(f"text {text.iloc[i][:20]!r}, expected a number", file=file,
                                    where=f'column "{label}": row {i + 2}')
            data[:, j] = nums
        data = _drop_empty_tail(data)
        return _frames(data[:, 0], file, ""), data[:, 1:]


def _dialect(text: str):
    """The separator MVN CSV files use (comma; semicolon or tab as Excel saves them in some locales)."""
    first = text.splitlines()[0] if text else ""
    delimiter = max((",", ";", "\t"), key=first.count)

    class Dialect(csv.excel):
        pass

    Dialect.delimiter = delimiter
    return Dialect


def _leg_points(pos: dict[str, np.ndarray], ori: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """Knee and ankle points of the thigh and shank, in the parent segment's frame, from positions and quaternions.

    ``offset = median over frames of R(q_parent)^T (p_child - p_parent)``: the
    ``pos_b`` an MVNX export would list, as far as the segment origins show it.
    """
    out: dict[str, dict[str, np.ndarray]] = {}
    for side in ("Right", "Left"):
        for parent, child, joint in ((f"{side}UpperLeg", f"{side}LowerLeg", f"j{side}Knee"),
                                     (f"{side}LowerLeg", f"{side}Foot", f"j{side}Ankle")):
            if parent in pos and child in pos and parent in ori:
                rel = _rotate_inverse(ori[parent], pos[child] - pos[parent])
                finite = np.isfinite(rel).all(axis=1)
                if finite.any():
                    out.setdefault(parent, {})[joint] = np.median(rel[finite], axis=0)
    return out


def _rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q)^T v`` per row: unit quaternions (w, x, y, z), vectors (n, 3)."""
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    q = q / np.where(norm > 0, norm, 1.0)
    w, u = q[:, :1], -q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _short(exc: BaseException, n: int = 120) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= n else text[:n] + "..."

