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
entities is refused before parsing.
"""

from __future__ import annotations

import gzip
import io
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterable

import numpy as np
from lxml import etree

from gaitcli.errors import GaitDataError
from gaitcli.recording import LEG_SEGMENTS, Recording, RecordingMeta

NS = "http://www.xsens.com/mvn/mvnx"
_T = "{" + NS + "}"
FRAME_TAG = _T + "frame"
HEADER_FRAME_TYPES = frozenset({"identity", "tpose", "tpose-isb", "npose"})

#: Per-frame channels this reader understands and their values per item.
CHANNELS = {"jointAngle": 3, "position": 3, "orientation": 4, "footContacts": 1}
DEFAULT_CHANNELS = tuple(CHANNELS)

_PROLOG_BYTES = 1 << 16
_COMMENT = re.compile(rb"<!--.*?-->", re.DOTALL)
_CHUNK_FRAMES = 512


def open_binary(path: str | Path) -> BinaryIO:
    """Open a file for reading bytes, transparently gunzipping ``*.gz``."""
    path = Path(path)
    try:
        raw = path.open("rb")
    except OSError as exc:
        raise GaitDataError(f"cannot open: {exc.strerror or exc}", file=str(path)) from exc
    head = raw.read(2)
    raw.seek(0)
    if head == b"\x1f\x8b":
        return gzip.GzipFile(fileobj=raw, mode="rb")  # type: ignore[return-value]
    return raw


def _check_prolog(stream: BinaryIO, path: str) -> BinaryIO:
    """Refuse a DOCTYPE that declares entities; return a stream positioned at 0."""
    try:
        head = stream.read(_PROLOG_BYTES)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise GaitDataError(f"cannot read: {exc}", file=path) from exc
    visible = _COMMENT.sub(b"", head)
    if b"<!DOCTYPE" in visible:
        doctype = visible[visible.index(b"<!DOCTYPE"):]
        if b"<!ENTITY" in doctype or re.search(rb"<!DOCTYPE[^>\[]*(SYSTEM|PUBLIC)", doctype):
            raise GaitDataError(
                "DOCTYPE declares entities or an external DTD; refused for safety "
                "(expected a plain MVNX export)",
                file=path,
                where="prolog",
            )
    return _Prefixed(head, stream)  # type: ignore[return-value]


class _Prefixed(io.RawIOBase):
    """A read-only stream: ``prefix`` bytes followed by the rest of ``stream``."""

    def __init__(self, prefix: bytes, stream: BinaryIO):
        self._prefix = prefix
        self._stream = stream

    def readable(self) -> bool:
        return True

    def read(self, size: int = -1) -> bytes:
        if self._prefix:
            if size < 0 or size >= len(self._prefix):
                out, self._prefix = self._prefix, b""
                if size < 0:
                    return out + self._stream.read()
                return out + self._stream.read(size - len(out))
            out, self._prefix = self._prefix[:size], self._prefix[size:]
            return out
        return self._stream.read(size)

    def close(self) -> None:
        self._stream.close()
        super().close()


@dataclass
class _Channel:
    """Collects one per-frame channel as raw text, converted to floats in chunks.

    ``columns`` selects the values kept (e.g. only the leg segments of a
    23-segment block); ``width`` is the number of values every frame must have.
    """

    name: str
    width: int
    columns: np.ndarray | None
    texts: list
    arrays: list

    def flush(self, frames: list[int], path: str) -> None:
        if not self.texts:
            return
        try:
            arr = np.loadtxt(self.texts, dtype=float, ndmin=2, comments=None)
        except ValueError:
            arr = None
        if arr is None or arr.shape != (len(self.texts), self.width):
            raise self._diagnose(frames, path)
        self.arrays.append(arr if self.columns is None else arr[:, self.columns])
        self.texts = []

    def _diagnose(self, frames: list[int], path: str) -> GaitDataError:
        """The one-line error about the first bad frame of the chunk."""
        for text, frame in zip(self.texts, frames):
            values = text.split()
            if len(values) != self.width:
                return GaitDataError(
                    f"expected {self.width} numbers, found {len(values)}",
                    file=path,
                    where=f"frame {frame}: {self.name}",
                )
            bad = next((t for t in values if not _is_float(t)), None)
            if bad is not None:
                return GaitDataError(
                    f"non-numeric value {bad[:20]!r}, expected a number",
                    file=path,
                    where=f"frame {frame}: {self.name}",
                )
        return GaitDataError("values could not be read as numbers", file=path, where=self.name)

    def result(self) -> np.ndarray:
        width = self.width if self.columns is None else self.columns.size
        out = np.concatenate(self.arrays) if self.arrays else np.empty((0, width))
        self.arrays = []
        return out


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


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
    try:
        rate_hz = float(rate)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GaitDataError(
            f"frameRate is {rate!r}, expected a positive number", file=path, where="subject"
        ) from None
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise GaitDataError(
            f"frameRate is {rate!r}, expected a positive number", file=path, where="subject"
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
                    seg_points[point.get("label", "")] = np.array(pos.text.split(), dtype=float)
                except ValueError:
                    raise GaitDataError(
                        f"point offset {pos.text.strip()[:40]!r} is not 3 numbers",
                        file=path,
                        where=f"segment {label}: point {point.get('label')}",
                    ) from None
        points[label] = seg_points
    info["segments"] = tuple(segments)
    info["points"] = points
    info["joints"] = tuple(j.get("label", "") for j in subject.iterfind(f"{_T}joints/{_T}joint"))
    contacts = subject.find(_T + "footContactDefinition")
    if contacts is None:
        info["contact_labels"] = None
    else:
        defs = sorted(
            (int(c.get("index", i)), c.get("label", ""))
            for i, c in enumerate(contacts.iterfind(_T + "contactDefinition"))
        )
        info["contact_labels"] = tuple(label for _, label in defs)
    return info


def read_mvnx(
    path: str | Path,
    *,
    channels: Iterable[str] = DEFAULT_CHANNELS,
    segments: Iterable[str] = LEG_SEGMENTS,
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
    wanted = tuple(c for c in channels if c in CHANNELS)
    keep_segments = tuple(segments)
    stream = _check_prolog(open_binary(path), path_s)
    context = etree.iterparse(
        stream,
        events=("end",),
        tag=(FRAME_TAG, _T + "frames"),
        resolve_entities=False,
        load_dtd=False,
        no_network=True,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    info: dict | None = None
    chans: dict[str, _Channel] = {}
    lookups: list[tuple[str, str]] = []
    frames: list[int] = []
    chunk_frames: list[int] = []
    seg_index: list[int] = []
    frame_no = -1
    try:
        for _, elem in context:
            if elem.tag != FRAME_TAG:
                continue
            if info is None:
                info = _parse_header(_root_of(elem), path_s)
                seg_index = [info["segments"].index(s) for s in keep_segments if s in info["segments"]]
                chans = {
                    c: _Channel(c, _channel_width(c, info, path_s), _columns(c, seg_index), [], [])
                    for c in wanted
                    if not (c == "footContacts" and info["contact_labels"] is None)
                }
                lookups = [(c, _T + c) for c in chans]
            ftype = elem.get("type", "normal")
            if ftype in HEADER_FRAME_TYPES:
                _release(elem)
                continue
            frame_no += 1
            idx_text = elem.get("index")
            try:
                index = int(idx_text) if idx_text is not None else frame_no
            except ValueError:
                raise GaitDataError(
                    f"index {idx_text!r} is not an integer", file=path_s, where=f"frame {frame_no}"
                ) from None
            if frames and index <= frames[-1]:
                what = "duplicated" if index == frames[-1] else "decreasing"
                raise GaitDataError(
                    f"frame index {index} is {what} (previous {frames[-1]}); expected increasing indices",
                    file=path_s,
                    where=f"frame {index}",
                )
            for name, tag in lookups:
                text = elem.findtext(tag)
                if text is None:
                    raise GaitDataError(
                        f"no <{name}> element, expected one in every frame",
                        file=path_s,
                        where=f"frame {index}",
                    )
                chans[name].texts.append(text)
            frames.append(index)
            chunk_frames.append(index)
            if len(chunk_frames) >= _CHUNK_FRAMES:
                for ch in chans.values():
                    ch.flush(chunk_frames, path_s)
                chunk_frames = []
            _release(elem)
    except etree.XMLSyntaxError as exc:
        where = f"line {exc.lineno}" if getattr(exc, "lineno", None) else None
        last = f" after frame {frames[-1]}" if frames else ""
        raise GaitDataError(
            f"not well-formed XML{last} ({_short(exc)}); expected a complete MVNX export",
            file=path_s,
            where=where,
        ) from None
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise GaitDataError(f"cannot read ({exc}); file truncated or corrupt", file=path_s) from None
    finally:
        stream.close()
    if info is None:
        root = getattr(context, "root", None)
        if root is not None and root.tag != _T + "mvnx":
            _parse_header(root, path_s)  # raises with the root's name and namespace
        raise GaitDataError("no <frame> elements found; expected an MVNX export", file=path_s)
    for ch in chans.values():
        ch.flush(chunk_frames, path_s)
    return _build(path_s, info, frames, chans, keep_segments)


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


def _columns(name: str, seg_index: list[int]) -> np.ndarray | None:
    """Value columns of the kept segments for per-segment channels (None = all)."""
    if name not in ("position", "orientation"):
        return None
    w = CHANNELS[name]
    return np.array([i * w + j for i in seg_index for j in range(w)], dtype=np.intp)


def _release(elem: etree._Element) -> None:
    """Free a processed frame and everything before it (constant memory)."""
    elem.clear(keep_tail=False)
    parent = elem.getparent()
    if parent is not None:
        while elem.getprevious() is not None:
            del parent[0]


def _build(path, info, frames, chans, keep_segments) -> Recording:
    notes = []
    contact_labels = info["contact_labels"]
    if contact_labels is None:
        notes.append("no footContacts in this file (MVNX version 3 exports have none)")
    rate = info["frame_rate_hz"]
    frame_index = np.asarray(frames, dtype=np.int64)
    n = frame_index.shape[0]
    joint_angles = None
    if "jointAngle" in chans:
        joint_angles = chans["jointAngle"].result().reshape(n, len(info["joints"]), 3)
    names = [s for s in keep_segments if s in info["segments"]]
    positions: dict[str, np.ndarray] = {}
    orientations: dict[str, np.ndarray] = {}
    if "position" in chans:
        pos = chans["position"].result().reshape(n, len(names), 3)
        positions = {s: pos[:, i, :].copy() for i, s in enumerate(names)}
    if "orientation" in chans:
        ori = chans["orientation"].result().reshape(n, len(names), 4)
        orientations = {s: ori[:, i, :].copy() for i, s in enumerate(names)}
    contacts = None
    if "footContacts" in chans:
        vals = chans["footContacts"].result()
        contacts = {label: vals[:, i] > 0.5 for i, label in enumerate(contact_labels)}
    meta = RecordingMeta(
        source_format="mvnx",
        version=info["version"],
        frame_rate_hz=rate,
        subject_label=info["subject_label"],
        configuration=info["configuration"],
        segments=info["segments"],
        joints=info["joints"],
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
