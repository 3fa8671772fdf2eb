"""Checks that make an ``.xlsx`` workbook safe to hand to a spreadsheet reader, before it reads anything large.

A workbook is a zip archive of XML parts.  Readers such as calamine hold a
sheet as a dense grid spanning its first to its last cell, so two cells far
apart (``A1`` and ``XFD1048576``) ask for hundreds of GB, and a small archive
can inflate to gigabytes (a zip bomb).  This module refuses such files:

1. :func:`open_workbook_zip`: the zip directory's declared sizes, before any
   decompression: at most :data:`MAX_MEMBERS` members, every part at most
   :data:`MAX_PART_BYTES` (sheets :data:`MAX_SHEET_BYTES`), no part inflating
   more than :data:`MAX_RATIO` times (zipfile never decompresses more than a
   member declares, and checks its CRC).
2. :func:`sheet_parts`: the sheet names and their parts, from
   ``xl/workbook.xml`` and its relationships (parsed without entities, DTDs
   or network).
3. :func:`scan_sheet`: one streaming pass over a sheet's XML in chunks,
   vectorised with numpy: every cell's reference (``r="AB12"``) is decoded,
   so the grid a reader would allocate is known exactly; more than
   :data:`MAX_CELLS` cells or :data:`MAX_ROWS` rows, a cell without a
   reference, or a formula is refused.  Memory: one chunk.
"""

from __future__ import annotations

import posixpath
import zipfile
import zlib
from dataclasses import dataclass

import numpy as np

from gaitcli.errors import GaitDataError

#: Most members of the archive.
MAX_MEMBERS = 10_000
#: Largest declared size of a sheet part, and of any other part a reader loads (shared strings, styles, ...).
MAX_SHEET_BYTES = 2 << 30
MAX_PART_BYTES = 64 << 20
#: Largest compression ratio of a part over 1 MiB (numeric sheets compress 3-20 times).
MAX_RATIO = 200
#: Largest grid (rows x columns, first to last cell) of a sheet that is read: about 220 MB in calamine.
MAX_CELLS = 3_000_000
#: Most rows of a sheet that is read (Excel's own limit).
MAX_ROWS = 1_048_576

_CHUNK = 2 << 20
_TAIL = 32  # bytes carried over between chunks (a tag split by a chunk boundary)
_REF_WIDTH = 12  # longest cell reference read: 3 letters and 7 digits, then the closing quote
_NS_MAIN = "http://schemas.openxmlformats.org/spreadsheetml/2006/main"
_NS_REL = "http://schemas.openxmlformats.org/officeDocument/2006/relationships"
_NS_PKG_REL = "http://schemas.openxmlformats.org/package/2006/relationships"


@dataclass(frozen=True)
class SheetExtent:
    """What :func:`scan_sheet` found: the grid of the cells (0 x 0 for a sheet without cells)."""

    rows: int
    columns: int
    cells: int


def open_workbook_zip(path: str) -> zipfile.ZipFile:
    """Open a workbook's archive after checking its directory (see the module docstring, 1).

    Raises
    ------
    GaitDataError
        Not a zip archive, too many members, or a member too large or too compressed.
    """
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise GaitDataError(f"not a readable .xlsx workbook (a zip archive: {_short(exc)})", file=path) from None
    try:
        members = zf.infolist()
        if len(members) > MAX_MEMBERS:
            raise GaitDataError(f"{len(members)} archive members; an MVN workbook has at most {MAX_MEMBERS}", file=path)
        for info in members:
            cap = MAX_SHEET_BYTES if info.filename.startswith("xl/worksheets/") else MAX_PART_BYTES
            if info.file_size > cap:
                raise GaitDataError(f"part inflates to {info.file_size} bytes; expected at most {cap >> 20} MiB "
                                    "(refused before decompressing)", file=path, where=_short(info.filename))
            if info.file_size > 1 << 20 and info.file_size > MAX_RATIO * max(info.compress_size, 1):
                raise GaitDataError(
                    f"part compressed {info.file_size // max(info.compress_size, 1)} times (a zip bomb?); expected "
                    f"at most {MAX_RATIO} times (refused before decompressing)", file=path, where=_short(info.filename))
    except GaitDataError:
        zf.close()
        raise
    return zf


def sheet_parts(zf: zipfile.ZipFile, path: str) -> dict[str, str]:
    """``{sheet name: archive member}`` in workbook order.

    Raises
    ------
    GaitDataError
        ``xl/workbook.xml`` or its relationships missing or unreadable.
    """
    book = _xml_part(zf, "xl/workbook.xml", path)
    rels = _xml_part(zf, "xl/_rels/workbook.xml.rels", path)
    targets = {}
    for rel in rels.iter(f"{{{_NS_PKG_REL}}}Relationship"):
        target = rel.get("Target", "")
        member = target.lstrip("/") if target.startswith("/") else posixpath.normpath(posixpath.join("xl", target))
        targets[rel.get("Id")] = member
    out = {}
    for sheet in book.iter(f"{{{_NS_MAIN}}}sheet"):
        member = targets.get(sheet.get(f"{{{_NS_REL}}}id"))
        if member is not None:
            out[sheet.get("name", "")] = member
    return out


def _xml_part(zf: zipfile.ZipFile, member: str, path: str):
    from lxml import etree

    try:
        data = zf.read(member)
        parser = etree.XMLParser(resolve_entities=False, load_dtd=False, no_network=True, huge_tree=False)
        return etree.fromstring(data, parser)
    except KeyError:
        raise GaitDataError(f"no {member} in the archive; expected an .xlsx workbook", file=path) from None
    except (etree.LxmlError, zipfile.BadZipFile, OSError, EOFError, zlib.error, ValueError) as exc:
        raise GaitDataError(f"unreadable {member} ({_short(exc)}); expected an .xlsx workbook", file=path) from None


def scan_sheet(zf: zipfile.ZipFile, member: str, path: str, sheet: str) -> SheetExtent:
    """One streaming pass over a sheet's XML: the grid its cells span (see the module docstring, 3).

    Raises
    ------
    GaitDataError
        Naming the workbook and sheet: a grid over :data:`MAX_CELLS` cells or
        :data:`MAX_ROWS` rows, a cell reference out of Excel's range, a cell
        without a reference, a formula, or a corrupt part.
    """
    where = f'sheet "{sheet}"'
    lo = np.array([np.iinfo(np.int64).max] * 2)
    hi = np.array([-1, -1])
    cells = 0
    tail = b""
    try:
        with zf.open(member) as fh:
            while True:
                block = fh.read(_CHUNK)
                data = tail + block
                last = not block
                usable = len(data) if last else max(len(data) - _TAIL, 0)
                n, unref, formulas, rc = _scan_chunk(data, usable)
                if unref:
                    raise GaitDataError("a cell without a reference (no r attribute first in <c>); expected cells as "
                                        "MVN Analyze, Excel and LibreOffice write them", file=path, where=where)
                if formulas:
                    raise GaitDataError("holds formulas; expected the plain numbers of an MVN Analyze export "
                                        "(re-export, or paste the sheet as values)", file=path, where=where)
                if n:
                    cells += n
                    lo = np.minimum(lo, rc.min(axis=0))
                    hi = np.maximum(hi, rc.max(axis=0))
                    rows, cols = (hi - lo + 1).tolist()
                    if rows > MAX_ROWS or rows * cols > MAX_CELLS:
                        raise _too_large(rows, cols, path, where)
                if last:
                    break
                tail = data[usable:]
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, ValueError) as exc:
        raise GaitDataError(f"corrupt sheet part {member} ({_short(exc)})", file=path, where=where) from None
    if not cells:
        return SheetExtent(0, 0, 0)
    rows, cols = (hi - lo + 1).tolist()
    return SheetExtent(int(rows), int(cols), cells)


def _too_large(rows: int, cols: int, path: str, where: str) -> GaitDataError:
    return GaitDataError(
        f"cells span {rows} rows x {cols} columns; expected at most {MAX_CELLS} cells and {MAX_ROWS} rows "
        "(a stray cell far from the data, or a trial too long for one sheet: export it in parts)",
        file=path, where=where)


def _scan_chunk(data: bytes, usable: int) -> tuple[int, int, int, np.ndarray]:
    """Cells starting before ``usable``: (count, count without a reference, formulas, (row, column) of each)."""
    a = np.frombuffer(data, dtype=np.uint8)
    size = a.size
    if size < 3:
        return 0, 0, 0, np.empty((0, 2), np.int64)
    # tags <c ...>, <x:c ...>: a 'c' after '<' or ':' and before ' ', '>' or '/'
    p = np.flatnonzero(a[1:usable] == ord("c")) + 1 if usable > 1 else np.empty(0, np.intp)
    p = p[p + 1 < size]
    prev, nxt = a[p - 1], a[p + 1]
    tag = p[((prev == ord("<")) | (prev == ord(":"))) & ((nxt == ord(" ")) | (nxt == ord(">")) | (nxt == ord("/")))]
    formulas = _count_tag(a, usable, ord("f"))
    if tag.size == 0:
        return 0, 0, formulas, np.empty((0, 2), np.int64)
    pad = np.concatenate([a, np.zeros(_REF_WIDTH + 6, np.uint8)])
    has_ref = pad[tag[:, None] + np.arange(1, 5)].view(np.uint32)[:, 0] == _REF_OPEN  # the 4 bytes ' r="'
    unref = int(tag.size - has_ref.sum())
    win = pad[tag[has_ref][:, None] + 5 + _POS]
    rc = _decode_refs(win)
    return int(tag.size), unref, formulas, rc


def _count_tag(a: np.ndarray, usable: int, letter: int) -> int:
    """Elements ``<f>`` / ``<f ...>`` / ``<x:f ...>`` starting before ``usable``."""
    p = np.flatnonzero(a[1:usable] == letter) + 1 if usable > 1 else np.empty(0, np.intp)
    p = p[p + 1 < a.size]
    prev, nxt = a[p - 1], a[p + 1]
    return int((((prev == ord("<")) | (prev == ord(":"))) & ((nxt == ord(" ")) | (nxt == ord(">")))).sum())


_POS = np.arange(_REF_WIDTH)
_REF_OPEN = np.frombuffer(b' r="', np.uint32)[0]


def _decode_refs(win: np.ndarray) -> np.ndarray:
    """(row, column), 0-based, of references ``AB12"`` (one per row of ``win``); a malformed one as row MAX_ROWS.

    Column by column of the window (a dozen vector steps over all references at
    once): 1-3 capital letters, Horner's rule in base 26; then 1-7 digits,
    Horner's rule in base 10, up to the closing quote.
    """
    letter = (win >= ord("A")) & (win <= ord("Z"))
    n_letters = letter[:, 0].astype(np.int8)
    for j in range(1, 4):
        n_letters += (n_letters == j) & letter[:, j]  # letters before the first other character
    col = np.zeros(win.shape[0], np.int64)
    for j in range(3):
        col = np.where(j < n_letters, col * 26 + (win[:, j].astype(np.int64) - (ord("A") - 1)), col)
    row = np.zeros(win.shape[0], np.int64)
    n_digits = np.zeros(win.shape[0], np.int8)
    closed = np.zeros(win.shape[0], bool)
    ok = (n_letters >= 1) & (n_letters <= 3)
    for j in range(1, _REF_WIDTH):
        c = win[:, j]
        open_ = (j >= n_letters) & ~closed
        quote, digit = c == ord('"'), (c >= ord("0")) & (c <= ord("9"))
        ok &= ~open_ | quote | digit
        take = open_ & digit
        row = np.where(take, row * 10 + (c.astype(np.int64) - ord("0")), row)
        n_digits += take
        closed |= open_ & quote
    ok &= closed & (n_digits >= 1) & (n_digits <= 7)
    return np.column_stack([np.where(ok, row - 1, MAX_ROWS + 1), np.where(ok, col - 1, 0)])  # refused by the row limit


def _short(value, n: int = 120) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= n else text[:n] + "..."
