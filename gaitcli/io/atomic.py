"""Write outputs atomically and only from runs that finish: temporary file, rename, roll back on failure.

Three guarantees, for every file gaitcli writes:

* **In full or not at all** (:func:`atomic_path`): the output is written to a
  temporary ``.NAME.PID.XXXXXXXX.part`` file in the target directory and
  renamed into place only when it is complete.  A ``.part`` file left by a
  killed run (its PID no longer alive) is removed by the next write into the
  same folder.
* **Only from a run that finishes** (:func:`output_transaction`): inside a
  transaction (the CLI opens one per command) every replaced file is kept as a
  hard link until the run ends; when the run fails (an exception, or a
  non-zero exit) each new output is removed and each replaced one restored,
  byte for byte.  Within the run, a file already renamed into place can be
  read back (the model's checksum, the demo's report).
* **Checked before the work** (:func:`check_output`): ``-o`` must name a file
  that can be created: not a directory or device, not one of the run's own
  inputs (same inode, after symlinks), in a writable place with room for a
  first block, with a name the file system accepts.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Iterator

from gaitcli.errors import GaitDataError, GaitUsageError

#: Bytes written (and removed) by :func:`check_output` to show that the target's file system has room.
PROBE_BYTES = 64 * 1024
#: Characters of the target's name kept in its temporary names (a long name must not overflow NAME_MAX).
_NAME_KEPT = 80

_transactions: list["_Transaction"] = []


class _Transaction:
    """The outputs renamed into place during one run: (target, hard link to the replaced file or None)."""

    def __init__(self) -> None:
        self.entries: list[tuple[Path, Path | None]] = []

    def commit(self) -> None:
        for _, backup in self.entries:
            if backup is not None:
                with contextlib.suppress(FileNotFoundError):
                    backup.unlink()

    def rollback(self) -> list[Path]:
        undone = []
        for target, backup in reversed(self.entries):
            with contextlib.suppress(FileNotFoundError):
                if backup is not None:
                    os.replace(backup, target)
                else:
                    target.unlink()
            undone.append(target)
        return undone[::-1]


@contextlib.contextmanager
def output_transaction(keep: Callable[[BaseException], bool] = lambda exc: False,
                       on_rollback: Callable[[Path], None] = lambda path: None) -> Iterator[None]:
    """Outputs written inside stay only if the block finishes.

    Parameters
    ----------
    keep : callable, optional
        ``keep(exc)`` is True for an exception that still counts as success
        (the CLI's ``Exit(0)``).
    on_rollback : callable, optional
        Called with each output that was removed or restored.
    """
    tx = _Transaction()
    _transactions.append(tx)
    try:
        yield
    except BaseException as exc:
        _transactions.remove(tx)
        if keep(exc):
            tx.commit()
        else:
            for path in tx.rollback():
                on_rollback(path)
        raise
    _transactions.remove(tx)
    tx.commit()


def _part_prefix(target: Path) -> str:
    return f".{target.name[:_NAME_KEPT]}."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _part_pid(name: str) -> int | None:
    """The writer's PID of a temporary name ``.NAME.PID.XXXXXXXX.part`` of :func:`atomic_path`, else None."""
    if not (name.startswith(".") and name.endswith(".part")):
        return None
    parts = name[1:-len(".part")].rsplit(".", 2)
    if len(parts) != 3 or not parts[0] or not parts[1].isdigit() or not parts[2].replace("_", "").isalnum():
        return None
    return int(parts[1])


def remove_stale_parts(target: str | Path) -> list[Path]:
    """Remove the ``.part`` files in ``target``'s folder whose writing process is gone; returns them.

    Only names of the form ``.NAME.PID.XXXXXXXX.part`` written by
    :func:`atomic_path` are considered, for any target in the folder (a run
    killed while writing one output is cleaned up by the next run that writes
    any output there); a live PID (this host) keeps its file.
    """
    target = Path(target)
    directory = target.parent if str(target.parent) else Path(".")
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            pid = _part_pid(entry.name)
            if pid is not None and pid != os.getpid() and not _pid_alive(pid):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


def _temp_in(directory: Path, target: Path) -> Path:
    fd, tmp = tempfile.mkstemp(prefix=f"{_part_prefix(target)}{os.getpid()}.", suffix=".part", dir=directory)
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; rename it into place on success.

    On any exception (including ``KeyboardInterrupt``) the temporary file is
    removed and ``target`` is left untouched.  Inside an
    :func:`output_transaction` the replaced file is kept until the
    transaction ends, so a failing run restores it.
    """
    target = Path(target)
    directory = target.parent if str(target.parent) else Path(".")
    directory.mkdir(parents=True, exist_ok=True)
    remove_stale_parts(target)
    tmp_path = _temp_in(directory, target)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
    try:
        yield tmp_path
        backup = None
        if _transactions and (target.is_file() or target.is_symlink()):
            backup = _temp_in(directory, target)
            backup.unlink()
            try:
                if target.is_symlink():
                    raise OSError("a symlink is moved aside, so that it is restored as a symlink")
                os.link(target, backup)  # the old bytes stay reachable until the run succeeds
            except OSError:
                os.replace(target, backup)  # no hard links here (or a symlink): move it aside instead
        os.replace(tmp_path, target)
        if _transactions:
            _transactions[-1].entries.append((target, backup))
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _name_max(directory: Path) -> int:
    try:
        return os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def _existing_ancestor(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_output(out: str | Path | None, inputs: Iterable[str | Path] = (), *, what: str = "output") -> None:
    """Check, before any work, that ``out`` can be written by this run; ``None`` or ``-`` is stdout.

    Parameters
    ----------
    out : str or Path or None
    inputs : iterable of str or Path
        Files the run reads (recordings, manifest, model, score files); ``out``
        may be none of them (compared by device and inode, after symlinks).
    what : str
        What the output is, for the messages ("output", "model", "report").

    Raises
    ------
    GaitUsageError
        ``out`` is a directory, a device/FIFO/socket, one of the inputs, has a
        name too long for the file system, or lies under a file.
    GaitDataError
        The place cannot be written (permissions, read-only, full): the
        operating system's reason, before any work is done.
    """
    if out is None or str(out) == "-":
        return
    path = Path(out)
    name = str(out)
    if str(out).endswith(os.sep) or path.name in ("", ".", ".."):
        raise GaitUsageError(f"names a directory; expected a file name for the {what}", file=name)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise GaitUsageError(f"file name too long for the file system; choose a shorter {what} name",
                                 file=name[:120] + "...") from None
        if exc.errno == errno.ENOTDIR:
            raise GaitUsageError(f"a part of the path is a file, not a directory; expected a folder for the {what}",
                                 file=name) from None
        raise GaitDataError(f"cannot use as {what}: {exc.strerror}", file=name) from None
    if st is not None:
        import stat as _stat

        if _stat.S_ISDIR(st.st_mode):
            raise GaitUsageError(f"is a directory; expected a file name for the {what}", file=name)
        if not _stat.S_ISREG(st.st_mode):
            raise GaitUsageError(f"not a regular file (a device, FIFO or socket); the {what} must be a file "
                                 "(omit -o, or use -, for standard output)", file=name)
        for item in inputs:
            try:
                if _same_file(st, os.stat(item)):
                    raise GaitUsageError(f"is also an input of this run ({item}); choose another {what} name",
                                         file=name)
            except OSError:
                continue
    ancestor = _existing_ancestor(path.parent if str(path.parent) else Path("."))
    if not ancestor.is_dir():
        raise GaitUsageError(f"{ancestor} is a file, not a directory; expected a folder for the {what}", file=name)
    if len(os.fsencode(path.name)) > _name_max(ancestor):
        raise GaitUsageError(f"file name is {len(os.fsencode(path.name))} bytes, more than the file system allows "
                             f"({_name_max(ancestor)}); choose a shorter {what} name", file=name[:120] + "...")
    directory = Path(os.path.abspath(path.parent))
    if ancestor != directory:  # folders still to be made: their parent must be writable
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise GaitDataError(f"cannot create folders in {ancestor} (not writable or read-only)", file=name)
        return
    _probe(directory, path, name)


def check_output_dir(directory: str | Path, *, what: str = "output folder") -> None:
    """Check, before any work, that files can be written in ``directory`` (made if missing).

    Raises
    ------
    GaitUsageError
        ``directory`` is an existing file, or lies under one.
    GaitDataError
        Not writable, read-only or full.
    """
    directory = Path(directory)
    name = str(directory)
    try:
        st = os.stat(directory)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise GaitUsageError(f"cannot use as {what}: {exc.strerror}", file=name[:120]) from None
    if st is not None and not os.path.isdir(directory):
        raise GaitUsageError(f"exists and is not a directory; expected a {what}", file=name)
    ancestor = _existing_ancestor(directory)
    if not ancestor.is_dir():
        raise GaitUsageError(f"{ancestor} is a file, not a directory; expected a {what}", file=name)
    if st is None:
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise GaitDataError(f"cannot create folders in {ancestor} (not writable or read-only)", file=name)
        return
    _probe(Path(os.path.abspath(directory)), directory / ".gait-probe", name)


def _probe(directory: Path, target: Path, name: str) -> None:
    """Create, fill with :data:`PROBE_BYTES` and remove a temporary file of ``target`` in ``directory``."""
    try:
        probe = _temp_in(directory, target)
    except OSError as exc:
        raise GaitDataError(f"cannot write in {directory}: {exc.strerror}", file=name) from None
    try:
        with open(probe, "wb") as fh:
            fh.write(bytes(PROBE_BYTES))
    except OSError as exc:
        raise GaitDataError(f"cannot write in {directory}: {exc.strerror}", file=name) from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
