"""The ``gait`` command line: argument parsing and printing only.

Exit codes: 0 ok, 1 input or data error, 2 usage error (130 on Ctrl-C).
Errors are one line on stderr, ``gait: error: <file>: <where>: <what>``;
``gait --debug ...`` shows the traceback instead.  Data goes to stdout,
progress and messages to stderr.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import functools
import math
import os
import signal
import sys
import warnings
from enum import Enum
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from gaitcli import __version__
from gaitcli.errors import GaitDataError, GaitError, GaitUsageError
from gaitcli.settings import CYCLE_S, EVENT_OFFSET_FRAMES, MIN_PHASE_CYCLES, SG_ORDER, SG_WINDOW_S, Range


class OneLineGroup(typer.core.TyperGroup):
    """The command group: every usage error (click's own parsing included) is one line on stderr, exit 2."""

    def main(self, *args, standalone_mode: bool = True, **kwargs):
        try:
            code = super().main(*args, standalone_mode=False, **kwargs)
        except typer.TyperException as exc:  # click's usage errors (vendored by typer) and typer's own
            ctx = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:  # ``gait`` alone: the help
                text = ctx.get_help()  # rich prints it itself and returns ""
                if text:
                    typer.echo(text)
                code = 0
            else:
                sub = ctx.info_name if ctx is not None and ctx.parent is not None else None
                where = f"{sub}: " if sub else ""
                hint = f" (see gait {sub + ' ' if sub else ''}--help)"
                err.print(f"gait: error: {where}{' '.join(exc.format_message().split())}{hint}", markup=False)
                code = getattr(exc, "exit_code", 2)
        except typer.Abort:
            err.print("gait: interrupted; no output written", markup=False)
            code = 130
        code = code if isinstance(code, int) else 0
        if standalone_mode:
            sys.exit(code)
        return code


app = typer.Typer(
    cls=OneLineGroup,
    name="gait",
    help="Clinical gait analysis: nullspace reference policies and the approximate policy difference (APD).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
err = Console(stderr=True, highlight=False, soft_wrap=True)
_state = {"debug": False}

class Side(str, Enum):
    left = "left"
    right = "right"
    both = "both"


def fail(error: GaitError) -> None:
    """Print the one-line error and exit with its code."""
    err.print(f"gait: error: {error.one_line()}", markup=False)
    raise typer.Exit(error.exit_code)


def _silence_stdout() -> None:
    """Point file descriptor 1 at /dev/null after a failed write, so the exit-time flush cannot fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return  # not a real file (tests)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


#: Errors of a write without a file name: standard output is full, closed or broken.
_STDOUT_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EIO, errno.EBADF, errno.EPIPE)


def _os_error(exc: OSError) -> GaitError:
    """An operating-system error as one line: the file, the system's reason."""
    name = exc.filename if exc.filename is not None else None
    if name is not None and len(str(name)) > 120:
        name = str(name)[:120] + "..."
    reason = exc.strerror or type(exc).__name__
    if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
        reason += " (nothing was replaced)"
    if name is None and exc.errno in _STDOUT_ERRNOS:
        _silence_stdout()  # a write to standard output (``> /dev/full``) or a pipe
        return GaitDataError(f"cannot write: {reason}", file="<stdout>")
    return GaitDataError(reason, file=None if name is None else str(name))


def _unicode_error(exc: UnicodeEncodeError) -> GaitError:
    _silence_stdout()
    bad = exc.object[exc.start:exc.end] if isinstance(exc.object, str) else "?"
    return GaitDataError(f"the output encoding {exc.encoding} cannot write {bad!r}; set PYTHONIOENCODING=utf-8 "
                         "or write a file with -o (files are always UTF-8)", file="<stdout>")


def _rolled_back(path) -> None:
    err.print(f"gait: {path}: not written (the run did not finish); an earlier file there is unchanged",
              markup=False)


def command(fn: Callable) -> Callable:
    """Map library errors to exit codes; no traceback unless ``--debug``.

    The command runs in an :func:`gaitcli.io.atomic.output_transaction`: a run
    that fails (an exception or a non-zero exit) removes its new outputs and
    restores the files they replaced.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        rolled_back: list = []
        try:
            return _guarded(fn, args, kwargs, rolled_back)
        finally:  # after the error line
            for path in rolled_back:
                _rolled_back(path)

    return wrapper


@contextlib.contextmanager
def _quiet_library_warnings():
    """No library warning (numpy's ``RuntimeWarning`` ...) reaches stderr unless ``--debug``: ignored in this
    process and, through ``PYTHONWARNINGS``, in the worker processes started during the command."""
    if _state["debug"]:
        yield
        return
    saved = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = "ignore"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        if saved is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = saved


def _guarded(fn: Callable, args, kwargs, rolled_back: list):
    """Run a command in an output transaction and turn every error into one line and an exit code."""
    from gaitcli.io.atomic import output_transaction

    try:
        with _quiet_library_warnings(), output_transaction(keep=lambda e: isinstance(e, typer.Exit) and not e.exit_code,
                                on_rollback=rolled_back.append):
            result = fn(*args, **kwargs)
            sys.stdout.flush()  # a full or closed stdout fails here, inside the transaction
            return result
    except typer.Exit:
        raise
    except GaitError as exc:
        if _state["debug"]:
            raise
        fail(exc)
    except BrokenPipeError:
        _silence_stdout()
        sys.stderr.close()
        raise typer.Exit(0) from None
    except (OSError, UnicodeEncodeError, RecursionError, MemoryError) as exc:
        if _state["debug"]:
            raise
        if isinstance(exc, OSError):
            fail(_os_error(exc))
        if isinstance(exc, UnicodeEncodeError):
            fail(_unicode_error(exc))
        fail(GaitDataError("input nested too deeply or too large to hold in memory" if isinstance(
            exc, RecursionError) else "out of memory"))
    except KeyboardInterrupt:
        # the first Ctrl-C stops the work; a second one must not interrupt the shutdown
        # (joining the worker pool's threads) with a traceback
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        err.print("gait: interrupted; no output written", markup=False)
        raise typer.Exit(130) from None
    except Exception as exc:  # last resort: still one line, still exit 1
        if _state["debug"]:
            raise
        err.print(
            f"gait: error: internal error {type(exc).__name__}: {' '.join(str(exc).split())[:300]} "
            "(run with --debug for the traceback)",
            markup=False,
        )
        raise typer.Exit(1) from None


def progress_bar(total: int) -> Progress:
    """A rich progress bar on stderr, shown only when there is more than one item."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
        disable=total <= 1 or not err.is_terminal,
    )


def each_with_progress(task: Callable, args: list, label: str, backend, consume: Callable = list) -> tuple:
    """Run ``task`` on each of ``args`` (:func:`gaitcli.parallel.parallel_imap`) under a progress bar.

    A task returns its result or the :class:`GaitDataError` that made its file
    unusable; each error is reported on one line, in input order, and the rest
    go on.  ``consume`` is given the successful results, in input order, as an
    iterator that yields each one as soon as it is known (default: ``list``
    collects them).  Returns what ``consume`` returned and the number of
    failures.
    """
    from gaitcli.parallel import parallel_imap

    failures = 0

    def successes(outcomes):
        nonlocal failures
        for outcome in outcomes:
            if isinstance(outcome, GaitDataError):
                if _state["debug"]:
                    raise outcome
                err.print(f"gait: error: {outcome.one_line()}", markup=False)
                failures += 1
            else:
                yield outcome

    with progress_bar(len(args)) as bar:
        bar_task = bar.add_task(label, total=len(args))
        outcomes = parallel_imap(task, args, backend, lambda done, total, _: bar.update(bar_task, completed=done))
        consumed = consume(successes(outcomes))
    return consumed, failures


def open_backend(jobs: int, scheduler: str | None):
    """The execution backend of ``--jobs`` / ``--scheduler`` (a context manager)."""
    from gaitcli.parallel import Backend, resolve_jobs

    return Backend(resolve_jobs(jobs), scheduler)


def print_version(value: bool) -> None:
    """``--version``: print ``gait <version>`` and exit 0, while the options are parsed (so no command is needed)."""
    if value:
        typer.echo(f"gait {__version__}")
        raise typer.Exit(0)


@app.callback()
def main_callback(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks instead of one-line errors.")] = False,
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.", is_eager=True,
                                          callback=print_version)] = False,
) -> None:
    """Clinical gait analysis after Lin, Howard & Vijayakumar (Robotica 2014).

    Example: gait demo
    """
    _state["debug"] = debug


# ----------------------------------------------------------------------------- option checks
#: Largest seed (k-means and the bootstrap take 32-bit seeds).
MAX_SEED = 2**32 - 1


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) and abs(x) < 10**12 else f"{x:g}"


def in_range(lo: "float | Range | None" = None, hi: float | None = None, *, unit: str = "",
             open_lo: bool = False) -> Callable:
    """A typer callback refusing a value outside a :class:`gaitcli.settings.Range` (given, or ``[lo, hi]``,
    ``(lo, hi]`` with ``open_lo``), NaN or infinity."""
    rng = lo if isinstance(lo, Range) else Range(lo, hi, open_lo=open_lo, unit=unit)

    def check(value):
        if value is None:  # an optional option that was not given
            return value
        if not rng.contains(value):
            expected = rng.expected() if isinstance(value, float) or rng.integer else \
                rng.expected().replace("a finite number", "a whole number", 1)
            raise typer.BadParameter(f"{_num(value)} is out of range; expected {expected}")
        return value

    return check


def _jobs(value: int) -> int:
    """``--jobs``: 0 = all cores; more than the cores are capped (with a note)."""
    from gaitcli.parallel import resolve_jobs

    if value < 0:
        raise typer.BadParameter(f"{value}; expected 0 (all cores) or a positive number")
    return resolve_jobs(value, note=lambda msg: err.print(f"gait: note: {msg}", markup=False))


def _scheduler(value: str | None) -> str | None:
    from gaitcli.parallel import check_scheduler_address

    if not value:
        return None
    try:
        return check_scheduler_address(value)
    except GaitUsageError as exc:
        raise typer.BadParameter(exc.message.split("; ", 1)[-1] + f" (got {value[:200]!r})") from None


def guard_run(out, inputs=(), *, what: str = "output") -> None:
    """The output-safety check every command makes before its work (:func:`gaitcli.io.atomic.check_output`).

    ``inputs`` are every file the run reads (recordings, manifest, model,
    score files): ``-o`` may name none of them.
    """
    from gaitcli.io.atomic import check_output

    check_output(out, [getattr(i, "path", i) for i in inputs if i is not None and str(i) != "-"], what=what)


def checked_model(path: Path) -> Path:
    """A model path that is a regular file within the size caps (:func:`gaitcli.dataset.check_model_archive`)."""
    from gaitcli.dataset import check_model_archive

    check_model_archive(path)
    return path


Inputs = Annotated[Optional[list[Path]], typer.Argument(help="Recordings (.mvnx, .mvnx.gz, .c3d, MVN Analyze .xlsx or *_Joint Angles ZXY.csv sets) or directories searched recursively; may be omitted with --manifest.")]
Out = Annotated[Optional[str], typer.Option("-o", "--out", help="Output file; format from the extension (.csv, .jsonl, .parquet). Default: CSV on stdout.")]
ManifestOpt = Annotated[Optional[Path], typer.Option("--manifest", help="CSV with columns path,subject[,group,session,condition]; its subject wins over the folder name.")]
SideOpt = Annotated[Side, typer.Option("--side", help="Which leg(s).")]
JobsOpt = Annotated[int, typer.Option("--jobs", callback=_jobs, help="Worker processes (0 = all cores, more are capped at the core count); same output whatever the number.")]
SchedulerOpt = Annotated[Optional[str], typer.Option("--scheduler", envvar="GAIT_SCHEDULER", callback=_scheduler, help="Run the work on this dask.distributed scheduler (HOST:PORT, e.g. tcp://10.0.0.5:8786) instead; needs gaitcli[dask] and the input files at the same paths on the workers.")]
SeedOpt = Annotated[int, typer.Option("--seed", callback=in_range(0, MAX_SEED), help="Random seed, 0 to 2^32-1 (same seed, same bytes).")]


@app.command()
@command
def ingest(
    inputs: Inputs = None,
    out: Out = None,
    side: SideOpt = Side.both,
    manifest: ManifestOpt = None,
    sg_window_s: SgWindowOpt = 0.075,
    sg_order: SgOrderOpt = 3,
    jobs: JobsOpt = 0,
    scheduler: SchedulerOpt = None,
) -> None:
    """Turn MVNX exports into a tidy table of hip and knee angles, one row per frame and side.

    Columns: file, subject, side, frame, time_s, hip_flex_deg, knee_flex_deg, q1, q2
    (two-link state, rad), u1, u2 (dq/dt, rad/s), heel_contact, toe_contact.

    Example: gait ingest gaitcli/sample_data/reference -o frames.csv
    """
    from gaitcli.dataset import resolve_inputs
    from gaitcli.ingest import FRAME_COLUMNS, IngestTask, concat_tables, write_csv_rows
    from gaitcli.io.tables import table_format, write_table
    from gaitcli.parallel import call

    as_csv = table_format(out) == "csv"
    pipeline = build_pipeline(sg_window_s=sg_window_s, sg_order=sg_order)
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest])
    tasks = [IngestTask(f, side.value, pipeline, as_csv) for f in files]
    with open_backend(jobs, scheduler) as backend:
        if as_csv:  # rows written as each file's turn comes, while later files are still read
            _, failures = each_with_progress(call, tasks, "ingest", backend,
                                             lambda chunks: write_csv_rows(chunks, FRAME_COLUMNS, out))
        else:
            tables, failures = each_with_progress(call, tasks, "ingest", backend)
            write_table(concat_tables(tables, FRAME_COLUMNS), out)
    if failures:
        raise typer.Exit(1)


EventsOpt = Annotated[Optional[str], typer.Option("--events", help="Event detector: auto (default; file events, else force plates, else contacts, else the most accurate kinematic detector the file allows: velocity, highpass, zeni, shank, height), or one of those by name; parameters as NAME:param=value,... (e.g. zeni:cutoff_hz=5). With --event-calibration the default is the calibration's detector.")]
CalibrationOpt = Annotated[Optional[Path], typer.Option("--event-calibration", help="Correct the kinematic detector by its bias per side measured with gait calibrate-events (JSON file); stored in the model. Not with --event-offset.")]
OffsetOpt = Annotated[int, typer.Option("--event-offset", callback=in_range(EVENT_OFFSET_FRAMES), help=f"Constant offset added to every event, in frames (|N| <= {EVENT_OFFSET_FRAMES.hi:g}), set by hand and reported as such; a measured bias is --event-calibration.")]
PhasesOpt = Annotated[str, typer.Option("--phases", help="Phase model: table2 (paper Table II, with documented fallbacks), contacts (stance/swing) or equal:K (K <= 20).")]
MinCycleOpt = Annotated[float, typer.Option("--min-cycle-s", callback=in_range(CYCLE_S), help="Shortest accepted cycle, seconds.")]
MaxCycleOpt = Annotated[float, typer.Option("--max-cycle-s", callback=in_range(CYCLE_S), help=f"Longest accepted cycle, seconds (at most {CYCLE_S.hi:g}).")]
SgWindowOpt = Annotated[float, typer.Option("--sg-window-s", callback=in_range(SG_WINDOW_S), help=f"Savitzky-Golay window for u = dq/dt, seconds (at most {SG_WINDOW_S.hi:g}; more frames than --sg-order).")]
SgOrderOpt = Annotated[int, typer.Option("--sg-order", callback=in_range(SG_ORDER), help=f"Savitzky-Golay polynomial order, {SG_ORDER.lo:g} to {SG_ORDER.hi:g}.")]


def build_pipeline(*, events: str | None = None, calibration: Path | None = None, offset: int = 0,
                   phases: str = "table2", min_s: float = 0.6, max_s: float = 2.5, sg_window_s: float = 0.075,
                   sg_order: int = 3):
    """The :class:`gaitcli.pipeline.Pipeline` of the command-line settings, validating names and ranges.

    ``events`` None is ``auto``, or with ``calibration`` (a file of ``gait
    calibrate-events``) the calibration's detector.
    """
    from gaitcli.cycles import CycleBounds
    from gaitcli.events import read_calibration
    from gaitcli.kinematics import DerivativeFilter
    from gaitcli.pipeline import Pipeline, calibrated, detector_of, event_detector, phase_model

    import math

    if not min_s < max_s:
        raise GaitUsageError(f"cycle bounds {min_s:g}..{max_s:g} s; expected --min-cycle-s < --max-cycle-s")
    if calibration is not None and offset:
        raise GaitUsageError("--event-offset with --event-calibration; expected one: the calibration's offsets are "
                             "measured, --event-offset is set by hand")
    cal = read_calibration(calibration) if calibration is not None else None
    if events is None and cal is not None:
        detector = detector_of(cal, source=str(calibration))
    else:
        detector = event_detector("auto" if events is None else events)
    return Pipeline(DerivativeFilter(window_s=sg_window_s, order=sg_order),
                    calibrated(detector, cal, source=str(calibration)), offset, CycleBounds(min_s, max_s),
                    phase_model(phases))


def note_events(pipeline) -> None:
    """Say on stderr how events are corrected, when they are (a calibration or a hand-set offset)."""
    if pipeline.calibration is not None or pipeline.event_offset_frames:
        err.print(f"gait: note: {pipeline.describe_events()}", markup=False)


def analyse_files(files, side: str, pipeline, label: str, backend, *, context_side: bool = False):
    """Read files and analyse each leg, reporting per-file errors and cycle-less legs."""
    from gaitcli.parallel import call
    from gaitcli.pipeline import AnalyseTask, sides_of

    tasks = [AnalyseTask(f, side, pipeline, context_side) for f in files]
    results, failures = each_with_progress(call, tasks, label, backend)
    legs = [lc for per_file in results for lc in per_file]
    for lc in legs:
        if lc.leg.side not in sides_of(side):
            continue
        for note in lc.leg.notes:
            err.print(f"gait: note: {lc.item.path}: {lc.leg.side}: {note}", markup=False)
        if (note := lc.events_note()) is not None:
            err.print(f"gait: note: {note}", markup=False)
        if (note := lc.no_cycles_note()) is not None:
            err.print(f"gait: {note}", markup=False)
    return legs, failures


@app.command()
@command
def cycles(
    inputs: Inputs = None,
    out: Out = None,
    side: SideOpt = Side.both,
    manifest: ManifestOpt = None,
    events: EventsOpt = None,
    event_calibration: CalibrationOpt = None,
    event_offset: OffsetOpt = 0,
    phases: PhasesOpt = "table2",
    min_cycle_s: MinCycleOpt = 0.6,
    max_cycle_s: MaxCycleOpt = 2.5,
    sg_window_s: SgWindowOpt = 0.075,
    sg_order: SgOrderOpt = 3,
    jobs: JobsOpt = 0,
    scheduler: SchedulerOpt = None,
) -> None:
    """Find gait cycles and phases; one row per cycle with spatiotemporal parameters.

    Cycles run from heel strike to the next heel strike of the same foot.
    Rejected cycles are listed with accepted=False and the reason.  Cadence is
    in steps per minute (120 / stride time).

    Example: gait cycles gaitcli/sample_data/test -o cycles.csv

    Example: gait cycles trials/ --event-calibration velocity-cal.json -o cycles.csv
    """
    from gaitcli.dataset import resolve_inputs
    from gaitcli.io.tables import table_format, write_table
    from gaitcli.pipeline import cycles_table

    table_format(out)
    pipeline = build_pipeline(events=events, calibration=event_calibration, offset=event_offset, phases=phases,
                              min_s=min_cycle_s, max_s=max_cycle_s, sg_window_s=sg_window_s, sg_order=sg_order)
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest, event_calibration])
    note_events(pipeline)
    with open_backend(jobs, scheduler) as backend:
        legs, failures = analyse_files(files, side.value, pipeline, "cycles", backend)
    write_table(cycles_table(legs, pipeline.phases.n_phases), out)
    if failures:
        raise typer.Exit(1)


class ReferenceOpt(str, Enum):
    auto = "auto"
    file = "file"
    forceplate = "forceplate"


def parse_window(text: str | None) -> tuple[float, float] | None:
    """``--window-s START:END`` (either side may be empty) -> (start, end) seconds, or None."""
    if text is None:
        return None
    lo, colon, hi = text.partition(":")
    try:
        window = (float(lo) if lo.strip() else -math.inf, float(hi) if hi.strip() else math.inf)
    except ValueError:
        window = (math.nan, math.nan)
    if not colon or any(math.isnan(v) for v in window) or not window[0] < window[1]:
        raise GaitUsageError(f"--window-s {text[:100]!r}; expected START:END seconds with START < END (either may be "
                             "empty, e.g. 0:6 or 6:)")
    return window


@app.command("calibrate-events")
@command
def calibrate_events(
    inputs: Inputs = None,
    manifest: ManifestOpt = None,
    events: Annotated[Optional[str], typer.Option("--events", help="Kinematic detector to calibrate: velocity (default), highpass, zeni, shank or height; parameters as NAME:param=value,...")] = None,
    out: Annotated[Optional[str], typer.Option("-o", "--out", help="Calibration file to write (JSON), for gait cycles / train --event-calibration.")] = None,
    check: Annotated[Optional[Path], typer.Option("--check", help="Instead of calibrating, measure the error left by this calibration on the files (trials it was not made from); writes no file.")] = None,
    reference: Annotated[ReferenceOpt, typer.Option("--reference", help="Reference events: auto (the file's events, else its force plates), file or forceplate.")] = ReferenceOpt.auto,
    window_s: Annotated[Optional[str], typer.Option("--window-s", help="Count only reference events from START to END seconds (START:END, either may be empty; the detector sees the whole trial).")] = None,
    max_lag_ms: Annotated[float, typer.Option("--max-lag-ms", callback=in_range(1, 500, unit="ms"), help="Largest error counted as a match, ms.")] = 150.0,
    min_events: Annotated[int, typer.Option("--min-events", callback=in_range(1, 100000), help="Fewest matched events per side and event kind for a calibration.")] = 5,
) -> None:
    """Measure a kinematic event detector's bias per side against trials with file or force-plate events.

    Each reference event (C3D Foot Strike / Foot Off, else force-plate
    contact) is matched with the detector's nearest event of the same side
    within --max-lag-ms.  Stdout: one CSV row per side and event: matched
    events, mean error (bias; negative = early), SD, mean absolute and largest
    error in ms, and the offset that cancels the bias.  -o writes the
    calibration (the offsets, the measured bias and the trials' SHA-256);
    gait cycles and gait train --event-calibration apply it and the model
    stores it, so gait score uses it and the report states it.  Every file
    must have reference events; a side with fewer than --min-events matches
    is refused.

    Example: gait calibrate-events plates/*.c3d --events velocity -o velocity-cal.json

    Example: gait calibrate-events other/*.c3d --check velocity-cal.json
    """
    import json

    import pandas as pd

    from gaitcli.dataset import resolve_inputs
    from gaitcli.events import ERROR_COLUMNS, KINEMATIC, calibrate, error_rows, error_table, read_calibration
    from gaitcli.io.tables import csv_text, write_text
    from gaitcli.pipeline import Pipeline, calibrated, detector_of, event_detector

    if (out is None) == (check is None):
        raise GaitUsageError("expected -o CALIBRATION.json to calibrate, or --check CALIBRATION.json to measure one "
                             "(not both)")
    window = parse_window(window_s)
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest, check], what="calibration")
    cal = read_calibration(check) if check is not None else None
    detector = (detector_of(cal, source=str(check)) if events is None and cal is not None
                else event_detector(events or "velocity"))
    if detector.name not in KINEMATIC:
        raise GaitUsageError(f"--events {detector.name}; expected a kinematic detector to calibrate: "
                             f"{', '.join(KINEMATIC)}")
    detector = calibrated(detector, cal, source=str(check))
    legs = [leg for f in files for leg in Pipeline().legs(f, "both")]
    ref = None if reference == ReferenceOpt.auto else reference.value
    lag = max_lag_ms / 1000.0
    if cal is None:
        made, stats = calibrate(legs, detector.name, detector, reference=ref, max_lag_s=lag, window_s=window,
                                min_events=min_events)
        offsets = made.offsets
    else:
        stats = error_table(legs, detector, reference=ref, max_lag_s=lag, window_s=window)
        offsets = None

    rows = error_rows(detector.name, stats, offsets, calibrated=cal is not None)
    write_text(csv_text(pd.DataFrame(rows, columns=list(ERROR_COLUMNS))), None)
    if cal is None:
        write_text(json.dumps(made.to_dict(), indent=1) + "\n", out)
        err.print(f"gait: wrote {out}: {detector.name} {made.bias_words()}", markup=False)


class PolicyOpt(str, Enum):
    linear = "linear"
    limit_cycle = "limit-cycle"
    sinusoid = "sinusoid"


class ConstraintOpt(str, Enum):
    joint = "joint"
    end_effector = "end-effector"


def parse_list(text: str | None, kind, name: str) -> list | None:
    """Comma-separated values, or None."""
    if text is None:
        return None
    try:
        values = [kind(v.strip()) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values:
        raise GaitUsageError(f"{name} {text[:200]!r}; expected comma-separated values")
    return values


#: Cadences the simulator walks at, steps per minute.
SIM_CADENCES = (60.0, 180.0)


@app.command()
@command
def simulate(
    outdir: Annotated[Path, typer.Argument(help="Output folder; trials go to OUTDIR/<subject>/<trial>.mvnx.")],
    subjects: Annotated[Optional[str], typer.Option("--subjects", help="Comma-separated subject names of Table VI (S1..S7); default all seven.")] = None,
    cadences: Annotated[str, typer.Option("--cadences", help=f"Comma-separated cadences, steps per minute ({SIM_CADENCES[0]:g} to {SIM_CADENCES[1]:g}).")] = "93,106,119,129,140",
    cycles: Annotated[int, typer.Option("--cycles", callback=in_range(1, 1000), help="Gait cycles per trial (1 to 1000).")] = 20,
    policy: Annotated[PolicyOpt, typer.Option("--policy", help="Nullspace policy: linear (healthy), limit-cycle, sinusoid (abnormal).")] = PolicyOpt.linear,
    constraints: Annotated[ConstraintOpt, typer.Option("--constraints", help="Constraint type of the phases.")] = ConstraintOpt.joint,
    slope: Annotated[float, typer.Option("--slope", callback=in_range(-45, 45, unit="degrees"), help="Slope of end-effector constraints, degrees (-45 to 45).")] = 0.0,
    no_contacts: Annotated[bool, typer.Option("--no-contacts", help="Omit footContacts, as MVNX v3 exports do.")] = False,
    noise: Annotated[float, typer.Option("--noise", callback=in_range(0, 20, unit="degrees"), help="Measurement noise SD on angles, degrees (0 to 20).")] = 0.0,
    gz: Annotated[bool, typer.Option("--gz", help="Write .mvnx.gz.")] = False,
    seed: SeedOpt = 0,
    pattern: Annotated[str, typer.Option("--pattern", help="Gait pattern: healthy, crouch, stiff-knee, equinus, short-step, slow (cadences x (0.72 - 0.27 severity)), hemiparetic[:left|right] (one leg only); see gaitcli/sim_patterns.py.")] = "healthy",
    severity: Annotated[float, typer.Option("--severity", callback=in_range(0, 1), help="Severity of --pattern, 0 (mild) to 1 (severe).")] = 0.5,
) -> None:
    """Simulate two-link walkers (paper Eqs. 1-2, Table II) and write MVNX with ground truth.

    Each trial is written as OUTDIR/<subject>/<subject>_c<cadence>.mvnx with a
    .truth.json beside it (true policy, constraints, phases, heel strikes).

    Example: gait simulate sim/ --subjects S1,S2,S3 --cycles 10 --policy linear

    Example: gait simulate patients/ --subjects S6 --pattern hemiparetic:right --severity 0.8
    """
    from gaitcli.sim_patterns import parse_pattern
    from gaitcli.simulate import simulate_dataset

    from gaitcli.io.atomic import check_output_dir

    walker = parse_pattern(pattern, severity)

    names = parse_list(subjects, str, "--subjects")
    cad = parse_list(cadences, float, "--cadences")
    if not all(math.isfinite(c) and SIM_CADENCES[0] <= c <= SIM_CADENCES[1] for c in cad):
        raise GaitUsageError(f"--cadences {cadences[:200]!r}; expected steps per minute from {SIM_CADENCES[0]:g} "
                             f"to {SIM_CADENCES[1]:g}")
    check_output_dir(outdir, what="trials folder")
    with progress_bar(2) as bar:
        task = bar.add_task("simulate", total=None)
        paths = simulate_dataset(
            outdir, subjects=names, cadences=tuple(cad), n_cycles=cycles, policy=policy.value,
            constraints=constraints.value, slope_deg=slope, contacts=not no_contacts, noise_sd=noise,
            seed=seed, gz=gz, progress=lambda done, total: bar.update(task, completed=done, total=total),
            pattern=walker,
        )
    err.print(f"gait: wrote {len(paths)} trials under {outdir}", markup=False)


def parse_rbf_range(text: str) -> tuple[int, ...]:
    """``"10:50"`` -> (10, 20, 30, 40, 50); ``"10:50:5"`` -> step 5; ``"20"`` -> (20,)."""
    try:
        parts = [int(p) for p in text.split(":")]
    except ValueError:
        parts = []
    if all(2 <= p <= MAX_RBF for p in parts[:2]):
        if len(parts) == 1:
            return (parts[0],)
        if len(parts) in (2, 3) and parts[0] <= parts[1] and (len(parts) == 2 or 0 < parts[2] <= MAX_RBF):
            step = parts[2] if len(parts) == 3 else 10
            return tuple(range(parts[0], parts[1] + 1, step))
    raise GaitUsageError(f"--rbf-step1 {text[:200]!r}; expected M, LOW:HIGH or LOW:HIGH:STEP with counts from 2 to "
                         f"{MAX_RBF} (e.g. 10:50)")


#: Most RBFs of a Step-1 or Step-2 fit.
MAX_RBF = 500


@app.command()
@command
def train(
    out: Annotated[Path, typer.Option("-o", "--out", help="Model file to write (.gaitref).")],
    inputs: Inputs = None,
    manifest: ManifestOpt = None,
    side: SideOpt = Side.both,
    phases: PhasesOpt = "table2",
    events: EventsOpt = None,
    event_calibration: CalibrationOpt = None,
    event_offset: OffsetOpt = 0,
    rbf_step1: Annotated[str, typer.Option("--rbf-step1", help="Step-1 RBF counts tried by cross-validation: M, LOW:HIGH (step 10) or LOW:HIGH:STEP.")] = "10:50",
    rbf_step2: Annotated[int, typer.Option("--rbf-step2", callback=in_range(2, MAX_RBF), help=f"RBFs of the reference policy (Step 2), 2 to {MAX_RBF}.")] = 50,
    cv_folds: Annotated[int, typer.Option("--cv-folds", callback=in_range(2, 20), help="Folds of whole cycles for choosing the Step-1 RBF count (2 to 20).")] = 3,
    seed: Annotated[int, typer.Option("--seed", callback=in_range(0, MAX_SEED), help="Seed of k-means and cross-validation, 0 to 2^32-1 (same seed, same model file).")] = 0,
    min_cycle_s: MinCycleOpt = 0.6,
    max_cycle_s: MaxCycleOpt = 2.5,
    sg_window_s: SgWindowOpt = 0.075,
    sg_order: SgOrderOpt = 3,
    jobs: JobsOpt = 0,
    scheduler: SchedulerOpt = None,
) -> None:
    """Learn the reference nullspace policy from healthy subjects (paper Algorithm 1).

    Step 1 learns each subject's nullspace component per side and phase (Eq. 5),
    Step 2 the shared policy (Eq. 7); the APD is calibrated by
    leave-one-subject-out.  Subjects are read and fitted in parallel
    (--jobs, --scheduler); the model file is the same byte for byte and is
    written atomically.

    Example: gait train gaitcli/sample_data/reference -o model.gaitref

    Example: gait train healthy/ --event-calibration velocity-cal.json -o model.gaitref
    """
    from gaitcli.dataset import resolve_inputs, sha256_file
    from gaitcli.learning import Step1Options
    from gaitcli.model import ReferenceModel
    from gaitcli.parallel import resolve_jobs
    from gaitcli.samples import subject_partitions

    if rbf_step2 < 2 or cv_folds < 2:
        raise GaitUsageError("--rbf-step2 and --cv-folds must be at least 2")
    pipeline = build_pipeline(events=events, calibration=event_calibration, offset=event_offset, phases=phases,
                              min_s=min_cycle_s, max_s=max_cycle_s, sg_window_s=sg_window_s, sg_order=sg_order)
    step1 = Step1Options(n_rbf=parse_rbf_range(rbf_step1), cv_folds=cv_folds, seed=seed)
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest, event_calibration], what="model")
    note_events(pipeline)
    model = ReferenceModel(step1=step1, n_rbf_step2=rbf_step2, seed=seed, side=side.value, pipeline=pipeline,
                           n_jobs=resolve_jobs(jobs), scheduler=scheduler)
    provenance = [{"path": str(f.path), "subject": f.subject, "sha256": sha256_file(f.path)} for f in files]
    with progress_bar(2) as bar:
        task = bar.add_task("Step 1", total=None)

        def report(done, total, label):
            bar.update(task, completed=done, total=total, description=label)

        model.fit(subject_partitions(files, side.value, pipeline), files=provenance, progress=report,
                  warn=lambda note: err.print(f"gait: {note}", markup=False))
    digest = model.save(out)
    print_training_summary(model, out, digest)
    if model.unreadable_:
        raise typer.Exit(1)


def print_training_summary(model, out: Path, digest: str) -> None:
    """The end-of-training table on stderr."""
    from rich.table import Table

    diag = model.diagnostics()
    table = Table(title=f"Reference model {out} (sha256 {digest[:12]})")
    for col in ("subject", "side", "phase", "cycles", "samples", "M", "Step-1 NPE", "LOSO APD"):
        table.add_column(col, justify="right" if col not in ("subject", "side") else "left")
    loso = {(r["subject"], r["side"]): r["apd"] for r in model.loso_}
    for row in diag["subsets"]:
        apd = loso.get((row["subject"], row["side"])) if row["phase"] == 1 else None
        table.add_row(row["subject"], row["side"], str(row["phase"]), str(row["n_cycles"]), str(row["n_samples"]),
                      str(row["n_rbf"]), f"{row['npe']:.3g}", "" if apd is None else f"{apd:.3g}")
    err.print(table)
    s2 = diag["step2"]
    cal = model.calibration_
    constraints = "; ".join(f"phase {k} {c.theta_deg:.1f} deg (SD {c.sd_deg:.1f} over {c.n})"
                            for k, c in sorted(model.constraint_.items()))
    err.print(
        f"Step 2: rank {s2['rank']}/{s2['dim']} (without constraints the features resolve {s2['rank_free']}), "
        f"condition {s2['cond']:.3g}, {s2['n_used']} samples ({s2['n_dropped']} left out: "
        f"{'near a phase switch or ' if model.policy_target == 'cohort' else ''}no nullspace motion). Cohort constraints: "
        f"{constraints}. Healthy limit of whole training recordings {cal.threshold:.3g} (prediction limit at "
        f"{100 * cal.alpha:g} % false alarms from {cal.n} subjects); each score's limit is matched to the cycles "
        "and speed of the scored recording",
        markup=False,
    )
    if s2["identifiable"] is False:
        err.print(
            "gait: warning: the pooled constraints vary too little to identify the policy everywhere "
            "(paper Sec. 4.3.3); APD compares constrained policies and stays usable, UPE would not",
            markup=False,
        )


class ScoreFormat(str, Enum):
    table = "table"
    json = "json"
    csv = "csv"


class ByOpt(str, Enum):
    subject = "subject"
    session = "session"
    condition = "condition"
    file = "file"


@app.command()
@command
def score(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Reference model from gait train.")],
    inputs: Inputs = None,
    manifest: ManifestOpt = None,
    subject: Annotated[Optional[str], typer.Option("--subject", help="Treat all inputs as this one subject.")] = None,
    by: Annotated[ByOpt, typer.Option("--by", help="One result per subject, or per session, condition or file of each subject.")] = ByOpt.subject,
    fmt: Annotated[Optional[ScoreFormat], typer.Option("--format", help="table (default on a terminal), json (JSON lines, default in a pipe) or csv.")] = None,
    out: Out = None,
    side: Annotated[Optional[Side], typer.Option("--side", help="Leg(s) to score; must be among the model's (default: the model's).")] = None,
    seed: Annotated[int, typer.Option("--seed", callback=in_range(0, MAX_SEED), help="Seed of the bootstrap and the identifiability measure, 0 to 2^32-1.")] = 0,
    events: Annotated[Optional[str], typer.Option("--events", help="Only to confirm: scoring uses the model's event detector; a different value is refused.")] = None,
    event_offset: Annotated[Optional[int], typer.Option("--event-offset", help="Only to confirm the model's event offset (frames).")] = None,
    event_calibration: Annotated[Optional[Path], typer.Option("--event-calibration", help="Only to confirm the model's event calibration (a different one is refused).")] = None,
    phases: Annotated[Optional[str], typer.Option("--phases", help="Only to confirm the model's phase model.")] = None,
    min_cycle_s: Annotated[Optional[float], typer.Option("--min-cycle-s", help="Only to confirm the model's shortest cycle, s.")] = None,
    max_cycle_s: Annotated[Optional[float], typer.Option("--max-cycle-s", help="Only to confirm the model's longest cycle, s.")] = None,
    sg_window_s: Annotated[Optional[float], typer.Option("--sg-window-s", help="Only to confirm the model's Savitzky-Golay window, s.")] = None,
    sg_order: Annotated[Optional[int], typer.Option("--sg-order", help="Only to confirm the model's Savitzky-Golay order.")] = None,
    jobs: JobsOpt = 0,
    scheduler: SchedulerOpt = None,
) -> None:
    """Score subjects against a reference model by the approximate policy difference (APD, Eq. 11).

    For each phase the difference between the subject's motion and the
    healthy reference policy is taken in the nullspace of the healthy
    cohort's constraint (valid for one walking speed and few cycles), with a
    bootstrap interval over cycles, a z value and the APD's label
    (apd_label) against the healthy limit of a recording like this one (a 5 %
    prediction limit from the training subjects, cut to its cycles and speed),
    whether the subject's own data identify each constraint, and the
    average-template baselines for comparison.  The leg's label is abnormal
    when the APD, the APD of a phase, or the hip or knee curve against healthy
    walking at the leg's own cadence lies outside its healthy limit; the row
    says which (label_reason).  The recordings are analysed
    with the settings stored in the model (events, phases, filter); each row
    records them, with the curves and parameters the report shows.  Cycles
    slower or faster than every training cycle are left out (the healthy APD
    at a speed the reference never walked is unknown) and counted in the row.

    A subject that cannot be scored (no or too few accepted cycles, or too
    few at the reference's speeds) gets its own row with label "not
    assessable", the reason and what to record, and, when it has accepted
    cycles, the label of its joint curves alone (kinematic_label); the others are scored
    as if it were absent.  Exit status: 0 when every input file was read
    (not-assessable rows included), 1 when any file could not be read (the
    other rows are still written).

    Example: gait score model.gaitref patients/ --format json | gait report - --model model.gaitref -o r.html
    """
    from gaitcli.dataset import resolve_inputs, sha256_file
    from gaitcli.pipeline import check_consistent, sides_of
    from gaitcli.scoring import load_model, score_legs

    fmt = fmt or (ScoreFormat.table if sys.stdout.isatty() and out is None else ScoreFormat.json)
    if out is not None and out != "-" and fmt == ScoreFormat.table:
        raise GaitUsageError("--format table prints to the terminal; use json or csv with -o")
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest, model_path, event_calibration])
    model = load_model(checked_model(model_path), side.value if side else None)
    from gaitcli.events import read_calibration

    check_consistent(model.pipeline, {"--event-calibration": event_calibration and read_calibration(event_calibration),
                                      "--events": events, "--event-offset": event_offset, "--phases": phases,
                                      "--min-cycle-s": min_cycle_s, "--max-cycle-s": max_cycle_s,
                                      "--sg-window-s": sg_window_s, "--sg-order": sg_order}, source=str(model_path))
    if subject:
        files = [dataclasses.replace(f, subject=subject) for f in files]
    scored = side.value if side else model.side
    with open_backend(jobs, scheduler) as backend:
        legs, failures = analyse_files(files, scored, model.pipeline, "read", backend, context_side=True)
        results = score_legs(model, legs, by=by.value, seed=seed, backend=backend, sides=sides_of(scored),
                             model_sha256=sha256_file(model_path))
    if fmt == ScoreFormat.table:
        print_score_table(results)
    else:
        emit_scores([r.to_json() for r in results], fmt.value, out)
    for r in results:
        if r.label == "not assessable":
            curves = f" (joint curves: {r.kinematic_label}: {r.kinematic_reason})" if r.kinematic_label else ""
            err.print(f"gait: subject {r.subject!r} {r.side}: not assessable: {r.reason}{curves}", markup=False)
    if failures:
        raise typer.Exit(1)


def emit_scores(rows: list[dict], fmt: str, out: str | None) -> None:
    """JSON lines or CSV to stdout or to a file (atomically)."""
    from gaitcli.io.tables import json_lines, write_text

    if fmt == "json":
        text = json_lines(rows)
    else:
        import pandas as pd

        import json

        from gaitcli.io.tables import csv_text

        flat = [{k: (";".join(map(str, v)) if isinstance(v, list) else json.dumps(v, sort_keys=True)
                     if isinstance(v, dict) else v)
                 for k, v in r.items() if k not in ("baselines", "gait", "personal", "kinematics")}
                | {f"baseline_{k}": v for k, v in r.get("baselines", {}).items()}
                | kinematic_columns(r.get("kinematics")) for r in rows]
        text = csv_text(pd.DataFrame(flat))
    write_text(text, out)


def kinematic_columns(block: dict | None) -> dict:
    """CSV columns of a row's kinematic features: each feature's deviation (deg) and z, and the limit on |z|."""
    if not block:
        return {}
    out = {"kinematic_cadence_spm": block["cadence_spm"], "kinematic_limit": block["limit"]}
    for name, value, expected, z in zip(block["names"], block["value"], block["expected"], block["z"]):
        key = name.replace(" ", "_")
        out |= {f"kin_{key}_dev_deg": value - expected, f"kin_{key}_z": z}
    return out


def print_score_table(results) -> None:
    """A people-readable table of scores on stdout (per-phase values are in the JSON and the report)."""
    from rich.table import Table

    console = Console(highlight=False, width=None if sys.stdout.isatty() else 120)
    with_group = any(r.group for r in results)
    table = Table(title="APD against the healthy reference (lower = closer to healthy)")
    for col in ("subject", "side", *(("group",) if with_group else ()), "cycles", "APD", "95% CI", "z", "label",
                "linear", "RBF net"):
        table.add_column(col, no_wrap=True)
    for r in results:
        if r.label == "not assessable":
            curves = f"; joint curves {r.kinematic_label}" if r.kinematic_label else ""
            table.add_row(r.subject, r.side, *((r.group,) if with_group else ()), str(r.n_cycles), "", "", "",
                          f"not assessable: {r.reason}{curves}", "", "")
            continue
        table.add_row(
            r.subject, r.side, *((r.group,) if with_group else ()), str(r.n_cycles), f"{r.apd:.3g}",
            f"{r.apd_ci[0]:.2g}-{r.apd_ci[1]:.2g}", f"{r.z:+.1f}", r.label,
            f"{r.baselines['linear']:.3g}", f"{r.baselines['rbf']:.3g}",
        )
    console.print(table)


class ReportFormat(str, Enum):
    html = "html"
    md = "md"
    json = "json"


@app.command()
@command
def report(
    sources: Annotated[list[str], typer.Argument(metavar="SCORES...", help="JSON lines from gait score (files, or - for stdin).")],
    model_path: Annotated[Path, typer.Option("--model", help="The reference model the scores were computed with.")],
    out: Annotated[str, typer.Option("-o", "--out", help="Report file to write.")] = "report.html",
    fmt: Annotated[Optional[ReportFormat], typer.Option("--format", help="html (default, self-contained), md or json; default from the extension.")] = None,
) -> None:
    """Write a clinical report of scores: APD with healthy range, per-phase bars, curves, phase plane, spatiotemporal table.

    Example: gait score model.gaitref patients/ --format json | gait report - --model model.gaitref -o r.html
    """
    from gaitcli.dataset import BoundedStream, check_score_file, is_recording
    from gaitcli.report import load_score_rows, write_report
    from gaitcli.scoring import load_model

    guard_run(out, [*sources, model_path], what="report")
    checked_model(model_path)
    for source in sources:
        if source != "-" and not is_recording(Path(source)):  # a recording gets its own message below
            check_score_file(source)
    rows = load_score_rows(sources, stdin=BoundedStream(sys.stdin, "<stdin>"))
    if not rows:
        raise GaitDataError("no score rows to report", file=", ".join(sources))
    model = load_model(model_path)
    path = write_report(rows, model, model_path=model_path, out=out, fmt=fmt.value if fmt else None)
    err.print(f"gait: wrote {path}", markup=False)


@app.command()
@command
def demo(
    out: Annotated[Path, typer.Option("--out", help="Folder for the model, scores and report.")] = Path("demo-out"),
    data: Annotated[Optional[Path], typer.Option("--data", help="Folder with reference/ and test/ recordings; default the sample data shipped with gaitcli.")] = None,
) -> None:
    """Train on the sample reference cohort, score the test subjects (both legs) and write the report.

    Works from any directory: the sample recordings are installed with gaitcli.

    Example: gait demo --out demo-out
    """
    from gaitcli.io.atomic import check_output_dir

    check_output_dir(out, what="demo folder")
    from gaitcli.demo import run_demo

    result = run_demo(data, out, progress=lambda msg: err.print(f"gait: {msg}", markup=False))
    print_score_table(result.scores)
    typer.echo(f"report: {result.report}")

@app.command()
@command
def stream(
    recording: Annotated[Path, typer.Argument(metavar="FILE.mvnx", help="MVNX recording (or MVN Analyze .xlsx export) to replay.")],
    to: Annotated[str, typer.Option("--to", help="Where to send the datagrams, HOST:PORT (only there).")] = "127.0.0.1:9763",
    speed: Annotated[str, typer.Option("--speed", help="Replay speed: a factor of real time (1.0) or max.")] = "1.0",
    loss: Annotated[float, typer.Option("--loss", callback=in_range(0, 1), help="Share of datagrams dropped at random (network test).")] = 0.0,
    reorder: Annotated[float, typer.Option("--reorder", callback=in_range(0, 1), help="Share of datagrams delayed by 1-8 datagrams.")] = 0.0,
    avatar: Annotated[int, typer.Option("--avatar", callback=in_range(0, 255), help="Character ID written in the headers.")] = 0,
    seed: Annotated[int, typer.Option("--seed", callback=in_range(0, MAX_SEED), help="Seed of --loss and --reorder.")] = 0,
) -> None:
    """Replay an MVNX recording as Xsens MVN network-stream datagrams (types 02, 20, 25) over UDP.

    The protocol simulator for gait live: set-ups can be checked without a suit.

    Example: gait stream sample_data/test/S6_normal/S6_c106.mvnx.gz --to 127.0.0.1:9763 --speed 1
    """
    from gaitcli.stream import frame_datagrams, impair, parse_address, read_for_stream, send

    address = parse_address(to)
    try:
        factor = None if speed == "max" else float(speed)
    except ValueError:
        factor = -1.0
    if factor is not None and factor <= 0 or not (0 <= loss < 1 and 0 <= reorder < 1) or not 0 <= avatar < 256:
        raise GaitUsageError("expected --speed > 0 or max, --loss and --reorder in [0, 1), --avatar 0..255")
    rec = read_for_stream(recording)
    frames = impair(frame_datagrams(rec, avatar=avatar), loss=loss, reorder=reorder, seed=seed)
    result = send(frames, address, rate_hz=rec.meta.frame_rate_hz, speed=factor)
    err.print(f"gait: sent {result.frames} frames ({result.datagrams} datagrams, {result.bytes} bytes) to "
              f"{address[0]}:{address[1]} in {result.seconds:.1f} s", markup=False)


@app.command()
@command
def live(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Reference model from gait train (events zeni or auto).")],
    port: Annotated[int, typer.Option("--port", callback=in_range(0, 65535), help="UDP port MVN streams to (0: any free port).")] = 9763,
    bind: Annotated[str, typer.Option("--bind", help="Local address to listen on (only this one).")] = "127.0.0.1",
    avatar: Annotated[int, typer.Option("--avatar", callback=in_range(0, 255), help="Character ID to follow; other avatars are ignored.")] = 0,
    record: Annotated[Optional[Path], typer.Option("--record", help="Write the received frames as MVNX (readable by gait score).")] = None,
    window: Annotated[int, typer.Option("--window", callback=in_range(0, 100000), help="Cycles per leg in each score (0 = all so far: each score then takes longer as the session goes on).")] = 10,
    subject: Annotated[str, typer.Option("--subject", help="Subject name in the rows and the record.")] = "live",
    rate: Annotated[Optional[float], typer.Option("--rate", callback=in_range(0, 10000, unit="Hz", open_lo=True), help="Stream rate in Hz (default: from the time codes).")] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", callback=in_range(0, 86400, unit="s", open_lo=True), help="End after this many seconds.")] = None,
    idle_timeout: Annotated[Optional[float], typer.Option("--idle-timeout", callback=in_range(0, 86400, unit="s", open_lo=True), help="End after this many seconds without datagrams (counted from the first one).")] = None,
    seed: Annotated[int, typer.Option("--seed", callback=in_range(0, MAX_SEED), help="Seed of the bootstrap and the identifiability measure.")] = 0,
    max_interpolated: Annotated[float, typer.Option("--max-interpolated", callback=in_range(0, 1), help="A cycle with a larger share of frames whose joint angles were interpolated over lost datagrams is not assessable.")] = 0.5,
    every_cycle: Annotated[bool, typer.Option("--every-cycle", help="Score each cycle with its own window before feeding on (deterministic rows; the datagrams wait meanwhile, so it falls behind when scoring is slower than walking).")] = False,
) -> None:
    """Score a walking session live from the Xsens MVN network stream: APD per leg after every gait cycle.

    One JSON line per completed cycle on stdout (then a summary line), a live
    view on stderr; Ctrl-C ends with the summary and a complete --record file.

    Example: gait live model.gaitref --port 9763 --record session.mvnx --window 10
    """
    from gaitcli.stream import LiveOptions
    from gaitcli.stream._receive import run_live

    if not 0 < port < 65536 or window < 0 or not 0 <= avatar < 256 or (rate is not None and rate <= 0) \
            or not 0 <= max_interpolated <= 1:
        raise GaitUsageError("expected --port 1..65535, --window >= 0, --avatar 0..255, --rate > 0, "
                             "--max-interpolated 0..1")

    def line(text: str) -> None:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()

    summary, interrupted = run_live(model_path, LiveOptions(avatar=avatar, window=window, rate_hz=rate, subject=subject,
                                                            seed=seed, max_filled=max_interpolated), bind=bind,
                                    port=port, record=record, duration_s=duration, idle_timeout_s=idle_timeout,
                                    console=err, every_cycle=every_cycle, write_line=line,
                                    on_ready=lambda note: err.print(f"gait: {note}", markup=False))
    s = summary["stream"]
    legs = "; ".join(f"{side} {v['accepted']}/{v['cycles']} cycles, APD {v['apd']:.3g} ({v['label']})"
                     if v["apd"] is not None else f"{side} {v['accepted']}/{v['cycles']} cycles, not assessable"
                     for side, v in summary["legs"].items())
    err.print(f"gait: {'interrupted; ' if interrupted else ''}session: {s['frames']} frames, {s['lost_frames']} lost, "
              f"{sum(s['rejected'].values())} bad datagrams; {legs}"
              + (f"; wrote {summary['record']['path']}" if summary.get("record", {}).get("frames") else ""), markup=False)


# --- issue #22: personal healthy reference trajectories -------------------------------------------------
@app.command()
@command
def personal(
    model_path: Annotated[Path, typer.Argument(metavar="MODEL", help="Reference model from gait train.")],
    inputs: Inputs = None,
    manifest: ManifestOpt = None,
    subject: Annotated[Optional[str], typer.Option("--subject", help="Treat all inputs as this one subject.")] = None,
    out: Out = None,
) -> None:
    """Write each subject's personal healthy trajectory: their own task with the healthy reference policy.

    Per phase, the subject's task-space motion (their speed and step) is kept
    and their nullspace policy replaced by the model's healthy one (paper
    Sec. 7), integrated from their state at the start of each phase.  One row
    per frame of every accepted cycle: subject, side, file, cycle, frame,
    phase, the subject's hip and knee flexion and the personal healthy ones
    (deg).  The recordings are analysed with the model's settings; the
    per-phase differences are in the rows of gait score.

    Example: gait personal model.gaitref patient/ -o traj.csv
    """
    from gaitcli.dataset import resolve_inputs
    from gaitcli.io.tables import table_format, write_table
    from gaitcli.personal import trajectory_table
    from gaitcli.scoring import load_model

    table_format(out)
    files = resolve_inputs(inputs, manifest)
    guard_run(out, [*files, manifest, model_path])
    model = load_model(checked_model(model_path))
    if subject:
        files = [dataclasses.replace(f, subject=subject) for f in files]
    with open_backend(1, None) as backend:
        legs, failures = analyse_files(files, model.side, model.pipeline, "read", backend)
    table, skipped = trajectory_table(model, legs, MIN_PHASE_CYCLES)
    for why in skipped:
        err.print(f"gait: {why}; no personal trajectory", markup=False)
    write_table(table, out)
    if failures:
        raise typer.Exit(1)


def main() -> None:
    """Console entry point (``gait`` and ``python -m gaitcli``).

    Messages on stderr never fail for want of an encoding (``PYTHONIOENCODING=ascii``):
    characters it cannot hold are written as escapes.
    """
    try:
        sys.stderr.reconfigure(errors="backslashreplace")
    except (AttributeError, ValueError):
        pass
    app()
