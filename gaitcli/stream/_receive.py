"""The UDP side of ``gait live``: the receive loop, the scoring thread and the terminal view.

The main thread reads the socket itself, without a thread of its own: it
waits for a datagram, reads everything that has arrived, feeds it to the
session, and then gives the stream ``batch_s`` (10 ms) to gather the next
datagrams before reading again, or less when the session's next analysis is
due sooner (:meth:`LiveSession.seconds_to_analysis`), so a cycle's row does not
wait for the batch.  The work is done in about a hundred pieces a second
instead of one per datagram (at 240 Hz full body, 720 datagrams a second:
with a reader thread and a queue the process took 15-18 % of a core, now
8-10 %; README "Live scoring").  Scoring runs on a worker thread, so the main
thread is never busy for longer than one analysis of the history window (a
few milliseconds) and the kernel's receive buffer (a fraction of a second on
Linux defaults) does not overflow.  Only the address the user gives is bound (default 127.0.0.1);
nothing is sent.
"""

from __future__ import annotations

import contextlib
import queue
import re
import select
import signal
import socket
import threading
import time
from collections import deque
from typing import Callable

from rich.console import Console, Group
from rich.table import Table
from rich.text import Text

from gaitcli.errors import GaitUsageError
from gaitcli.stream._live import LiveSession

#: Kernel receive buffer asked for (Linux caps it at net.core.rmem_max).
RCVBUF = 4 << 20
#: Stream time gathered between two reads of the socket (s): adds at most this to a row's latency.
BATCH_S = 0.01
_BARS = "▁▂▃▄▅▆▇█"


def open_socket(bind: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to ``bind:port``.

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
    sock.setblocking(False)
    return sock


def _drain(sock: socket.socket, into: deque, limit: int) -> int:
    """Append every datagram waiting in the socket to ``into`` (at most ``limit`` held); returns those dropped."""
    dropped = 0
    while True:
        try:
            data = sock.recv(65535)
        except (BlockingIOError, InterruptedError):
            return dropped
        except OSError:  # e.g. ICMP errors reported on the socket; the next read goes on
            return dropped
        if len(into) < limit:
            into.append(data)
        else:
            dropped += 1


class Scorer:
    """Scores a session's completed cycles on a worker thread (``LiveOptions.defer_scoring``).

    One job at a time.  By default the cycles that complete while a job runs
    are scored together in the next one, so the session keeps up with the
    stream however long scoring takes; with ``single`` each cycle is scored
    with its own window and :attr:`holding` asks the caller to feed no more
    datagrams until it is done (``gait live --every-cycle``).  :attr:`wakeup`
    becomes readable when a job finishes (for ``select``).
    """

    def __init__(self, session: LiveSession, single: bool = False):
        self.session = session
        self.single = single
        self.jobs: queue.Queue = queue.Queue()
        self.done: queue.Queue = queue.Queue()
        self.busy = False
        self.wakeup, self._notify = socket.socketpair()
        self.wakeup.setblocking(False)
        self.thread = threading.Thread(target=self._work, daemon=True)
        self.thread.start()

    def _work(self) -> None:
        while (job := self.jobs.get()) is not None:
            try:
                self.done.put((job, self.session.run_job(job)))
            except BaseException as exc:  # handed to the main thread, which raises it
                self.done.put((job, exc))
            self._notify.send(b"x")

    def _collect(self, job, rows) -> list[dict]:
        self.busy = False
        if isinstance(rows, BaseException):
            raise rows
        return self.session.finish_job(job, rows)

    @property
    def holding(self) -> bool:
        """With ``single``: a cycle waits for its score, so no datagram should be fed now."""
        return self.single and self.session.waiting

    def poll(self) -> list[dict]:
        """Rows of a finished job, and the next job started; never blocks."""
        with contextlib.suppress(BlockingIOError):
            self.wakeup.recv(4096)
        out = []
        while not self.done.empty():
            out += self._collect(*self.done.get())
        if not self.busy and (job := self.session.take_job(self.single)) is not None:
            self.busy = True
            self.jobs.put(job)
        return out

    def wait(self) -> list[dict]:
        """Rows of the running job once it is done (and the next job started); [] when idle."""
        out = self._collect(*self.done.get()) if self.busy else []
        return out + self.poll()

    def drain(self) -> list[dict]:
        """Score everything still waiting (end of the session), then stop the thread."""
        out = self.poll()
        while self.busy:
            out += self.wait()
        self.jobs.put(None)
        self.thread.join()
        self.wakeup.close()
        self._notify.close()
        return out


def run_session(session: LiveSession, sock: socket.socket, *, emit: Callable[[dict], None],
                duration_s: float | None = None, idle_timeout_s: float | None = None,
                console: Console | None = None, every_cycle: bool = False, batch_s: float = BATCH_S,
                max_backlog: int = 200_000) -> bool:
    """Receive until ``duration_s`` / ``idle_timeout_s`` / Ctrl-C; returns True when interrupted.

    ``session`` must have ``defer_scoring``; rows are scored on a
    :class:`Scorer` thread (with ``every_cycle`` each cycle with its own
    window, the datagrams that arrive meanwhile held back; at most
    ``max_backlog``, the rest counted as ``queue_overflow``).  The idle clock
    starts with the first datagram (a session may be started before MVN
    streams); ``duration_s`` counts from the start.  ``emit(row)`` is called
    for every row.  The session is finished (last cycles analysed and scored)
    before returning.
    """
    if not session.options.defer_scoring:
        raise ValueError("run_session scores on a worker thread: the session needs defer_scoring")
    main = threading.current_thread() is threading.main_thread()
    # Ctrl-C (SIGINT) ends the session cleanly even when the process was started with SIGINT ignored, as a
    # background job of a non-interactive shell (`gait live ... &` in a script) is
    default_int = signal.signal(signal.SIGINT, signal.default_int_handler) if main else None
    scorer = Scorer(session, single=every_cycle)
    backlog: deque = deque()
    overflow = 0
    start = time.perf_counter()
    latest: float | None = None  # the idle clock starts with the first datagram
    next_read = start
    interrupted = False
    live = None
    if console is not None and console.is_terminal:
        from rich.live import Live

        live = Live(render(session), console=console, refresh_per_second=4, transient=False,
                    redirect_stdout=False, redirect_stderr=False)  # stdout carries the JSON rows
        live.start()
    shown = 0.0

    def pump() -> None:
        """Feed the backlog as far as the scorer allows; emit what is done."""
        for row in scorer.poll():
            emit(row)
        while backlog and not scorer.holding:  # (holding: a completed cycle waits, with every_cycle)
            for row in session.feed(backlog.popleft()):
                emit(row)
        for row in scorer.poll():  # start scoring what the datagrams completed
            emit(row)

    try:
        while True:
            now = time.perf_counter()
            if duration_s is not None and now - start >= duration_s:
                break
            reading = now >= next_read  # otherwise the stream gathers the next batch; only a score wakes us
            ready, _, _ = select.select([sock, scorer.wakeup] if reading else [scorer.wakeup], [], [],
                                        0.05 if reading else next_read - now)
            if sock in ready:
                latest = time.perf_counter()
                overflow += _drain(sock, backlog, max_backlog)
            pump()
            if sock in ready:  # gather the next datagrams, but never past the next analysis's frame
                due = session.seconds_to_analysis()
                next_read = latest + (batch_s if due is None else min(batch_s, max(due, 0.0)))
            if live is not None and now - shown > 0.25:
                live.update(render(session))
                shown = now
            if reading and sock not in ready and idle_timeout_s is not None and latest is not None \
                    and time.perf_counter() - latest >= idle_timeout_s:
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if main:  # a second Ctrl-C must not cut the cleanup short
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            overflow += _drain(sock, backlog, max_backlog)  # what arrived before the end still counts
            pump()
            while backlog:
                for row in scorer.wait():
                    emit(row)
                pump()
            for row in session.finish():
                emit(row)
            for row in scorer.drain():
                emit(row)
            session.assembler.stats.rejected["queue_overflow"] += overflow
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
             idle_timeout_s: float | None = None, console: Console | None = None, every_cycle: bool = False,
             write_line: Callable[[str], None] = print,
             on_ready: Callable[[str], None] = lambda note: None) -> tuple[dict, bool]:
    """``gait live``: load the model, listen, score, and write the ``--record`` file at the end.

    ``options.defer_scoring`` is set (scoring runs on the :class:`Scorer` thread);
    ``every_cycle`` scores each cycle with its own window (:func:`run_session`).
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
    options = replace(options, source=source, defer_scoring=True)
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
                    session, sock, emit=lambda row: write_line(json.dumps(jsonable(row))), duration_s=duration_s,
                    idle_timeout_s=idle_timeout_s, console=console, every_cycle=every_cycle)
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
