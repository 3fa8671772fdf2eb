"""``gait stream``: an MVNX recording replayed as MVN real-time datagrams (the protocol simulator).

Each frame becomes a type 02 datagram (segment positions and quaternions,
Z up, metres), a type 20 datagram (the MVNX ``jointAngle`` triple of every
joint, degrees, with the joint's parent and child point IDs) and a type 25
time code.  :func:`impair` drops and reorders datagrams at random (seeded) to
test receivers against what real networks do.  Datagrams go only to the
address given (default ``127.0.0.1:9763``).
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from gaitcli.errors import GaitUsageError
from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.recording import Recording
from gaitcli.stream._frames import joint_point_ids
from gaitcli.stream._protocol import DEFAULT_PORT, JOINT_ANGLES, MAX_PAYLOAD, POSE, encode_items, encode_timecode


def read_for_stream(path: str | Path) -> Recording:
    """Read an MVNX file or MVN Excel export with every body segment (``gait score`` reads only the legs')."""
    if str(path).lower().endswith((".c3d", ".c3d.gz")):
        raise GaitUsageError("gait stream replays MVN recordings (.mvnx, .mvnx.gz, .xlsx); C3D has no MVN pose",
                             file=str(path))
    from gaitcli.io.mvn_excel import is_mvn_export, read_mvn_excel
    from gaitcli.io.mvnx import read_mvnx

    if is_mvn_export(path):
        return read_mvn_excel(path, segments=SEGMENTS, joints=None)

    return read_mvnx(path, segments=SEGMENTS)


def frame_datagrams(rec: Recording, *, avatar: int = 0, max_payload: int = MAX_PAYLOAD,
                    timecode: bool = True) -> Iterator[list[bytes]]:
    """The datagrams of each frame of ``rec``, frame by frame (sample counter = MVNX frame index)."""
    rate = rec.meta.frame_rate_hz
    segs = [s for s in SEGMENTS if s in rec.positions and s in rec.orientations]
    seg_ids = np.array([SEGMENTS.index(s) + 1 for s in segs])
    pos = np.stack([rec.positions[s] for s in segs], axis=1) if segs else None
    quat = np.stack([rec.orientations[s] for s in segs], axis=1) if segs else None
    joints = [j for j in JOINTS if rec.joint_angles is not None and j in rec.meta.joints]
    cols = [rec.meta.joints.index(j) for j in joints]
    pids = joint_point_ids(rec.meta.points)[[list(JOINTS).index(j) for j in joints]]
    for i, index in enumerate(rec.frame_index):
        sample, ms = int(index), int(np.floor(index * 1000.0 / rate + 0.5))
        out = []
        if pos is not None:
            out += encode_items(POSE, sample, ms, seg_ids, np.concatenate([pos[i], quat[i]], axis=1),
                                character=avatar, max_payload=max_payload)
        if joints:
            out += encode_items(JOINT_ANGLES, sample, ms, pids, rec.joint_angles[i, cols], character=avatar,
                                max_payload=max_payload)
        if timecode:
            out.append(encode_timecode(sample, ms, character=avatar))
        yield out


def impair(frames: Iterable[list[bytes]], *, loss: float = 0.0, reorder: float = 0.0, max_delay: int = 8,
           seed: int = 0) -> Iterator[list[bytes]]:
    """Drop each datagram with probability ``loss``; delay a share ``reorder`` by 1..``max_delay`` datagrams.

    Yields per frame the datagrams to send at that frame's time (delayed ones
    go out with a later frame).
    """
    rng = np.random.default_rng(seed)
    held: list[tuple[int, bytes]] = []
    count = 0
    for datagrams in frames:
        out = []
        for d in datagrams:
            count += 1
            if rng.random() < loss:
                continue
            if rng.random() < reorder:
                held.append((count + int(rng.integers(1, max_delay + 1)), d))
                continue
            out.append(d)
            due = [h for h in held if h[0] <= count]
            held = [h for h in held if h[0] > count]
            out += [d for _, d in due]
        yield out
    if held:
        yield [d for _, d in held]


def parse_address(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` (default port 9763)."""
    host, _, port = text.rpartition(":") if ":" in text else (text, "", str(DEFAULT_PORT))
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not host or not 0 < number < 65536:
        raise GaitUsageError(f"address {text!r}; expected HOST:PORT, e.g. 127.0.0.1:{DEFAULT_PORT}")
    try:
        socket.getaddrinfo(host, number, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as exc:
        raise GaitUsageError(f"address {text!r}: cannot resolve {host!r} ({exc.strerror or exc})") from None
    return host, number


@dataclass(frozen=True)
class ReplayResult:
    """What a replay sent."""

    frames: int
    datagrams: int
    bytes: int
    seconds: float


def send(frames: Iterable[list[bytes]], address: tuple[str, int], *, rate_hz: float, speed: float | None = 1.0) -> ReplayResult:
    """Send each frame's datagrams to ``address``, paced at ``rate_hz x speed`` frames per second (None: at once)."""
    t0 = time.perf_counter()
    n_frames = n_dgrams = n_bytes = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect(address)  # one destination; errors (no route) surface once, not per datagram
        for i, datagrams in enumerate(frames):
            if speed:
                delay = t0 + i / (rate_hz * speed) - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            for d in datagrams:
                try:
                    sock.send(d)
                except ConnectionRefusedError:  # nobody listening yet: UDP goes on, as MVN's streamer does
                    pass
                n_dgrams += 1
                n_bytes += len(d)
            n_frames += 1
    return ReplayResult(n_frames, n_dgrams, n_bytes, time.perf_counter() - t0)
