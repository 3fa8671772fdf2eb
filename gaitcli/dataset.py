"""Which files, which subject: input discovery, the manifest and the subject id rule.

Subject id rule, used by every command: a ``--manifest`` CSV (columns
``path,subject`` plus optional ``group,session,condition``; relative paths are
relative to the manifest's folder) wins; otherwise the subject is the name of
the file's parent directory.
"""

from __future__ import annotations

import csv
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Iterable, Iterator

from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.io import mvn_sheets

#: The CSV file that names a per-sheet CSV set of an MVN Analyze export (lower case; matched case-insensitively).
CSV_KEY_SUFFIX = f"_{mvn_sheets.ANGLES}.csv".lower()
#: File name endings of the recordings gaitcli reads.
RECORDING_SUFFIXES = (".mvnx", ".mvnx.gz", ".c3d", ".c3d.gz", ".xlsx", CSV_KEY_SUFFIX)
MANIFEST_COLUMNS = ("path", "subject")
MANIFEST_OPTIONAL = ("group", "session", "condition")
#: Size caps of the small inputs, bytes: a larger file is refused before it is read.
MAX_MANIFEST_BYTES = 64 << 20
MAX_MANIFEST_FIELD = 128 << 10
MAX_MODEL_BYTES = 256 << 20
MAX_SCORES_BYTES = 1 << 30
#: Longest accepted score line (``gait report``), bytes, and deepest JSON nesting in it.
MAX_LINE_BYTES = 16 << 20
MAX_JSON_DEPTH = 32


@dataclass(frozen=True)
class InputFile:
    """One recording to process and who it belongs to."""

    path: Path
    subject: str
    group: str = ""
    session: str = ""
    condition: str = ""


def is_recording(path: Path) -> bool:
    """True for names ending in one of :data:`RECORDING_SUFFIXES` (case-insensitive)."""
    name = path.name.lower()
    return any(name.endswith(s) for s in RECORDING_SUFFIXES)


def discover(inputs: Iterable[str | Path]) -> list[Path]:
    """Expand files and directories (searched recursively, sorted) into recording paths.

    A file of an MVN per-sheet CSV set (``trial_Segment Position.csv``) stands for
    its set, named by ``trial_Joint Angles ZXY.csv``.

    Raises
    ------
    GaitUsageError
        When an input does not exist or a directory holds no recordings.
    """
    found: list[Path] = []
    for item in inputs:
        p = Path(item)
        try:
            os.stat(p)
        except FileNotFoundError:
            pass
        except OSError as exc:  # a name too long, a loop of symlinks, a file used as a folder
            raise GaitUsageError(f"cannot use this path: {exc.strerror}", file=_short(str(p))) from None
        if p.is_dir():
            files = sorted(f for f in p.rglob("*") if f.is_file() and is_recording(f))
            if not files:
                raise GaitUsageError(
                    "no *.mvnx, *.mvnx.gz, *.c3d, *.c3d.gz, *.xlsx or *_Joint Angles ZXY.csv files in this directory",
                    file=str(p),
                )
            found.extend(files)
        elif p.is_file():
            key = csv_set_key(p) if p.name.lower().endswith(".csv") else None
            found.append(key if key is not None else p)
        elif p.exists():
            raise GaitUsageError("not a regular file or directory (a FIFO, socket or device?)", file=str(p))
        else:
            raise GaitUsageError("no such file or directory", file=str(p))
    seen: set[Path] = set()
    unique = []
    for f in found:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique


def csv_set_key(path: str | Path) -> Path | None:
    """The ``<trial>_Joint Angles ZXY.csv`` of the MVN CSV set a file belongs to, or None.

    ``trial_Segment Position.csv`` -> ``trial_Joint Angles ZXY.csv`` (in the same
    folder, whether it exists or not); a CSV not named after an MVN sheet -> None.
    """
    path = Path(path)
    lower = path.name.lower()
    for sheet in mvn_sheets.EXPORT_SHEETS:
        suffix = f"_{sheet}.csv".lower()
        if lower.endswith(suffix) and len(lower) > len(suffix):
            return path.with_name(path.name[: -len(suffix)] + f"_{mvn_sheets.ANGLES}.csv")
    return None


def read_manifest(path: str | Path) -> dict[Path, InputFile]:
    """Read a manifest CSV into ``{resolved path: InputFile}``.

    Raises
    ------
    GaitDataError
        Missing columns, empty subject, or a duplicated path, naming the row.
    """
    path = Path(path)
    check_input_file(path, "manifest", MAX_MANIFEST_BYTES)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise GaitDataError(f"cannot read manifest: {exc}", file=str(path)) from None
    try:
        return _manifest_entries(path, csv.DictReader(text.splitlines()))
    except csv.Error as exc:  # a field over the limit, a NUL byte
        raise GaitDataError(f"not a readable CSV manifest ({exc}); fields are at most "
                            f"{MAX_MANIFEST_FIELD >> 10} KiB", file=str(path)) from None


def _manifest_entries(path: Path, reader: csv.DictReader) -> dict[Path, InputFile]:
    limit = csv.field_size_limit()
    csv.field_size_limit(MAX_MANIFEST_FIELD)
    try:
        return _manifest_rows(path, reader)
    finally:
        csv.field_size_limit(limit)


def _manifest_rows(path: Path, reader: csv.DictReader) -> dict[Path, InputFile]:
    columns = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in MANIFEST_COLUMNS if c not in columns]
    if missing:
        raise GaitDataError(
            f"manifest has no column {missing[0]!r}; expected columns path,subject "
            "(optional group,session,condition)",
            file=str(path),
            where="header",
        )
    entries: dict[Path, InputFile] = {}
    for row_no, row in enumerate(reader, start=2):
        row = {k.strip(): (v or "").strip() for k, v in row.items() if k is not None}
        if not row.get("path"):
            continue
        if not row.get("subject"):
            raise GaitDataError("empty subject", file=str(path), where=f"row {row_no}")
        file = Path(row["path"])
        if not file.is_absolute():
            file = path.parent / file
        key = file.resolve()
        if key in entries:
            raise GaitDataError(f"path {row['path']!r} listed twice", file=str(path), where=f"row {row_no}")
        entries[key] = InputFile(file, row["subject"], *(row.get(c, "") for c in MANIFEST_OPTIONAL))
    return entries


def resolve_inputs(inputs: Iterable[str | Path] | None, manifest: str | Path | None = None) -> list[InputFile]:
    """Apply the subject id rule to the discovered files.

    Without explicit inputs and with a manifest, the manifest's files are used.
    """
    entries = read_manifest(manifest) if manifest else {}
    inputs = list(inputs or [])
    paths = discover(inputs) if inputs else [e.path for e in entries.values()]
    if not paths:
        raise GaitUsageError("no input files given")
    out = []
    for p in paths:
        entry = entries.get(p.resolve())
        out.append(entry if entry is not None else InputFile(p, subject_from_path(p)))
    return out


def subject_from_path(path: Path) -> str:
    """The default subject id: the parent directory's name, of the path as given.

    Symlinks are not followed: ``cohort/P1/walk.mvnx -> store/t1.mvnx`` is
    subject ``P1`` (``..`` and ``.`` are normalised away first).
    """
    return Path(os.path.abspath(path)).parent.name


def _short(text: str, n: int = 120) -> str:
    return text if len(text) <= n else text[:n] + "..."


def check_input_file(path: str | Path, what: str, max_bytes: int | None = None) -> os.stat_result:
    """Refuse, before reading it, an input that is not a regular file or is larger than ``max_bytes``.

    A FIFO, device or socket (``/dev/zero``, ``/dev/urandom``, a named pipe)
    could never end or would block; symlinks are followed.

    Raises
    ------
    GaitUsageError
        Missing, a directory, or not a regular file.
    GaitDataError
        Larger than ``max_bytes``, or unreadable.
    """
    name = _short(str(path))
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise GaitUsageError(f"no such {what} file", file=name) from None
    except OSError as exc:
        raise GaitUsageError(f"cannot use as {what}: {exc.strerror}", file=name) from None
    if stat.S_ISDIR(st.st_mode):
        raise GaitUsageError(f"is a directory; expected a {what} file", file=name)
    if not stat.S_ISREG(st.st_mode):
        raise GaitUsageError(f"not a regular file (a FIFO, socket or device?); expected a {what} file", file=name)
    if max_bytes is not None and st.st_size > max_bytes:
        raise GaitDataError(f"{st.st_size} bytes; a {what} file is at most {max_bytes >> 20} MiB", file=name)
    return st


def json_depth(line: str) -> int:
    """Deepest nesting of ``[`` / ``{`` in a JSON text (string contents ignored), without parsing it."""
    import re

    import numpy as np

    bare = re.sub(r'"(?:[^"\\]|\\.)*"', "", line).encode("utf-8", "replace")
    codes = np.frombuffer(bare, dtype=np.uint8)
    steps = np.isin(codes, (0x5B, 0x7B)).astype(np.int64) - np.isin(codes, (0x5D, 0x7D))
    return int(np.cumsum(steps).max(initial=0))


def bounded_lines(stream: IO[str], file: str, max_bytes: int = MAX_LINE_BYTES,
                  max_depth: int = MAX_JSON_DEPTH) -> Iterator[str]:
    """The lines of a text stream, refusing one longer than ``max_bytes`` or nested deeper than ``max_depth``.

    Memory stays within ``max_bytes`` per line whatever the stream holds (a
    1 GB line from a pipe is refused after reading 16 MiB of it).

    Raises
    ------
    GaitDataError
        Naming the file and the line.
    """
    number = 0
    while True:
        text = stream.readline(max_bytes + 1)
        if not text:
            return
        number += 1
        if len(text) > max_bytes:
            raise GaitDataError(f"line longer than {max_bytes >> 20} MiB; expected one score per line",
                                file=file, where=f"line {number}")
        if text.strip() and json_depth(text) > max_depth:  # a blank line costs a strip, nothing more
            raise GaitDataError(f"JSON nested deeper than {max_depth} levels; expected a score of gait score",
                                file=file, where=f"line {number}")
        yield text


class BoundedStream:
    """A text stream that can only be iterated by :func:`bounded_lines` (for ``gait report -``)."""

    def __init__(self, stream: IO[str], file: str):
        self._lines = bounded_lines(stream, file)

    def __iter__(self) -> Iterator[str]:
        return self._lines


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 hex digest of a file, read in chunks."""
    import hashlib

    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            digest.update(block)
    return digest.hexdigest()


#: Caps on a model archive's members (their declared uncompressed sizes), bytes, and on their number.
MAX_MODEL_MEMBER_BYTES = {"meta.json": 32 << 20}
MAX_MODEL_ARRAY_BYTES = 128 << 20
MAX_MODEL_TOTAL_BYTES = 256 << 20
MAX_MODEL_MEMBERS = 1000


def check_model_archive(path: str | Path) -> None:
    """Refuse, before anything is decompressed, a model file that could not be held in memory.

    A regular file of at most :data:`MAX_MODEL_BYTES` whose zip directory
    declares at most :data:`MAX_MODEL_MEMBERS` members, ``meta.json`` at most
    32 MiB, each array at most 128 MiB and 256 MiB in all (the reader never
    decompresses more than a member declares).  The contents are validated
    when the model is loaded.

    Raises
    ------
    GaitUsageError
        Not a regular file.
    GaitDataError
        Too large, or not a zip archive.
    """
    import zipfile

    check_input_file(path, "model", MAX_MODEL_BYTES)
    name = _short(str(path))
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise GaitDataError(f"not a readable gaitcli model file ({exc})", file=name) from None
    if len(members) > MAX_MODEL_MEMBERS:
        raise GaitDataError(f"{len(members)} archive members; a model has at most {MAX_MODEL_MEMBERS}", file=name)
    for info in members:
        cap = MAX_MODEL_MEMBER_BYTES.get(info.filename, MAX_MODEL_ARRAY_BYTES)
        if info.file_size > cap:
            raise GaitDataError(f"{info.file_size} bytes uncompressed; expected at most {cap >> 20} MiB",
                                file=name, where=_short(info.filename, 60))
    total = sum(info.file_size for info in members)
    if total > MAX_MODEL_TOTAL_BYTES:
        raise GaitDataError(f"{total} bytes uncompressed in all; a model is at most {MAX_MODEL_TOTAL_BYTES >> 20} MiB",
                            file=name)


def check_score_file(path: str | Path) -> None:
    """A score file (``gait report``) must be a regular file within :data:`MAX_SCORES_BYTES` whose lines are bounded.

    Reads the file once through :func:`bounded_lines` (score files are small).

    Raises
    ------
    GaitUsageError
        Missing, or not a regular file.
    GaitDataError
        Too large, a line over 16 MiB or nested too deeply, or unreadable.
    """
    check_input_file(path, "score", MAX_SCORES_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            for _ in bounded_lines(fh, _short(str(path))):
                pass
    except (OSError, UnicodeDecodeError) as exc:
        raise GaitDataError(f"cannot read score file: {exc}", file=_short(str(path))) from None
