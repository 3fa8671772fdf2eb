"""``gait ingest`` through typer's runner: output table, formats, exit codes."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from conftest import real_file
from gaitcli.cli import app

runner = CliRunner()


def test_ingest_csv_to_stdout(mvnx_factory, tmp_path):
    (tmp_path / "P01").mkdir()
    path, ja = mvnx_factory("P01/walk.mvnx", n=20)
    res = runner.invoke(app, ["ingest", str(path)])
    assert res.exit_code == 0, res.output
    df = pd.read_csv(io.StringIO(res.stdout))
    assert list(df.columns) == ["file", "subject", "side", "frame", "time_s", "hip_flex_deg", "knee_flex_deg",
                                "q1", "q2", "u1", "u2", "heel_contact", "toe_contact"]
    assert len(df) == 40 and set(df.side) == {"left", "right"} and set(df.subject) == {"P01"}
    left = df[df.side == "left"]
    np.testing.assert_allclose(left.hip_flex_deg, ja[:, 18, 2])
    np.testing.assert_allclose(left.q2, np.deg2rad(-ja[:, 19, 2]))


def test_ingest_jsonl_and_side_and_manifest(mvnx_factory, tmp_path):
    path, _ = mvnx_factory("a.mvnx", n=10, version="3")
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,subject,session\na.mvnx,patient-7,2026-01-02\n")
    out = tmp_path / "o.jsonl"
    res = runner.invoke(app, ["ingest", str(path), "--side", "right", "--manifest", str(manifest), "-o", str(out)])
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 10 and {r["side"] for r in rows} == {"right"}
    assert {r["subject"] for r in rows} == {"patient-7"}
    assert rows[0]["heel_contact"] is None  # v3: contacts unknown -> blank/null


def test_bad_file_reported_others_processed(mvnx_factory, tmp_path):
    good, _ = mvnx_factory("good.mvnx", n=10)
    bad = tmp_path / "bad.mvnx"
    bad.write_text("<mvnx")
    res = runner.invoke(app, ["ingest", str(good), str(bad)])
    assert res.exit_code == 1
    assert res.stderr.count("\n") == 1 and res.stderr.startswith(f"gait: error: {bad}:")
    assert len(pd.read_csv(io.StringIO(res.stdout))) == 20


def test_upper_body_refused_exit_1():
    res = runner.invoke(app, ["ingest", str(real_file("upper_body_mvn2019.mvnx"))])
    assert res.exit_code == 1
    assert "legs were not tracked" in res.stderr and "Traceback" not in res.stderr


def test_usage_errors_exit_2(tmp_path):
    assert runner.invoke(app, ["ingest", str(tmp_path / "missing.mvnx")]).exit_code == 2
    assert runner.invoke(app, ["ingest", "--bogus"]).exit_code == 2
    res = runner.invoke(app, ["ingest", str(tmp_path), "-o", str(tmp_path / "x.xlsx")])
    assert res.exit_code == 2 and "unknown output extension" in res.stderr


def test_help_has_example():
    res = runner.invoke(app, ["ingest", "--help"])
    assert res.exit_code == 0 and "Example:" in res.stdout


def test_ingest_reads_only_angles_and_contacts(mvnx_factory, tmp_path):
    # the table is made of jointAngle and footContacts: a broken position block (which gait cycles needs)
    # leaves the rows unchanged; a broken jointAngle block still fails
    good, _ = mvnx_factory("good.mvnx", n=30)
    broken, _ = mvnx_factory("broken.mvnx", n=30, frame_hook=lambda i, b: b.update(position="1 2") if i == 3 else None)
    rows = [runner.invoke(app, ["ingest", str(p), "--jobs", "1"]) for p in (good, broken)]
    assert [r.exit_code for r in rows] == [0, 0]
    assert rows[0].stdout.replace("good.mvnx", "broken.mvnx") == rows[1].stdout
    res = runner.invoke(app, ["cycles", str(broken), "--jobs", "1"])
    assert res.exit_code == 1 and "frame 3: position: expected 69 numbers, found 2" in res.stderr
    angles, _ = mvnx_factory("angles.mvnx", n=30,
                             frame_hook=lambda i, b: b.update(jointAngle="1 2") if i == 3 else None)
    res = runner.invoke(app, ["ingest", str(angles), "--jobs", "1"])
    assert res.exit_code == 1 and "frame 3: jointAngle: expected 66 numbers, found 2" in res.stderr
