"""The UDP side of ``gait live``: a receiving thread, the session loop and the terminal view.

A thread does nothing but read the socket into a queue, so datagrams are not
lost in the kernel while a cycle is being scored; the main thread feeds the
session, prints the rows and redraws the view.  Only the address the user
gives is bound (default 127.0.0.1); nothing is sent.
"""

from __future__ import annotations

import contextlib
import queue
import re
import signal
import socket
import threading
import time
from typing import Callable

from rich.console import Console, Group
from rich.table import Table
from rich.text import Text

from gaitcli.errors import GaitUsageError
from gaitcli.stream._live import LiveSession

#: Kernel receive buffer asked for (Linux caps it at net.core.rmem_max).
RCVBUF = 4 << 20
_BARS = "▁▂▃▄▅▆▇█"


def open_socket(bind: str, port: int) -> socket.socket:
    """A UDP socket bound to ``bind:port``.

    Raises
    ------
    GaitUsageError
        The address cannot be bound (in use, not local, bad name).
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
    try:
        sock.bind((bind, port))
    except OSError as exc:
        sock.close()
        raise GaitUsageError(f"cannot listen on {bind}:{port}: {exc.strerror or exc}") from None
    sock.settimeout(0.1)
    return sock


def _reader(sock: socket.socket, out: queue.Queue, stop: threading.Event, dropped: list[int],
            latest: list[float | None]) -> None:
    while not stop.is_set():
        try:
            data = sock.recv(65535)
        except socket.timeout:
            continue
        except OSError:
            return
        latest[0] = time.perf_counter()
        try:
            out.put_nowait((time.perf_counter(), data))
        except queue.Full:
            dropped[0] += 1


class Scorer:
    """Scores a session's completed cycles on a worker thread (``LiveOptions.defer_scoring``).

    One job at a time; the cycles that complete while a job runs are scored
    together in the next one, so the session keeps up with the stream
    however long scoring takes.
    """

    def __init__(self, session: LiveSession):
        self.session = session
        self.jobs: queue.Queue = queue.Queue()
        self.done: queue.Queue = queue.Queue()
        self.busy = False
        self.thread = threading.Thread(target=self._work, daemon=True)
        self.thread.start()

    def _work(self) -> None:
        while (job := self.jobs.get()) is not None:
            try:
                self.done.put((job, self.session.run_job(job)))
            except BaseException as exc:  # handed to the main thread, which raises it
                self.done.put((job, exc))

    def _collect(self, job, rows) -> list[dict]:
        self.busy = False
        if isinstance(rows, BaseException):
            raise rows
        return self.session.finish_job(job, rows)

    def poll(self) -> list[dict]:
        """Rows of a finished job, and the next job started; never blocks."""
        out = []
        while not self.done.empty():
            out += self._collect(*self.done.get())
        if not self.busy and (job := self.session.take_job()) is not None:
            self.busy = True
            self.jobs.put(job)
        return out

    def drain(self) -> list[dict]:
        """Score everything still waiting (end of the session), then stop the thread."""
        out = self.poll()
        while self.busy:
            out += self._collect(*self.done.get())
            out += self.poll()
        self.jobs.put(None)
        self.thread.join()
        return out


def run_session(session: LiveSession, sock: socket.socket, *, emit: Callable[[dict, float], None],
                duration_s: float | None = None, idle_timeout_s: float | None = None,
                console: Console | None = None, max_queue: int = 200_000) -> bool:
    """Receive until ``duration_s`` / ``idle_timeout_s`` / Ctrl-C; returns True when interrupted.

    The idle clock starts with the first datagram (a session may be started
    before MVN streams); ``duration_s`` counts from the start.

    ``emit(row, arrival)`` is called for every row, with the arrival time
    (``time.perf_counter``) of the datagram that completed it.  The session is
    finished (last cycles analysed) before returning.
    """
    main = threading.current_thread() is threading.main_thread()
    # Ctrl-C (SIGINT) ends the session cleanly even when the process was started with SIGINT ignored, as a
    # background job of a non-interactive shell (`gait live ... &` in a script) is
    default_int = signal.signal(signal.SIGINT, signal.default_int_handler) if main else None
    inbox: queue.Queue = queue.Queue(maxsize=max_queue)
    stop = threading.Event()
    overflow = [0]
    start = time.perf_counter()
    latest: list[float | None] = [None]  # the idle clock starts with the first datagram
    thread = threading.Thread(target=_reader, args=(sock, inbox, stop, overflow, latest), daemon=True)
    thread.start()
    interrupted = False
    live = None
    if console is not None and console.is_terminal:
        from rich.live import Live

        live = Live(render(session), console=console, refresh_per_second=4, transient=False,
                    redirect_stdout=False, redirect_stderr=False)  # stdout carries the JSON rows
        live.start()
    shown = 0.0
    scorer = Scorer(session) if session.options.defer_scoring else None
    try:
        while True:
            now = time.perf_counter()
            if duration_s is not None and now - start >= duration_s:
                break
            try:
                arrival, data = inbox.get(timeout=0.05)
            except queue.Empty:
                arrival, data = now, None
            if data is not None:
                for row in session.feed(data):
                    emit(row, arrival)
            if scorer is not None:
                for row in scorer.poll():
                    emit(row, time.perf_counter())
            if live is not None and now - shown > 0.25:
                live.update(render(session))
                shown = now
            if data is None and idle_timeout_s is not None and latest[0] is not None \
                    and time.perf_counter() - latest[0] >= idle_timeout_s:
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if main:  # a second Ctrl-C must not cut the cleanup short
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            stop.set()
            thread.join()
            while not inbox.empty():  # what arrived before the end still counts
                arrival, data = inbox.get_nowait()
                for row in session.feed(data):
                    emit(row, arrival)
            end = time.perf_counter()
            for row in session.finish():
                emit(row, end)
            if scorer is not None:
                for row in scorer.drain():
                    emit(row, time.perf_counter())
            session.assembler.stats.rejected["queue_overflow"] += overflow[0]
            if live is not None:
                live.update(render(session))
                live.stop()
        finally:
            if main:
                signal.signal(signal.SIGINT, default_int)
    return interrupted


def sparkline(values) -> str:
    """APD trend as block characters (log scale, latest on the right)."""
    import math

    vals = [math.log(v) for v in values if v and v > 0]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    span = hi - lo or 1.0
    return "".join(_BARS[min(len(_BARS) - 1, round((v - lo) / span * (len(_BARS) - 1) + 1e-9))] for v in vals[-40:])


def status(note: str | None) -> str:
    """A short word for a leg that has no score yet."""
    if not note:
        return "waiting"
    few = re.match(r"phase \d+ has (\d+) accepted cycles; the APD needs at least (\d+)", note)
    if few:
        return f"waiting ({few[1]} of {few[2]} cycles)"
    if "than every walk of the healthy reference" in note:
        return "outside the reference's speeds"
    return note[:32]


def render(session: LiveSession) -> Group:
    """The live view: per leg the APD trend and last cycle, then stream health."""
    legs = Table(title=f"gait live: {session.options.subject} (window {session.options.window or 'all'} cycles)",
                 expand=False)
    for col in ("leg", "cycles", "cadence", "last APD", "95% CI", "label", "trend (log APD)"):
        legs.add_column(col, no_wrap=True)
    for side, st in session.legs.items():
        last = st.last or {}
        apd, ci = last.get("apd"), last.get("apd_ci")
        label = last.get("label") or status(last.get("note"))
        style = "red" if label == "abnormal" else "green" if label == "normal" else "dim"
        legs.add_row(side, f"{st.accepted}/{st.cycles}",
                     f"{last['cadence_spm']:.0f} spm" if last.get("cadence_spm") else "",
                     f"{apd:.3g}" if apd is not None else "-", f"{ci[0]:.2g}-{ci[1]:.2g}" if ci else "",
                     Text(label, style=style), sparkline(st.apd_trend))
    s = session.assembler.stats
    b = session.buffer.stats if session.buffer else None
    seen = s.frames + s.lost_frames
    health = (f"stream {session.rate_hz or '?'} Hz  frames {s.frames}  lost {s.lost_frames}"
              f" ({100.0 * s.lost_frames / seen:.1f} %)" if seen else "stream: waiting for datagrams")
    if b is not None:
        health += f"  flexion from pose {b.flexion_from_pose}  interpolated {b.filled_flexion}  dropped {b.dropped}"
    bad = sum(s.rejected.values())
    health += f"  late {s.late}  bad datagrams {bad}  other avatars {sum(s.other_avatars.values())}"
    parts = [legs, Text(health)]
    parts += [Text(f"note: {n}", style="yellow") for n in session.notes]
    return Group(*parts)


def run_live(model_path, options, *, bind: str, port: int, record=None, duration_s: float | None = None,
             idle_timeout_s: float | None = None, console: Console | None = None,
             write_line: Callable[[str], None] = print,
             on_ready: Callable[[str], None] = lambda note: None) -> tuple[dict, bool]:
    """``gait live``: load the model, listen, score, and write the ``--record`` file at the end.

    Returns the session summary and whether the session was interrupted by Ctrl-C.
    """
    import json
    import os
    import tempfile
    from dataclasses import replace
    from pathlib import Path

    from gaitcli.modelfile import jsonable
    from gaitcli.stream._pipeline import load_pipeline
    from gaitcli.stream._record import write_record

    pipeline = load_pipeline(model_path)
    source = str(Path(record).resolve()) if record else f"udp://{bind}:{port}"
    options = replace(options, source=source)
    spool = None
    if record:
        try:
            Path(record).parent.mkdir(parents=True, exist_ok=True)
            fd, spool = tempfile.mkstemp(prefix=f".{Path(record).name}.", suffix=".spool", dir=Path(record).parent)
        except OSError as exc:
            raise GaitUsageError(f"cannot write the record here: {exc.strerror or exc}", file=str(record)) from None
        os.close(fd)
    try:
        with open(spool, "wb") if spool else contextlib.nullcontext() as fh:
            session = LiveSession(pipeline, options, spool=fh)
            with open_socket(bind, port) as sock:
                on_ready(f"listening on {bind}:{port} for avatar {options.avatar}")
                for note in session.notes:
                    on_ready(note)
                interrupted = run_session(
                    session, sock, emit=lambda row, _: write_line(json.dumps(jsonable(row))),
                    duration_s=duration_s, idle_timeout_s=idle_timeout_s, console=console)
        summary = session.summary()
        if record:
            main = threading.current_thread() is threading.main_thread()
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None  # a 2nd Ctrl-C waits
            try:
                n = write_record(spool, record, rate_hz=session.rate_hz, subject=options.subject,
                                 points=session.lengths) if session.rate_hz else 0
            finally:
                if previous is not None:
                    signal.signal(signal.SIGINT, previous)
            summary["record"] = {"path": str(record), "frames": n}
        write_line(json.dumps(jsonable(summary)))
        return summary, interrupted
    finally:
        if spool:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(spool)
