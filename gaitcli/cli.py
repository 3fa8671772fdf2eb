"""The ``gait`` command line: argument parsing and printing only.

Exit codes: 0 ok, 1 input or data error, 2 usage error (130 on Ctrl-C).
Errors are one line on stderr, ``gait: error: <file>: <where>: <what>``;
``gait --debug ...`` shows the traceback instead.  Data goes to stdout,
progress and messages to stderr.
"""

from __future__ import annotations

import functools
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Callable, Iterable, Optional, TypeVar

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from gaitcli import __version__
from gaitcli.errors import GaitError, GaitUsageError

app = typer.Typer(
    name="gait",
    help="Clinical gait analysis: nullspace reference policies and the approximate policy difference (APD).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
err = Console(stderr=True, highlight=False, soft_wrap=True)
_state = {"debug": False}

T = TypeVar("T")


class Side(str, Enum):
    left = "left"
    right = "right"
    both = "both"


def fail(error: GaitError) -> None:
    """Print the one-line error and exit with its code."""
    err.print(f"gait: error: {error.one_line()}", markup=False)
    raise typer.Exit(error.exit_code)


def command(fn: Callable) -> Callable:
    """Map library errors to exit codes; no traceback unless ``--debug``."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except GaitError as exc:
            if _state["debug"]:
                raise
            fail(exc)
        except KeyboardInterrupt:
            err.print("gait: interrupted; no output written", markup=False)
            raise typer.Exit(130) from None
        except BrokenPipeError:
            sys.stderr.close()
            raise typer.Exit(0) from None
        except Exception as exc:  # last resort: still one line, still exit 1
            if _state["debug"]:
                raise
            err.print(
                f"gait: error: internal error {type(exc).__name__}: {' '.join(str(exc).split())[:300]} "
                "(run with --debug for the traceback)",
                markup=False,
            )
            raise typer.Exit(1) from None

    return wrapper


def progress_bar(total: int, label: str) -> Progress:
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


def each_with_progress(items: list[T], label: str, fn: Callable[[T], object]) -> tuple[list, int]:
    """Apply ``fn`` to each item; report failures on one line each and go on.

    Returns the successful results and the number of failures.
    """
    results, failures = [], 0
    with progress_bar(len(items), label) as bar:
        task = bar.add_task(label, total=len(items))
        for item in items:
            try:
                results.append(fn(item))
            except GaitUsageError:
                raise
            except GaitError as exc:
                if _state["debug"]:
                    raise
                err.print(f"gait: error: {exc.one_line()}", markup=False)
                failures += 1
            bar.advance(task)
    return results, failures


@app.callback()
def main_callback(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks instead of one-line errors.")] = False,
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.")] = False,
) -> None:
    """Clinical gait analysis after Lin, Howard & Vijayakumar (Robotica 2014).

    Example: gait demo
    """
    _state["debug"] = debug
    if version:
        typer.echo(f"gait {__version__}")
        raise typer.Exit(0)


Inputs = Annotated[list[Path], typer.Argument(help="Recordings (.mvnx, .mvnx.gz) or directories searched recursively.")]
Out = Annotated[Optional[str], typer.Option("-o", "--out", help="Output file; format from the extension (.csv, .jsonl, .parquet). Default: CSV on stdout.")]
ManifestOpt = Annotated[Optional[Path], typer.Option("--manifest", help="CSV with columns path,subject[,group,session,condition]; its subject wins over the folder name.")]
SideOpt = Annotated[Side, typer.Option("--side", help="Which leg(s).")]


@app.command()
@command
def ingest(
    inputs: Inputs,
    out: Out = None,
    side: SideOpt = Side.both,
    manifest: ManifestOpt = None,
    sg_window_s: Annotated[float, typer.Option(help="Savitzky-Golay window for u = dq/dt, seconds.")] = 0.075,
    sg_order: Annotated[int, typer.Option(help="Savitzky-Golay polynomial order.")] = 3,
) -> None:
    """Turn MVNX exports into a tidy table of hip and knee angles, one row per frame and side.

    Columns: file, subject, side, frame, time_s, hip_flex_deg, knee_flex_deg, q1, q2
    (two-link state, rad), u1, u2 (dq/dt, rad/s), heel_contact, toe_contact.

    Example: gait ingest sample_data/reference -o frames.csv
    """
    import pandas as pd

    from gaitcli.dataset import resolve_inputs
    from gaitcli.ingest import FRAME_COLUMNS, frames_table, load_legs
    from gaitcli.io.tables import table_format, write_table
    from gaitcli.kinematics import DerivativeFilter

    table_format(out)
    derivative = DerivativeFilter(window_s=sg_window_s, order=sg_order)
    files = resolve_inputs(inputs, manifest)
    tables, failures = each_with_progress(
        files, "ingest", lambda f: frames_table(f, load_legs(f, side.value, derivative=derivative))
    )
    df = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=list(FRAME_COLUMNS))
    write_table(df, out)
    if failures:
        raise typer.Exit(1)


def main() -> None:
    """Console entry point (``gait`` and ``python -m gaitcli``)."""
    app()
