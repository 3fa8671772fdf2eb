"""The README's "Guarantees", one class of fault at a time (issue 23).

* Data loss: ``-o`` naming an input, a failing run, an unusable output place,
  SIGKILL of a parallel run, stale ``.part`` files.
* Bounds: FIFOs and devices, size caps, line length and JSON depth of scores,
  ``--phases equal:K``, ``--jobs``, ``--scheduler``; memory asserted with a hard
  ``RLIMIT_AS`` on the child process.
* Injection: HTML (text and attributes), Markdown, CSV formulas, ``$`` in plots.
* Options: every numeric option of every command given NaN, inf, -1, 0 and
  1e30 exits 0 or with one line, never ``internal error``.

Every failing case asserts the exit code, the single ``gait: error:`` line
and, where an output existed, that it is byte-identical afterwards.
"""

from __future__ import annotations

import csv
import io
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import lxml.html
import pytest
import typer
from typer.testing import CliRunner

from conftest import make_mvnx
from gaitcli.cli import app
from gaitcli.io.atomic import atomic_path, output_transaction, remove_stale_parts

REPO = Path(__file__).resolve().parents[1]
PAYLOAD = '"><img src=x onerror=alert(1)>'
runner = CliRunner()


# --------------------------------------------------------------------------- helpers


def invoke(*args, **kwargs):
    return runner.invoke(app, [str(a) for a in args], **kwargs)


def error_line(code: int, stderr: str, expected_code: int, fragment: str = "") -> str:
    """The run exited with ``expected_code`` and printed exactly one ``gait: error:`` line holding ``fragment``."""
    errors = [ln for ln in stderr.splitlines() if ln.startswith("gait: error:")]
    assert code == expected_code, f"exit {code}, stderr {stderr!r}"
    assert len(errors) == 1, f"expected one error line, got {stderr!r}"
    assert "Traceback" not in stderr and "internal error" not in stderr, stderr
    others = [ln for ln in stderr.splitlines() if not ln.startswith("gait: ")]  # notes are "gait: ..." too
    assert not others, f"unexpected stderr lines {others!r}"
    assert fragment in errors[0], errors[0]
    return errors[0]


def child(*args, env: dict | None = None, limit_as_mb: int | None = None, stdin=None, stdout=subprocess.DEVNULL,
          timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``python -m gaitcli ARGS`` in a child process, optionally under a hard address-space limit."""
    full_env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                    OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    full_env.update(env or {})

    def limit():
        if limit_as_mb is not None:
            resource.setrlimit(resource.RLIMIT_AS, (limit_as_mb << 20, limit_as_mb << 20))

    return subprocess.run([sys.executable, "-m", "gaitcli", *map(str, args)], env=full_env, cwd=str(REPO),
                          stdin=stdin, stdout=stdout, stderr=subprocess.PIPE, timeout=timeout, preexec_fn=limit,
                          text=True)


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture(scope="module")
def rec(tmp_path_factory) -> Path:
    """A tiny valid recording (20 frames: no gait cycles) of subject S1."""
    folder = tmp_path_factory.mktemp("rec") / "S1"
    folder.mkdir()
    path, _ = make_mvnx(folder / "walk.mvnx", n=20)
    return path


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """(reference folder, model path, a test recording, its score JSON lines) from a small simulated cohort."""
    from gaitcli.simulate import simulate_dataset

    root = tmp_path_factory.mktemp("cohort")
    simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(95, 115), n_cycles=6, seed=1)
    (test,) = simulate_dataset(root / "test", subjects=["S4"], cadences=(100,), n_cycles=6, seed=7)
    model = root / "m.gaitref"
    res = invoke("train", root / "ref", "-o", model, "--side", "left", "--rbf-step1", "10", "--rbf-step2", "20",
                 "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    scores = root / "scores.jsonl"
    res = invoke("score", model, test, "--format", "json", "-o", scores, "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    return root / "ref", model, test, scores


# --------------------------------------------------------------------------- data loss


def test_output_naming_an_input_is_refused_before_any_work(tmp_path, cohort, monkeypatch):
    ref, model, test, scores = cohort
    data = tmp_path / "ref"
    shutil.copytree(ref, data)
    recording = sorted(data.rglob("*.mvnx"))[0]
    linked = tmp_path / "linked.csv"
    os.link(recording, linked)  # another name of the same inode
    symlinked = tmp_path / "symlinked.csv"
    symlinked.symlink_to(recording)
    manifest = tmp_path / "man.csv"
    manifest.write_text(f"path,subject\n{recording},P1\n")
    copies = {p: p.read_bytes() for p in (recording, model, scores, manifest)}
    from gaitcli.model import ReferenceModel

    monkeypatch.setattr(ReferenceModel, "fit", lambda *a, **k: pytest.fail("training started"))
    cases = [
        ("train", data, "-o", recording),
        ("train", data, "-o", symlinked),
        ("ingest", recording, "-o", linked),
        ("ingest", "--manifest", manifest, "-o", manifest.with_suffix(".csv")),
        ("cycles", data, "-o", symlinked),
        ("score", model, test, "--format", "json", "-o", model),
        ("report", scores, "--model", model, "-o", scores),
        ("report", scores, "--model", model, "-o", model),
    ]
    for args in cases:
        res = invoke(*args)
        error_line(res.exit_code, res.stderr, 2, "is also an input of this run")
    for path, old in copies.items():
        assert path.read_bytes() == old, path


@pytest.mark.parametrize("command", ["ingest", "cycles", "score"])
def test_failing_run_never_replaces_or_creates_an_output(tmp_path, cohort, command):
    _, model, test, _ = cohort
    bad = tmp_path / "S9" / "bad.mvnx"
    bad.parent.mkdir()
    bad.write_bytes(test.read_bytes()[:3000])
    out = tmp_path / ("out.jsonl" if command == "score" else "out.csv")
    old = os.urandom(2048)
    out.write_bytes(old)
    head = ("score", model) if command == "score" else (command,)
    tail = ("--format", "json") if command == "score" else ()
    for inputs in ([bad], [test, bad]):  # every input fails; one of two fails
        res = invoke(*head, *inputs, "-o", out, *tail, "--jobs", "1")
        error_line(res.exit_code, res.stderr, 1, str(bad))
        assert "not written" in res.stderr
        assert out.read_bytes() == old
        res = invoke(*head, *inputs, "-o", tmp_path / ("new" + out.suffix), *tail, "--jobs", "1")
        assert res.exit_code == 1
        assert listing(tmp_path) == sorted(["S9", out.name])


def test_transaction_restores_replaced_files_and_removes_new_ones(tmp_path):
    old, new = tmp_path / "old.txt", tmp_path / "new.txt"
    old.write_bytes(b"earlier")
    with pytest.raises(RuntimeError):
        with output_transaction():
            for target in (old, new):
                with atomic_path(target) as tmp:
                    tmp.write_bytes(b"this run")
            assert old.read_bytes() == b"this run"  # in place and readable while the run goes on
            raise RuntimeError("the run fails later")
    assert old.read_bytes() == b"earlier" and listing(tmp_path) == ["old.txt"]
    with pytest.raises(typer.Exit):
        with output_transaction(keep=lambda e: isinstance(e, typer.Exit) and not e.exit_code):
            with atomic_path(old) as tmp:
                tmp.write_bytes(b"kept")
            raise typer.Exit(0)
    assert old.read_bytes() == b"kept" and listing(tmp_path) == ["old.txt"]
    link = tmp_path / "link.txt"
    link.symlink_to(old)
    with pytest.raises(KeyboardInterrupt):
        with output_transaction():
            with atomic_path(link) as tmp:
                tmp.write_bytes(b"this run")
            raise KeyboardInterrupt
    assert link.is_symlink() and link.read_bytes() == b"kept" and listing(tmp_path) == ["link.txt", "old.txt"]


def test_stale_part_files_of_dead_runs_are_removed(tmp_path):
    target = tmp_path / "frames.csv"
    dead = subprocess.Popen(["true"])
    dead.wait()
    alive = subprocess.Popen(["sleep", "30"])
    try:
        stale = tmp_path / f".frames.csv.{dead.pid}.abc123.part"
        live = tmp_path / f".frames.csv.{alive.pid}.def456.part"
        other = tmp_path / f".other.csv.{dead.pid}.xyz.part"
        for p in (stale, live, other):
            p.write_text("partial")
        with atomic_path(target) as tmp:
            tmp.write_text("complete\n")
        # every dead run's file in the folder goes, whichever output it was writing; the live one stays
        assert listing(tmp_path) == sorted([live.name, "frames.csv"])
        other.write_text("partial")
        assert remove_stale_parts(tmp_path / "frames.csv") == [other]
    finally:
        alive.kill()
        alive.wait()


def test_output_place_checked_before_any_work(tmp_path, cohort, monkeypatch):
    ref, _, _, _ = cohort
    from gaitcli.model import ReferenceModel

    monkeypatch.setattr(ReferenceModel, "fit", lambda *a, **k: pytest.fail("training started"))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    (tmp_path / "adir.gaitref").mkdir()
    cases = [
        (tmp_path / "adir.gaitref", 2, "is a directory"),
        (a_file / "m.gaitref", 2, "is a file, not a directory"),
        ("/dev/full", 2, "not a regular file"),
        (tmp_path / ("m" * 300 + ".gaitref"), 2, "too long"),
    ]
    for out, code, fragment in cases:
        res = invoke("train", ref, "-o", out)
        error_line(res.exit_code, res.stderr, code, fragment)
    for ro in ("/sys", "/proc"):
        if not os.access(ro, os.W_OK) or not (Path(ro) / "x").parent.is_dir():
            res = invoke("train", ref, "-o", f"{ro}/m.gaitref")
            error_line(res.exit_code, res.stderr, 1, "cannot write in")
    assert listing(tmp_path) == ["a_file", "adir.gaitref"]


@pytest.mark.slow
def test_full_disk_found_before_training(tmp_path, cohort):
    """A file-size limit (``ulimit -f``) stands for a full disk: the 64 KiB probe fails before any work."""
    ref, _, _, _ = cohort
    out = tmp_path / "m.gaitref"
    script = ("import resource, runpy, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (16384, 16384)); "
              "sys.argv = ['gait', *sys.argv[1:]]; runpy.run_module('gaitcli', run_name='__main__')")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", script, "train", str(ref), "-o", str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    error_line(proc.returncode, proc.stderr, 1, "File too large")
    assert "Step 2" not in proc.stderr and listing(tmp_path) == []
    assert time.monotonic() - t0 < 60


@pytest.mark.slow
def test_stdout_full_and_ascii_encoding_are_one_line_errors(rec, tmp_path):
    with open("/dev/full", "w") as full:
        proc = child("ingest", rec, stdout=full)
    error_line(proc.returncode, proc.stderr, 1, "<stdout>: cannot write: No space left on device")
    accented = tmp_path / "Zoë" / "walk.mvnx"
    accented.parent.mkdir()
    shutil.copy(rec, accented)
    proc = child("ingest", accented, env={"PYTHONIOENCODING": "ascii"}, stdout=subprocess.PIPE)
    error_line(proc.returncode, proc.stderr, 1, "encoding ascii cannot write '\\xeb'")


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_sigkill_of_parallel_train_leaves_no_worker(tmp_path, cohort):
    ref, _, _, _ = cohort
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "gaitcli", "train", str(ref), "-o", str(tmp_path / "m.gaitref"),
                             "--jobs", "2"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = _children(proc.pid)
            assert proc.poll() is None, "training ended before its workers were seen"
        assert len(workers) >= 2, workers
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(map(_alive, workers)), "workers survived the SIGKILL of their parent"
    finally:
        for pid in [proc.pid, *workers]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
    assert not (tmp_path / "m.gaitref").exists()


# --------------------------------------------------------------------------- bounds


def test_fifos_devices_and_directories_are_refused_as_inputs(tmp_path, rec, cohort):
    _, model, _, scores = cohort
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    cases = [
        (("score", "/dev/zero", rec), "not a regular file"),
        (("score", fifo, rec), "not a regular file"),
        (("score", tmp_path, rec), "is a directory"),
        (("ingest", "--manifest", "/dev/zero"), "not a regular file"),
        (("ingest", "--manifest", fifo), "not a regular file"),
        (("report", scores, "--model", "/dev/urandom", "-o", tmp_path / "r.html"), "not a regular file"),
        (("report", fifo, "--model", model, "-o", tmp_path / "r.html"), "not a regular file"),
        (("ingest", fifo), "not a regular file"),
    ]
    for args, fragment in cases:
        res = invoke(*args)
        error_line(res.exit_code, res.stderr, 2, fragment)


@pytest.mark.slow
def test_model_members_are_capped_before_decompression(tmp_path, rec):
    path = tmp_path / "big_meta.gaitref"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        with zf.open("meta.json", "w") as fh:
            block = b" " * (1 << 20)
            for _ in range(1024):  # 1 GiB of blanks, about 1 MB on disk
                fh.write(block)
        zf.writestr("checksum.sha256", "0" * 64)
    assert path.stat().st_size < 8 << 20
    proc = child("score", path, rec, limit_as_mb=1024)
    error_line(proc.returncode, proc.stderr, 1, "meta.json: 1073741824 bytes uncompressed; expected at most 32 MiB")


@pytest.mark.slow
def test_report_bounds_line_length_and_json_depth(tmp_path, cohort):
    _, model, _, _ = cohort
    long_line = tmp_path / "long.jsonl"
    with open(long_line, "w") as fh:
        fh.write('{"subject": "' + "x" * (64 << 20) + '"}\n')
    with open(long_line) as stdin:
        proc = child("report", "-", "--model", model, "-o", tmp_path / "r.html", stdin=stdin, limit_as_mb=1024)
    error_line(proc.returncode, proc.stderr, 1, "<stdin>: line 1: line longer than 16 MiB")
    res = invoke("report", long_line, "--model", model, "-o", tmp_path / "r.html")
    error_line(res.exit_code, res.stderr, 1, "long.jsonl: line 1: line longer than 16 MiB")
    deep = "[" * 100_000 + "]" * 100_000 + "\n"
    res = invoke("report", "-", "--model", model, "-o", tmp_path / "r.html", input=deep)
    error_line(res.exit_code, res.stderr, 1, "<stdin>: line 1: JSON nested deeper than 32 levels")
    assert listing(tmp_path) == ["long.jsonl"]


def test_manifest_caps(tmp_path, rec):
    big_field = tmp_path / "field.csv"
    big_field.write_text(f"path,subject\n{rec},{'x' * (200 << 10)}\n")
    res = invoke("ingest", "--manifest", big_field)
    error_line(res.exit_code, res.stderr, 1, "fields are at most 128 KiB")
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as fh:
        fh.truncate(65 << 20)  # sparse: no disk used
    res = invoke("ingest", "--manifest", huge)
    error_line(res.exit_code, res.stderr, 1, "a manifest file is at most 64 MiB")


@pytest.mark.slow
def test_memory_bounded_for_hostile_sizes(tmp_path, rec):
    """Refused in a child whose address space is capped at 1 GiB (the run itself needs about 500 MB)."""
    proc = child("cycles", rec, "--phases", "equal:100000000", limit_as_mb=1024)
    error_line(proc.returncode, proc.stderr, 2, "equal:K with K from 1 to 20")
    proc = child("score", "/dev/zero", rec, limit_as_mb=1024)
    error_line(proc.returncode, proc.stderr, 2, "not a regular file")
    proc = child("train", rec, "-o", tmp_path / "m.gaitref", "--rbf-step1", "2:1000000000000:1", limit_as_mb=1024)
    error_line(proc.returncode, proc.stderr, 2, "--rbf-step1")


def test_jobs_capped_at_the_core_count(rec):
    from gaitcli.parallel import available_cores, resolve_jobs

    notes = []
    assert resolve_jobs(10**30, note=notes.append) == available_cores()
    assert notes == [f"--jobs {10**30} capped at the {available_cores()} available cores"]
    assert resolve_jobs(0) == available_cores() and resolve_jobs(1) == 1
    res = invoke("ingest", rec, "--jobs", "64")
    assert res.exit_code == 0
    assert f"gait: note: --jobs 64 capped at the {available_cores()} available cores" in res.stderr


def test_scheduler_address_checked_and_timeout_short(rec):
    for address in ("tcp://127.0.0.1", "127.0.0.1", "tcp://:8786", "tcp://h:0", "tcp://h:99999", "ucx://h:1",
                    "http://h:80/x"):
        res = invoke("ingest", rec, "--scheduler", address)
        error_line(res.exit_code, res.stderr, 2, "expected HOST:PORT or tcp://HOST:PORT")
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    res = invoke("ingest", rec, "--scheduler", "tcp://127.0.0.1:9")  # nothing listens on the discard port
    error_line(res.exit_code, res.stderr, 2, "cannot reach the Dask scheduler")
    assert time.monotonic() - t0 < 30


# --------------------------------------------------------------------------- injection


def test_every_string_field_is_escaped_in_html_and_markdown(tmp_path, cohort):
    _, model, test, _ = cohort
    folder = tmp_path / PAYLOAD
    folder.mkdir()
    recording = folder / (PAYLOAD + " $x$ $.mvnx")
    shutil.copy(test, recording)
    manifest = tmp_path / "man.csv"
    with open(manifest, "w", newline="") as fh:
        csv.writer(fh).writerows([("path", "subject", "session", "condition", "group"),
                                  (str(recording), PAYLOAD + "\n# Injected\n<script>alert(1)</script> $1",
                                   PAYLOAD + " $a", PAYLOAD, PAYLOAD)])
    scores = tmp_path / "s.jsonl"
    res = invoke("score", model, "--manifest", manifest, "--by", "session", "--format", "json", "-o", scores,
                 "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    rows = [json.loads(line) for line in scores.read_text().splitlines()]
    for row in rows:
        row["baselines"][PAYLOAD] = 0.5
        row["version"] = PAYLOAD
    scores.write_text("".join(json.dumps(r) + "\n" for r in rows))
    html, md = tmp_path / "r.html", tmp_path / "r.md"
    for out in (html, md):
        res = invoke("report", scores, "--model", model, "-o", out)
        assert res.exit_code == 0, res.stderr
    doc = lxml.html.fromstring(html.read_bytes())
    assert not doc.xpath("//script") and not doc.xpath("//@onerror")
    assert all(src.startswith("data:image/png;base64,") for src in doc.xpath("//img/@src"))
    text = html.read_text()
    assert "<img src=x" not in text and "&quot;&gt;&lt;img src=x onerror=alert(1)&gt;" in text
    assert PAYLOAD in doc.text_content()  # shown as text, exactly
    keys = doc.xpath("//@data-key") + doc.xpath("//@data-field") + doc.xpath("//@data-subject")
    assert any(PAYLOAD in k for k in keys)
    markdown = md.read_text()
    assert "<script>" not in markdown and "<img" not in markdown
    assert not any(line.startswith("# Injected") for line in markdown.splitlines())
    assert "&lt;script&gt;" in markdown


def test_csv_cells_are_spreadsheet_safe(tmp_path, cohort):
    _, model, test, _ = cohort
    formula = '=HYPERLINK("http://x.invalid","click")'
    manifest = tmp_path / "man.csv"
    with open(manifest, "w", newline="") as fh:
        csv.writer(fh).writerows([("path", "subject"), (str(test), formula)])
    outputs = {}
    for command in ("ingest", "cycles"):
        outputs[command] = tmp_path / f"{command}.csv"
        res = invoke(command, "--manifest", manifest, "-o", outputs[command], "--jobs", "1")
        assert res.exit_code == 0, res.stderr
    outputs["score"] = tmp_path / "score.csv"
    res = invoke("score", model, "--manifest", manifest, "--format", "csv", "-o", outputs["score"], "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    for command, path in outputs.items():
        rows = list(csv.DictReader(io.StringIO(path.read_text())))
        assert rows and {r["subject"] for r in rows} == {"'" + formula}, command
        for r in rows:
            for key, cell in r.items():
                if cell.startswith(("=", "+", "@", "\t", "\r")):
                    pytest.fail(f"{command}: {key} = {cell!r}")
                if cell.startswith("-"):
                    float(cell)  # only numbers may start with a minus sign
    assert any(r["q1"].startswith("-") for r in csv.DictReader(io.StringIO(outputs["ingest"].read_text())))


def test_fast_csv_rows_equal_pandas_to_csv(tmp_path, cohort):
    from gaitcli.dataset import InputFile
    from gaitcli.ingest import frames_csv, frames_table
    from gaitcli.pipeline import Pipeline

    _, _, test, _ = cohort
    (tmp_path / "v3").mkdir()
    v3, _ = make_mvnx(tmp_path / "v3" / "w.mvnx", n=40, version="3")  # no contacts: blank cells
    for path, subject in ((test, "S4"), (v3, 'a,"quoted" name')):
        item = InputFile(path, subject)
        legs = Pipeline().legs(item, "both")
        expected = frames_table(item, legs).to_csv(index=False, header=False, lineterminator="\n")
        assert frames_csv(item, legs) == expected


def test_number_cells_match_pandas_for_awkward_values():
    import numpy as np
    import pandas as pd

    from gaitcli.io.tables import number_cells

    rng = np.random.default_rng(3)
    values = np.concatenate([rng.normal(size=2000), 10.0 ** rng.uniform(-30, 30, 2000),
                             [0.0, -0.0, 1e16, 1e15, 1e-4, 1e-5, np.inf, -np.inf, np.nan, 5e-324]])
    table = pd.DataFrame({"v": values, "w": 0})  # two columns: a blank alone on a line would be written ""
    expected = [line[:-2] for line in table.to_csv(index=False, header=False, lineterminator="\n").splitlines()]
    assert number_cells(values) == expected


# --------------------------------------------------------------------------- silent wrong output


def test_subject_of_a_symlinked_recording_is_the_path_as_given(tmp_path, rec):
    store = tmp_path / "store"
    store.mkdir()
    for i, subject in enumerate(("P1", "P2"), 1):
        shutil.copy(rec, store / f"t{i}.mvnx")
        (tmp_path / "cohort" / subject).mkdir(parents=True)
        (tmp_path / "cohort" / subject / "walk.mvnx").symlink_to(store / f"t{i}.mvnx")
    out = tmp_path / "frames.csv"
    res = invoke("ingest", tmp_path / "cohort", "-o", out, "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert sorted({r["subject"] for r in rows}) == ["P1", "P2"]


def test_filter_window_of_no_more_frames_than_the_order_is_refused(tmp_path, rec):
    # 60 Hz: 0.05 s is 3 frames, not more than order 3
    res = invoke("ingest", rec, "--sg-window-s", "0.05", "--sg-order", "3")
    error_line(res.exit_code, res.stderr, 1, "is 3 frames at 60 Hz; expected more frames than --sg-order 3")
    for args in (("--sg-order", "0"), ("--sg-order", "-1"), ("--sg-window-s", "nan"), ("--sg-window-s", "inf"),
                 ("--sg-window-s", "-1")):
        res = invoke("ingest", rec, *args)
        error_line(res.exit_code, res.stderr, 2, f"Invalid value for '{args[0]}'")


NUMERIC_TEXT_OPTIONS = {"simulate": {"--cadences": "{}"}, "train": {"--rbf-step1": "{}", "--phases": "equal:{}"},
                        "cycles": {"--phases": "equal:{}"}}
HOSTILE_NUMBERS = ("nan", "inf", "-1", "0", "1e30", "1000000000000000000000000000000")


def _numeric_options() -> dict[str, list[str]]:
    command = typer.main.get_command(app)
    found = {}
    for name, sub in command.commands.items():
        opts = [p.opts[-1] for p in sub.params if p.param_type_name == "option"
                and getattr(p.bare_type(), "__name__", p.bare_type()) in ("int", "float")]
        if opts or name in NUMERIC_TEXT_OPTIONS:
            found[name] = opts + list(NUMERIC_TEXT_OPTIONS.get(name, {}))
    return found


def test_every_numeric_option_with_hostile_values(tmp_path, rec, cohort):
    _, model, _, _ = cohort
    options = _numeric_options()
    assert set(options["ingest"]) >= {"--sg-window-s", "--sg-order", "--jobs"}
    assert set(options["train"]) >= {"--event-offset", "--rbf-step2", "--cv-folds", "--seed", "--min-cycle-s",
                                     "--max-cycle-s", "--jobs"}
    a_file = tmp_path / "not_a_folder"
    a_file.write_text("")
    base = {  # cheap runs: valid values end quickly, with exit 0 or a one-line data/usage error
        "ingest": ("ingest", rec),
        "cycles": ("cycles", rec),
        "calibrate-events": ("calibrate-events", rec, "-o", tmp_path / "cal.json"),
        "train": ("train", rec, "-o", tmp_path / "m.gaitref"),
        "score": ("score", model, rec, "--format", "json"),
        "simulate": ("simulate", a_file),
        "stream": ("stream", rec, "--speed", "max", "--to", "127.0.0.1:9"),
        "live": ("live", model, "--port", "0", "--duration", "0.2"),
    }
    seen = 0
    for command, opts in options.items():
        for opt in opts:
            for value in HOSTILE_NUMBERS:
                text = NUMERIC_TEXT_OPTIONS.get(command, {}).get(opt, "{}").format(value)
                res = invoke(*base[command], opt, text, "--jobs", "1") if opt != "--jobs" and "--jobs" in opts \
                    else invoke(*base[command], opt, text)
                seen += 1
                if res.exit_code != 0:
                    error_line(res.exit_code, res.stderr, res.exit_code)
                    assert res.exit_code in (1, 2), (command, opt, value, res.stderr)
                    if value in ("nan", "inf", "1e30") or (value.startswith("1000") and opt != "--jobs"):
                        assert res.exit_code == 2, (command, opt, value, res.stderr)  # --jobs is capped instead
    assert seen >= 20 * len(HOSTILE_NUMBERS)


def test_issue_list_of_unhandled_exceptions(tmp_path, rec):
    existing = tmp_path / "existing"
    existing.write_text("keep")
    long_name = tmp_path / ("a" * 300 + ".mvnx")
    cases = [
        (("ingest", long_name), 2, "File name too long"),
        (("ingest", rec, "-o", tmp_path / ("b" * 300 + ".csv")), 2, "too long"),
        (("demo", "--out", existing), 2, "exists and is not a directory"),
        (("ingest", rec, "-o", tmp_path), 2, "unknown output extension"),
        (("cycles", rec, "-o", "/dev/full"), 2, "unknown output extension"),
        (("train", rec, "-o", "/dev/full"), 2, "not a regular file"),
        (("ingest", rec, "--scheduler", "tcp://127.0.0.1"), 2, "expected HOST:PORT"),
        (("simulate", tmp_path / "sim", "--seed", "-1"), 2, "--seed"),
        (("simulate", tmp_path / "sim", "--cadences", "0"), 2, "--cadences"),
        (("simulate", tmp_path / "sim", "--cadences", "-106"), 2, "--cadences"),
        (("simulate", tmp_path / "sim", "--cadences", "nan"), 2, "--cadences"),
        (("simulate", tmp_path / "sim", "--subjects", ","), 2, "--subjects"),
        (("simulate", existing, "--subjects", "S1"), 2, "exists and is not a directory"),
        (("train", rec, "-o", tmp_path / "m.gaitref", "--event-offset", "99999999999999999999"), 2, "--event-offset"),
        (("train", rec, "-o", tmp_path / "m.gaitref", "--max-cycle-s", "inf"), 2, "--max-cycle-s"),
        (("ingest", "--jobs", "abc", rec), 2, "--jobs"),
    ]
    for args, code, fragment in cases:
        res = invoke(*args)
        error_line(res.exit_code, res.stderr, code, fragment)
    assert existing.read_text() == "keep" and listing(tmp_path) == ["existing"]


def test_version_alone_and_one_line_usage_errors():
    proc = child("--version", stdout=subprocess.PIPE)
    assert proc.returncode == 0 and proc.stdout == f"gait {__import__('gaitcli').__version__}\n"
    proc = child("ingest", "--no-such-option")
    error_line(proc.returncode, proc.stderr, 2, "ingest: No such option: --no-such-option")
    assert len(proc.stderr.splitlines()) == 1
