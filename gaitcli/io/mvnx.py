"""Streaming reader for Xsens MVNX exports (MVNX versions 3 and 4).

The file is read with :func:`lxml.etree.iterparse` on ``frame`` end events; each
frame element and its preceding siblings are cleared once read, so memory holds
only the arrays kept, never the document.  Elements are found by name, never by
position: element order and presence differ between MVNX versions and export
settings.  Header frames (``identity``, ``tpose``, ``tpose-isb``, ``npose``) are
skipped; ``normal`` frames are data.  The time axis is ``index / frameRate``
(the ``time`` attribute is rounded to whole milliseconds).

XML safety: entities are never resolved, no DTD is loaded, no network access
is made and huge text nodes are refused (lxml's ``huge_tree=False`` limit),
all passed to ``iterparse`` itself.  A document whose DOCTYPE declares
entities, an internal subset or an external DTD is refused: by a scan of the
first 64 KB before parsing and, for a DOCTYPE further in or in another
encoding, from the parsed document information at the first frame.  libxml2's
entity amplification limit stops an entity bomb.

Hostile input is bounded, not trusted: between two frames at most
:data:`MAX_GAP_BYTES` bytes and :data:`MAX_GAP_MARKUP` ``<`` may be read (a
comment, CDATA section, attribute or run of stray elements larger than that is
refused before it is held in memory), per-frame text is converted in chunks of
bounded size, and every read, decompression or parser error becomes a
:class:`~gaitcli.errors.GaitDataError` naming the file and the place.
"""

from __future__ import annotations

import gzip
import io
import re
import zlib
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterable

import numpy as np
from lxml import etree

from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.recording import LEG_SEGMENTS, Recording, RecordingMeta

NS = "http://www.xsens.com/mvn/mvnx"
_T = "{" + NS + "}"
FRAME_TAG = _T + "frame"
FRAMES_TAG = _T + "frames"
HEADER_FRAME_TYPES = frozenset({"identity", "tpose", "tpose-isb", "npose"})

#: Per-frame channels this reader understands and their values per item.
CHANNELS = {"jointAngle": 3, "position": 3, "orientation": 4, "footContacts": 1}
DEFAULT_CHANNELS = tuple(CHANNELS)
#: The joints gait analysis reads (hip and knee of both sides, :data:`gaitcli.kinematics.JOINTS`).
LEG_JOINTS = ("jRightHip", "jRightKnee", "jLeftHip", "jLeftKnee")

_PROLOG_BYTES = 1 << 16
_COMMENT = re.compile(rb"<!--.*?-->", re.DOTALL)
_CHUNK_FRAMES = 512
#: Flush a chunk of channel texts early once it holds this many characters.
_CHUNK_CHARS = 4 << 20

#: Most bytes read between two frames (and before the first, after the last).
MAX_GAP_BYTES = 16 << 20
#: Most ``<`` (elements, comments, ...) read between two frames, counted past ``_COUNT_AFTER`` bytes.
MAX_GAP_MARKUP = 50_000
_COUNT_AFTER = 1 << 20
#: Accepted ``frameRate`` range in Hz.
FRAME_RATE_RANGE = (1.0, 10_000.0)
#: Largest accepted ``|index|`` (frame numbers are int64; time = index / rate).
MAX_INDEX = 10**15

_FLOAT = re.compile(r"[+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_ENTITY_WORDS = ("entity", "entities", "pereference", "amplification")
_LXML_OK = etree.LXML_VERSION >= (6, 1)


def open_binary(path: str | Path) -> BinaryIO:
    """Open a file for reading bytes, transparently gunzipping ``*.gz``."""
    path = Path(path)
    try:
        raw = path.open("rb")
    except OSError as exc:
        raise GaitDataError(f"cannot open: {exc.strerror or exc}", file=str(path)) from None
    try:
        head = raw.peek(2)[:2]  # no seek: works on pipes too
    except OSError as exc:
        raw.close()
        raise GaitDataError(f"cannot read: {exc.strerror or exc}", file=str(path)) from None
    if head == b"\x1f\x8b":
        return gzip.GzipFile(fileobj=raw, mode="rb")  # type: ignore[return-value]
    return raw


def _check_prolog(stream: BinaryIO, path: str) -> "_Guarded":
    """Refuse an unsafe DOCTYPE in the first 64 KB; return the guarded stream from byte 0."""
    try:
        head = stream.read(_PROLOG_BYTES)
    except (OSError, EOFError, zlib.error) as exc:
        stream.close()
        raise _read_error(exc, path) from None
    if not head:
        stream.close()
        raise GaitDataError("file is empty (0 bytes); expected an MVNX export", file=path)
    visible = _COMMENT.sub(b"", head)
    if b"<!DOCTYPE" in visible:
        doctype = visible[visible.index(b"<!DOCTYPE"):]
        if b"<!ENTITY" in doctype or re.search(rb"<!DOCTYPE[^>\[]*(SYSTEM|PUBLIC)", doctype):
            stream.close()
            raise _unsafe_doctype(path, "declares entities or an external DTD")
        if re.match(rb"<!DOCTYPE[^>\[]*\[", doctype):
            stream.close()
            raise _unsafe_doctype(path, "has an internal subset")
    return _Guarded(head, stream, path)


def _unsafe_doctype(path: str, what: str) -> GaitDataError:
    return GaitDataError(
        f"DOCTYPE {what}; refused for safety (expected a plain MVNX export without DTD)",
        file=path,
        where="prolog",
    )


def _check_docinfo(elem: etree._Element, path: str) -> None:
    """The parser's view of the DOCTYPE (catches one past 64 KB or in UTF-16)."""
    info = elem.getroottree().docinfo
    if info.system_url or info.public_id:
        raise _unsafe_doctype(path, "declares entities or an external DTD")
    dtd = info.internalDTD
    if dtd is not None:
        if next(dtd.iterentities(), None) is not None:
            raise _unsafe_doctype(path, "declares entities or an external DTD")
        if next(dtd.iterelements(), None) is not None or dtd.system_url or dtd.external_id:
            raise _unsafe_doctype(path, "has an internal subset")


def _read_error(exc: BaseException, path: str, last: list[int] | None = None) -> GaitDataError:
    """A read / decompression failure as a one-line data error."""
    after = f" after frame {last[-1]}" if last else ""
    if isinstance(exc, (EOFError, zlib.error, gzip.BadGzipFile)) or type(exc).__module__ == "gzip":
        what = f"corrupt or truncated gzip data{after} ({_short(exc)}); expected a complete .mvnx.gz"
    elif isinstance(exc, IsADirectoryError):
        what = "is a directory; expected an MVNX file"
    else:
        what = f"cannot read{after} ({getattr(exc, 'strerror', None) or _short(exc)}); file truncated or corrupt"
    return GaitDataError(what, file=path)


class _Guarded(io.RawIOBase):
    """A read-only stream: ``prefix`` bytes, then the rest of ``stream``, within limits.

    The reader zeroes ``gap_bytes`` at every frame; between two frames at most
    :data:`MAX_GAP_BYTES` bytes may be read, and past the first
    ``_COUNT_AFTER`` bytes at most :data:`MAX_GAP_MARKUP` ``<``; otherwise
    :class:`GaitDataError` is raised from ``read`` (lxml re-raises it).
    """

    def __init__(self, prefix: bytes, stream: BinaryIO, path: str):
        self._prefix = prefix
        self._stream = stream
        self._path = path
        self.gap_bytes = 0  # reset by the reader at every frame
        self.gap_markup = 0
        self.last: object = None  # the last frame index (or header frame type) read

    def readable(self) -> bool:
        return True

    def read(self, size: int = -1) -> bytes:
        if size is None or size < 0:
            size = 1 << 16
        if self._prefix:
            out, self._prefix = self._prefix[:size], self._prefix[size:]
        else:
            out = self._stream.read(size)
        gap = self.gap_bytes = self.gap_bytes + len(out)
        if gap > _COUNT_AFTER:  # only an unusually long stretch without a frame is counted
            self.gap_markup += out.count(b"<")
            if gap > MAX_GAP_BYTES or self.gap_markup > MAX_GAP_MARKUP:
                self._refuse()
        return out

    def _refuse(self) -> None:
        limit = (
            f"{MAX_GAP_BYTES >> 20} MB of text or markup"
            if self.gap_bytes > MAX_GAP_BYTES
            else f"{MAX_GAP_MARKUP} tags"
        )
        last = self.last
        where = (
            "before the first frame" if last is None
            else f"after header frame {last!r}" if isinstance(last, str)
            else f"after frame {last}"
        )
        raise GaitDataError(
            f"more than {limit} without a complete <frame>; refused (expected an MVNX "
            "export: a small header, then <frame> elements of a few KB each)",
            file=self._path,
            where=where,
        )

    def close(self) -> None:
        self._stream.close()
        super().close()


#: Whitespace other than the space: a chunk holding any goes the exact, slower way (see :class:`_Channel`).
_OTHER_SPACE = "\t\n\r\x0b\x0c\x1c\x1d\x1e\x1f"


@dataclass
class _Channel:
    """Collects one per-frame channel as raw text, converted to floats in chunks.

    ``width`` is the number of values every frame must have; ``columns``
    selects the values kept (the leg segments of a 23-segment block, the hip
    and knee of 22 joints), in that order, or None for all.  Only the kept
    columns are converted (``np.loadtxt(usecols=...)``), plus the last one, so
    that a frame with fewer values fails to convert; a frame with more values
    is caught by counting: when a chunk's texts are ASCII and separated by
    spaces only, ``n`` frames of at least ``width`` values each hold at least
    ``n * (width - 1)`` spaces, exactly that many only if every frame has
    ``width`` values and no extra space.  Any other chunk is split and
    counted text by text.  Values outside ``columns`` are counted, not
    checked to be numbers.
    """

    name: str
    width: int
    columns: np.ndarray | None
    texts: list
    arrays: list

    def __post_init__(self) -> None:
        #: Longest accepted text: 64 characters per number plus slack (bounds memory).
        self.max_chars = 64 * self.width + 4096
        if self.columns is not None and np.array_equal(self.columns, np.arange(self.width)):
            self.columns = None
        self.extra_last = self.columns is not None and self.width - 1 not in self.columns
        self.usecols = None if self.columns is None else (
            [*self.columns.tolist(), self.width - 1] if self.extra_last else self.columns.tolist())

    @property
    def kept(self) -> int:
        """Values kept per frame."""
        return self.width if self.columns is None else int(self.columns.size)

    def flush(self, frames: list[int], path: str) -> None:
        if not self.texts:
            return
        texts = self.texts
        if self.usecols is not None and not self._spaced_exactly(texts):
            texts = self._normalised(frames, path)
        try:
            arr = np.loadtxt(texts, dtype=float, ndmin=2, comments=None, usecols=self.usecols)
        except ValueError:
            arr = None
        if arr is None or arr.shape != (len(texts), len(self.usecols or ()) or self.width):
            raise self._diagnose(frames, path)
        self.arrays.append(arr[:, :-1] if self.extra_last else arr)
        self.texts = []

    def _spaced_exactly(self, texts: list[str]) -> bool:
        """The texts are ASCII, spaces their only whitespace, ``width - 1`` spaces each on average."""
        joined = "".join(texts)
        return (joined.isascii() and not any(c in joined for c in _OTHER_SPACE)
                and joined.count(" ") == len(texts) * (self.width - 1))

    def _normalised(self, frames: list[int], path: str) -> list[str]:
        """Each text's values joined by single spaces, after checking their number."""
        out = []
        for text, frame in zip(self.texts, frames):
            values = text.split()
            if len(values) != self.width:
                raise self._count_error(len(values), frame, path)
            out.append(" ".join(values))
        return out

    def _count_error(self, found: int, frame: int, path: str) -> GaitDataError:
        return GaitDataError(f"expected {self.width} numbers, found {found}", file=path,
                             where=f"frame {frame}: {self.name}")

    def _diagnose(self, frames: list[int], path: str) -> GaitDataError:
        """The one-line error about the first bad frame of the chunk."""
        for text, frame in zip(self.texts, frames):
            values = text.split()
            if len(values) != self.width:
                return self._count_error(len(values), frame, path)
            bad = next((t for t in values if not _is_float(t)), None)
            if bad is not None:
                return GaitDataError(
                    f"non-numeric value {bad[:20]!r}, expected a number",
                    file=path,
                    where=f"frame {frame}: {self.name}",
                )
        return GaitDataError("values could not be read as numbers", file=path, where=self.name)

    def result(self, n: int, group: int | None = None) -> list[np.ndarray]:
        """The kept values of all ``n`` frames: one (n, kept) array, or one (n, group) array per group of columns.

        Each chunk is copied into its place and dropped (no concatenated
        copy of the whole channel).
        """
        bounds = [(0, self.kept)] if group is None else [(i, i + group) for i in range(0, self.kept, group)]
        outs = [np.empty((n, hi - lo)) for lo, hi in bounds]
        start = 0
        self.arrays.reverse()
        while self.arrays:
            chunk = self.arrays.pop()
            stop = start + chunk.shape[0]
            for (lo, hi), out in zip(bounds, outs):
                out[start:stop] = chunk[:, lo:hi]
            start = stop
        return outs


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _parse_int(text: str) -> int | None:
    """A plain decimal integer (ASCII digits, optional sign), or None."""
    digits = text[1:] if text[:1] in ("-", "+") else text
    if not (digits.isascii() and digits.isdigit()):
        return None
    return int(text)


def _show(text, limit: int = 20) -> str:
    """An attribute value for a message: repr, shortened."""
    if text is None:
        return "missing"
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _check_unique(labels: tuple[str, ...], kind: str, path: str) -> None:
    if len(set(labels)) != len(labels):
        seen: set[str] = set()
        dup = next(x for x in labels if x in seen or seen.add(x))  # type: ignore[func-returns-value]
        raise GaitDataError(
            f"{kind} label {_show(dup, 40)} appears twice, expected unique labels",
            file=path,
            where="subject",
        )


def _parse_header(root: etree._Element, path: str) -> dict:
    """Metadata from everything before ``<frames>`` (a small part of the file)."""
    if root.tag != _T + "mvnx":
        raise GaitDataError(
            f"root element is {etree.QName(root).localname!r} in namespace "
            f"{etree.QName(root).namespace!r}, expected <mvnx> in {NS}",
            file=path,
        )
    info: dict = {"version": root.get("version", ""), "app_version": "", "app_build": ""}
    mvn = root.find(_T + "mvn")
    if mvn is not None:
        info["app_version"] = mvn.get("version", "")
        info["app_build"] = mvn.get("build", "")
    subject = root.find(_T + "subject")
    if subject is None:
        raise GaitDataError("no <subject> element before the frames", file=path)
    rate = subject.get("frameRate")
    lo, hi = FRAME_RATE_RANGE
    rate_hz = float(rate) if rate is not None and _FLOAT.fullmatch(rate) else float("nan")
    if not lo <= rate_hz <= hi:
        raise GaitDataError(
            f"frameRate is {_show(rate)}, expected a positive number "
            f"(a sampling rate of {lo:g} to {hi:g} Hz)",
            file=path,
            where="subject",
        )
    info["frame_rate_hz"] = rate_hz
    info["subject_label"] = subject.get("label", "")
    info["configuration"] = subject.get("configuration", "")
    segments: list[str] = []
    points: dict[str, dict[str, np.ndarray]] = {}
    for seg in subject.iterfind(f"{_T}segments/{_T}segment"):
        label = seg.get("label", "")
        segments.append(label)
        seg_points = {}
        for point in seg.iterfind(f"{_T}points/{_T}point"):
            pos = point.find(_T + "pos_b")
            if pos is None:
                pos = point.find(_T + "pos_s")
            if pos is not None and pos.text:
                try:
                    offset = np.array(pos.text.split(), dtype=float)
                except ValueError:
                    offset = None
                if offset is None or offset.shape != (3,) or not np.isfinite(offset).all():
                    raise GaitDataError(
                        f"point offset {_show(pos.text.strip(), 40)} is not 3 finite numbers",
                        file=path,
                        where=f"segment {label}: point {point.get('label')}",
                    )
                seg_points[point.get("label", "")] = offset
        points[label] = seg_points
    info["segments"] = tuple(segments)
    info["points"] = points
    info["joints"] = tuple(j.get("label", "") for j in subject.iterfind(f"{_T}joints/{_T}joint"))
    for kind, labels in (("segment", info["segments"]), ("joint", info["joints"])):
        _check_unique(labels, kind, path)
    contacts = subject.find(_T + "footContactDefinition")
    if contacts is None:
        info["contact_labels"] = None
    else:
        defs = list(contacts.iterfind(_T + "contactDefinition"))
        order = []
        for i, c in enumerate(defs):
            text = c.get("index")
            index = _parse_int(text) if text is not None else i
            if index is None or not 0 <= index < len(defs):
                raise GaitDataError(
                    f"index is {_show(text)}, expected an integer 0 to {len(defs) - 1}",
                    file=path,
                    where=f"footContactDefinition: contactDefinition {_show(c.get('label', ''))}",
                )
            order.append((index, c.get("label", "")))
        order.sort()
        if len({i for i, _ in order}) != len(order):
            raise GaitDataError(
                "two contactDefinition elements share an index, expected each index once",
                file=path,
                where="footContactDefinition",
            )
        info["contact_labels"] = tuple(label for _, label in order)
        _check_unique(info["contact_labels"], "contactDefinition", path)
    return info


def read_mvnx(
    path: str | Path,
    *,
    channels: Iterable[str] = DEFAULT_CHANNELS,
    segments: Iterable[str] = LEG_SEGMENTS,
    joints: Iterable[str] | None = None,
) -> Recording:
    """Read an MVNX (or ``.mvnx.gz``) export into a :class:`Recording`.

    Parameters
    ----------
    path : str or Path
        The file; gzip-compressed files are recognised by their magic bytes.
    channels : iterable of str, default all of ``jointAngle``, ``position``,
        ``orientation``, ``footContacts``
        Per-frame blocks to keep; other blocks are skipped unparsed.
    segments : iterable of str, default :data:`gaitcli.recording.LEG_SEGMENTS`
        Segments whose ``position`` / ``orientation`` are kept.
    joints : iterable of str or None, default None
        Joints whose ``jointAngle`` triples are kept (``meta.joints`` lists
        those the file has, in file order); None keeps every joint.  The
        analysis needs only :data:`LEG_JOINTS`
        (:func:`gaitcli.io.read_recording`).

    Notes
    -----
    Every frame must hold the header's number of values in each channel read;
    only the kept values are converted to numbers (a non-number among the
    others is not noticed).  Memory: the kept arrays, 8 bytes per value and
    frame, plus one chunk of :data:`_CHUNK_FRAMES` frames of text.

    Returns
    -------
    Recording

    Raises
    ------
    GaitDataError
        One-line message naming the file, frame and field: not MVNX, wrong
        namespace, truncated, unsafe DOCTYPE, missing or malformed channel,
        non-numeric value, duplicated or decreasing frame index.
    """
    path_s = str(path)
    if not _LXML_OK:
        raise GaitUsageError(
            f"lxml {etree.__version__} resolves external entities in iterparse (CVE-2026-41066); "
            "expected lxml >= 6.1 (pip install -U lxml)"
        )
    wanted = tuple(c for c in channels if c in CHANNELS)
    keep_segments = tuple(segments)
    keep_joints = None if joints is None else frozenset(joints)
    stream = _check_prolog(open_binary(path), path_s)
    try:
        info, frames, chans, n_headers, absent = _read_frames(stream, path_s, wanted, keep_segments, keep_joints)
    except GaitDataError:
        raise
    except MemoryError:
        raise GaitDataError("out of memory while reading; expected an MVNX export that fits in memory",
                            file=path_s) from None
    finally:
        stream.close()
    if not frames:
        raise GaitDataError(
            f"<frames> holds no normal frames ({n_headers} header frames only); "
            "expected recorded data frames",
            file=path_s,
            where="frames",
        )
    return _build(path_s, info, frames, chans, keep_segments, keep_joints, absent)


def _read_frames(stream: _Guarded, path_s: str, wanted: tuple[str, ...], keep_segments: tuple[str, ...],
                 keep_joints: frozenset[str] | None):
    """The parse loop of :func:`read_mvnx`: (header info, frame indices, channels, header frames)."""
    context = etree.iterparse(
        stream,
        events=("end",),
        tag=(FRAME_TAG, FRAMES_TAG),
        resolve_entities=False,
        load_dtd=False,
        no_network=True,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    info: dict | None = None
    chans: dict[str, _Channel] = {}
    layout: _Layout | None = None
    frames = array("q")  # frame indices, 8 bytes each
    chunk_frames: list[int] = []
    chunk_chars = 0
    frame_no = -1
    n_headers = 0
    frames_elem = None
    try:
        for _, elem in context:
            parent = elem.getparent()
            if elem.tag != FRAME_TAG:
                if info is None and parent is not None:
                    _check_docinfo(elem, path_s)
                    _parse_header(_root_of(elem), path_s)  # an empty <frames/>: header errors first
                continue
            if parent is not frames_elem:
                if info is not None or parent is None or parent.tag != FRAMES_TAG:
                    raise _misplaced(parent, frames, frame_no, path_s, info is not None)
                frames_elem = parent
                _check_docinfo(elem, path_s)
                info = _parse_header(_root_of(elem), path_s)
                if parent.getparent() is None or parent.getparent().tag != _T + "subject":
                    raise GaitDataError("<frames> is not inside <subject>; expected mvnx/subject/frames",
                                        file=path_s, where="frames")
                chans = {
                    c: _Channel(c, _channel_width(c, info, path_s), _columns(c, info, keep_segments, keep_joints),
                                [], [])
                    for c in wanted
                    if not (c == "footContacts" and info["contact_labels"] is None)
                }
                layout = _Layout(chans)
            ftype = elem.get("type", "normal")
            if ftype in HEADER_FRAME_TYPES:
                n_headers += 1
                stream.gap_bytes = stream.gap_markup = 0
                stream.last = ftype
                _release(elem, parent)
                continue
            frame_no += 1
            idx_text = elem.get("index")
            if idx_text is None:
                index = frame_no
            elif idx_text.isdigit() and idx_text.isascii() and len(idx_text) < 16:
                index = int(idx_text)  # the usual case, fast
            else:
                index = _parse_int(idx_text)
            if index is None or not -MAX_INDEX <= index <= MAX_INDEX:
                raise GaitDataError(
                    f"index {_show(idx_text)} is not an integer (expected a frame number of at most "
                    f"{len(str(MAX_INDEX)) - 1} digits)",
                    file=path_s,
                    where=f"frame {frame_no}" + (f" (after frame {frames[-1]})" if frames else ""),
                )
            if frames and index <= frames[-1]:
                what = "duplicated" if index == frames[-1] else "decreasing"
                raise GaitDataError(
                    f"frame index {index} is {what} (previous {frames[-1]}); expected increasing indices",
                    file=path_s,
                    where=f"frame {index}",
                )
            if not frames:
                layout.first_frame(elem, index, chans)
            kids = list(elem.iterchildren(*layout.tags))
            if [kid.tag for kid in kids] == layout.order:  # the usual case: one pass over the children
                texts = [kid.text or "" for kid in kids]
            else:
                texts = layout.texts_by_name(elem, index, path_s)
            for text, ch in zip(texts, layout.channels):
                if len(text) > ch.max_chars:
                    raise GaitDataError(
                        f"text is {len(text)} characters long, expected {ch.width} numbers "
                        f"(at most {ch.max_chars} characters)",
                        file=path_s,
                        where=f"frame {index}: {ch.name}",
                    )
                ch.texts.append(text)
                chunk_chars += len(text)
            frames.append(index)
            chunk_frames.append(index)
            if len(chunk_frames) >= _CHUNK_FRAMES or chunk_chars > _CHUNK_CHARS:
                for ch in chans.values():
                    ch.flush(chunk_frames, path_s)
                chunk_frames = []
                chunk_chars = 0
            stream.gap_bytes = stream.gap_markup = 0
            stream.last = index
            _release(elem, parent)
    except etree.LxmlError as exc:
        raise _xml_error(exc, frames, path_s) from None
    except UnicodeError as exc:
        raise GaitDataError(
            f"text is not valid in the declared encoding ({_short(exc)}); expected UTF-8 MVNX",
            file=path_s,
            where=f"after frame {frames[-1]}" if frames else None,
        ) from None
    except (OSError, EOFError, zlib.error) as exc:
        raise _read_error(exc, path_s, frames) from None
    if info is None:
        root = getattr(context, "root", None)
        if root is not None and root.tag != _T + "mvnx":
            _parse_header(root, path_s)  # raises with the root's name and namespace
        if root is not None:
            _check_docinfo(root, path_s)
            _parse_header(root, path_s)  # missing <subject> or frameRate first
        raise GaitDataError("no <frame> elements found; expected an MVNX export", file=path_s)
    for ch in chans.values():
        ch.flush(chunk_frames, path_s)
    return info, frames, chans, n_headers, layout.absent if layout else ()


class _Layout:
    """Where a frame's wanted channels are: the first frame's order, and the channels it lacks.

    A channel missing from the first frame must be missing from every frame
    (not exported); the others must be in every frame.  A frame whose wanted
    children are exactly the first frame's, in its order, is read in one pass;
    any other is looked up by name (the first element of each name counts).
    """

    def __init__(self, chans: dict[str, _Channel]):
        #: Tags of every wanted channel (an absent one appearing later is found too).
        self.tags = [_T + name for name in chans]
        self.order: list[str] | None = None
        self.channels: list[_Channel] = []
        self.absent: tuple[str, ...] = ()
        self.first_index = 0

    def first_frame(self, elem: etree._Element, index: int, chans: dict[str, _Channel]) -> None:
        """Take the layout from the first normal frame; drop the channels it lacks from ``chans``."""
        seen = [kid.tag for kid in elem.iterchildren(*self.tags)]
        present = sorted({tag for tag in seen}, key=seen.index)
        self.absent = tuple(name for name in chans if _T + name not in present)
        for name in self.absent:
            del chans[name]
        self.channels = [chans[tag[len(_T):]] for tag in present]
        self.order = present if len(seen) == len(present) else None  # a duplicate: always by name
        self.first_index = index

    def texts_by_name(self, elem: etree._Element, index: int, path: str) -> list[str]:
        """The channels' texts of a frame found by name, or the error of a missing or unexpected channel."""
        for name in self.absent:
            if elem.find(_T + name) is not None:
                raise GaitDataError(
                    f"<{name}> appears here but not in frame {self.first_index}; expected it in every frame "
                    "or in none",
                    file=path,
                    where=f"frame {index}",
                )
        texts = []
        for ch in self.channels:
            text = elem.findtext(_T + ch.name)
            if text is None:
                raise GaitDataError(
                    f"no <{ch.name}> element, expected one in every frame",
                    file=path,
                    where=f"frame {index}",
                )
            texts.append(text)
        return texts


def _xml_error(exc: Exception, frames: list[int], path: str) -> GaitDataError:
    """lxml's parse error as a one-line message; entity problems said plainly."""
    lineno = getattr(exc, "lineno", None)
    where = f"line {lineno}" if lineno else None
    last = f" after frame {frames[-1]}" if frames else ""
    text = _short(exc)
    if "XML_PARSE_HUGE" in text or " too big" in text or " too long" in text:
        return GaitDataError(
            f"size limit exceeded{last} ({text}); refused (expected an MVNX export with text "
            "nodes and names well under 10 MB and nesting under 256 levels)",
            file=path,
            where=where,
        )
    if any(w in text.lower() for w in _ENTITY_WORDS):
        return GaitDataError(
            f"entity reference or declaration refused{last} ({text}); expected a plain MVNX export "
            "without entities",
            file=path,
            where=where,
        )
    return GaitDataError(
        f"not well-formed XML{last} ({text}); expected a complete MVNX export", file=path, where=where
    )


def _misplaced(parent, frames: list[int], frame_no: int, path: str, started: bool) -> GaitDataError:
    """A <frame> outside the (first) <frames> element."""
    name = "the document" if parent is None else f"<{etree.QName(parent).localname}>"
    if started and parent is not None and parent.tag == FRAMES_TAG:
        what = "a second <frames> block (another subject?); expected a single-subject export"
    else:
        what = f"<frame> inside {name}; expected frames only inside mvnx/subject/frames"
    where = f"after frame {frames[-1]}" if frames else f"frame {frame_no + 1}"
    return GaitDataError(what, file=path, where=where)


def _short(exc: Exception) -> str:
    return " ".join(str(exc).split())[:160]


def _channel_width(name: str, info: dict, path: str) -> int:
    if name == "jointAngle":
        if not info["joints"]:
            raise GaitDataError("no <joints> list, expected joint labels", file=path, where="subject")
        return 3 * len(info["joints"])
    if name == "footContacts":
        labels = info["contact_labels"]
        return len(labels) if labels else 0
    if not info["segments"]:
        raise GaitDataError("no <segments> list, expected segment labels", file=path, where="subject")
    return CHANNELS[name] * len(info["segments"])


def _root_of(elem: etree._Element) -> etree._Element:
    while elem.getparent() is not None:
        elem = elem.getparent()
    return elem


def _columns(name: str, info: dict, keep_segments: tuple[str, ...], keep_joints: frozenset[str] | None
             ) -> np.ndarray | None:
    """Value columns kept of a channel (None = all): the kept segments in ``keep_segments`` order, the kept
    joints in file order (:func:`_kept_joints`)."""
    if name == "jointAngle":
        if keep_joints is None:
            return None
        items = [info["joints"].index(j) for j in _kept_joints(info["joints"], keep_joints)]
    elif name in ("position", "orientation"):
        items = [info["segments"].index(s) for s in keep_segments if s in info["segments"]]
    else:
        return None
    w = CHANNELS[name]
    return np.array([i * w + j for i in items for j in range(w)], dtype=np.intp)


def _kept_joints(joints: tuple[str, ...], keep: frozenset[str] | None) -> tuple[str, ...]:
    """The joints of a file whose angles :func:`read_mvnx` keeps, in file order."""
    return joints if keep is None else tuple(j for j in joints if j in keep)


def _release(elem: etree._Element, parent: etree._Element | None) -> None:
    """Free a processed frame and everything before it (constant memory)."""
    elem.clear(keep_tail=False)
    if parent is not None:
        while elem.getprevious() is not None:
            del parent[0]


#: What a channel absent from every frame means for the analysis (note text).
ABSENT_MEANS = {
    "footContacts": "events come from a kinematic detector",
    "position": "no segment positions, so only the angle-based event detectors are available",
    "orientation": "no segment orientations, so no walking direction and only the angle-based event detectors",
    "jointAngle": "no joint angles",
}


def _build(path, info, frames, chans, keep_segments, keep_joints, absent=()) -> Recording:
    notes = []
    contact_labels = info["contact_labels"]
    if contact_labels is None:
        notes.append("no footContacts in this file (MVNX version 3 exports have none)")
    for name in absent:
        declared = " although the header has footContactDefinition" if name == "footContacts" else ""
        notes.append(f"no frame has <{name}>{declared} (channel not exported): {ABSENT_MEANS[name]}")
    rate = info["frame_rate_hz"]
    frame_index = np.asarray(frames, dtype=np.int64)
    n = frame_index.shape[0]
    joints = _kept_joints(info["joints"], keep_joints)
    joint_angles = None
    if "jointAngle" in chans:
        joint_angles = chans["jointAngle"].result(n)[0].reshape(n, len(joints), 3)
    names = [s for s in keep_segments if s in info["segments"]]
    positions: dict[str, np.ndarray] = {}
    orientations: dict[str, np.ndarray] = {}
    if "position" in chans:
        positions = dict(zip(names, chans["position"].result(n, 3)))
    if "orientation" in chans:
        orientations = dict(zip(names, chans["orientation"].result(n, 4)))
    contacts = None
    if "footContacts" in chans:
        vals = chans["footContacts"].result(n)[0]
        contacts = {label: vals[:, i] > 0.5 for i, label in enumerate(contact_labels)}
    meta = RecordingMeta(
        source_format="mvnx",
        version=info["version"],
        frame_rate_hz=rate,
        subject_label=info["subject_label"],
        configuration=info["configuration"],
        segments=info["segments"],
        joints=joints,
        contact_labels=contact_labels,
        points=info["points"],
        app_version=info["app_version"],
        app_build=info["app_build"],
        notes=tuple(notes),
    )
    return Recording(
        path=path,
        meta=meta,
        frame_index=frame_index,
        time_s=frame_index / rate,
        joint_angles=joint_angles,
        positions=positions,
        orientations=orientations,
        contacts=contacts,
    )
