"""MVN Analyze Excel exports (.xlsx) and per-sheet CSV sets: the same Recording, cycles and scores as MVNX;
angle-only exports; hostile workbooks refused in one line with bounded memory."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import zipfile

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from gaitcli.cli import app
from gaitcli.dataset import discover
from gaitcli.errors import GaitDataError
from gaitcli.io import mvn_excel_writer as writer
from gaitcli.io import mvn_sheets as names
from gaitcli.io import read_recording
from gaitcli.io.mvnx import read_mvnx
from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS
from gaitcli.io.xlsx_guard import _decode_refs, open_workbook_zip, scan_sheet, sheet_parts

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """A simulated trial (no foot contacts) as MVNX, workbook, CSV set and angle-only workbook, one folder each."""
    from gaitcli.simulate import simulate_trial, write_trial

    root = tmp_path_factory.mktemp("excel")
    sim = simulate_trial("S4", 100, n_cycles=6, seed=7)
    mvnx, _ = write_trial(sim, root / "mvnx" / "S4" / "walk.mvnx", contacts=False)
    rec = read_mvnx(mvnx, segments=SEGMENTS)
    sheets = writer.mvn_sheets_of(rec)
    info = writer.info_rows(rec.meta.frame_rate_hz)
    xlsx = writer.write_workbook(root / "xlsx" / "S4" / "walk.xlsx", rec.frame_index, sheets, info)
    key = writer.write_csv_set(root / "csv" / "S4", "walk", rec.frame_index, sheets, info)
    angles = writer.write_workbook(root / "angles" / "S4" / "walk.xlsx", rec.frame_index,
                                   {names.ANGLES: sheets[names.ANGLES]}, info)
    return {"root": root, "mvnx": mvnx, "xlsx": xlsx, "csv": key, "angles": angles, "rec": rec, "sheets": sheets,
            "info": info}


def test_names_cover_mvn_body_model():
    assert len(names.SEGMENT_NAMES) == 23 and len(names.JOINT_NAMES) == 22
    assert names.joint_columns("jRightHip") == ("Right Hip Abduction/Adduction", "Right Hip Internal/External Rotation",
                                                "Right Hip Flexion/Extension")
    assert names.joint_columns("jLeftAnkle")[2] == "Left Ankle Dorsiflexion/Plantarflexion"
    assert names.segment_columns("RightUpperLeg", names.POSITION_AXES) == ("Right Upper Leg x", "Right Upper Leg y",
                                                                          "Right Upper Leg z")
    assert names.segment_columns("Pelvis", names.QUATERNION_AXES)[0] == "Pelvis q0"


@pytest.mark.parametrize("kind", ["xlsx", "csv"])
def test_same_recording_as_mvnx(trial, kind):
    a = read_recording(trial["mvnx"])
    b = read_recording(trial[kind])
    assert b.meta.frame_rate_hz == a.meta.frame_rate_hz and b.meta.joints == a.meta.joints
    np.testing.assert_array_equal(b.frame_index, a.frame_index)
    np.testing.assert_array_equal(b.time_s, a.time_s)
    np.testing.assert_array_equal(b.joint_angles, a.joint_angles)
    assert set(b.positions) == set(a.positions) == set(b.orientations)
    for s in a.positions:
        np.testing.assert_array_equal(b.positions[s], a.positions[s])
        np.testing.assert_array_equal(b.orientations[s], a.orientations[s])
    # the knee and ankle points estimated from the segment origins agree with the body model's pos_b
    for seg, pts in b.meta.points.items():
        for label, offset in pts.items():
            np.testing.assert_allclose(offset, a.meta.points[seg][label], atol=2e-6)
    assert b.contacts is None and any("no foot contacts" in n for n in b.meta.notes)


def test_workbook_written_by_openpyxl_reads_the_same(trial, tmp_path):
    openpyxl = pytest.importorskip("openpyxl")
    rec = trial["rec"]
    book = openpyxl.Workbook(write_only=True)
    gi = book.create_sheet(names.INFO)
    for row in trial["info"]:
        gi.append(list(row))
    for name, (cols, values) in trial["sheets"].items():
        sheet = book.create_sheet(name)
        sheet.append([names.FRAME, *cols])
        for frame, row in zip(rec.frame_index.tolist(), values.tolist()):
            sheet.append([frame, *row])
    path = tmp_path / "walk.xlsx"
    book.save(path)
    a, b = read_recording(trial["xlsx"]), read_recording(path)
    np.testing.assert_array_equal(b.joint_angles, a.joint_angles)
    np.testing.assert_array_equal(b.positions["RightFoot"], a.positions["RightFoot"])


def _cycles(path, *extra):
    res = invoke("cycles", path, "--events", "zeni", *extra)
    assert res.exit_code == 0, res.output
    return pd.read_csv(io.StringIO(res.stdout)).drop(columns=["file", "subject"])


def test_cycles_and_scores_match_mvnx(trial, tmp_path):
    from gaitcli.simulate import simulate_dataset

    base = _cycles(trial["mvnx"])
    assert base.accepted.sum() >= 8
    for kind in ("xlsx", "csv"):
        pd.testing.assert_frame_equal(_cycles(trial[kind]), base, check_exact=False, rtol=1e-9)
    simulate_dataset(tmp_path / "ref", subjects=["S1", "S2"], cadences=(95, 110), n_cycles=6, seed=1)
    model = tmp_path / "m.gaitref"
    res = invoke("train", tmp_path / "ref", "-o", model, "--side", "left", "--events", "zeni", "--rbf-step1", "10",
                 "--rbf-step2", "20", "--jobs", "1")
    assert res.exit_code == 0, res.output
    scores = {}
    for kind in ("mvnx", "xlsx", "csv"):
        res = invoke("score", model, trial[kind], "--format", "json", "--jobs", "1")
        assert res.exit_code == 0, res.output
        (line,) = [json.loads(x) for x in res.stdout.splitlines() if x.strip()]
        scores[kind] = line
    for kind in ("xlsx", "csv"):
        a, b = scores["mvnx"], scores[kind]
        assert b["n_cycles"] == a["n_cycles"] > 0
        _assert_numbers_close(b["apd"], a["apd"])


def _assert_numbers_close(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_numbers_close(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_numbers_close(x, y)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    else:
        assert a == b


def test_angles_only_workbook_yields_cycles(trial):
    rec = read_recording(trial["angles"])
    assert rec.positions == {} and any("segment positions were not exported" in n for n in rec.meta.notes)
    res = invoke("cycles", trial["angles"])
    assert res.exit_code == 0, res.output
    table = pd.read_csv(io.StringIO(res.stdout))
    # detectors that need only angles (shank; height where shank's events fail their check, issue #34)
    assert set(table.events) <= {"shank", "height"} and table.accepted.sum() >= 8
    res = invoke("cycles", trial["angles"], "--events", "velocity")
    assert res.exit_code == 2 and "needs complete foot and pelvis positions" in res.output


def test_discover_finds_workbooks_and_csv_sets(trial):
    found = discover([trial["root"] / "xlsx", trial["root"] / "csv"])
    assert found == [trial["xlsx"], trial["csv"]]
    companion = trial["csv"].with_name(f"walk_{names.POSITION}.csv")
    assert discover([companion, trial["csv"]]) == [trial["csv"]]


def test_ingest_reads_angles_only(trial):
    res = invoke("ingest", trial["xlsx"])
    assert res.exit_code == 0, res.output
    table = pd.read_csv(io.StringIO(res.stdout))
    left = table[table.side == "left"]
    np.testing.assert_array_equal(left.hip_flex_deg, trial["rec"].joint_angle("jLeftHip")[:, 2])


def test_stream_reads_every_segment(trial):
    from gaitcli.stream import read_for_stream

    rec = read_for_stream(trial["xlsx"])
    assert set(rec.positions) == set(SEGMENTS) and rec.meta.joints == tuple(JOINTS)
    np.testing.assert_array_equal(rec.positions["Head"], trial["rec"].positions["Head"])


# ----------------------------------------------------------------------------- hostile input


def _sheets(trial, **change):
    out = dict(trial["sheets"])
    out.update(change)
    return {k: v for k, v in out.items() if v is not None}


def _one_line_error(path, *words):
    res = invoke("cycles", path)
    assert res.exit_code == 1, res.output
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output, res.output
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def test_missing_sheet_and_renamed_column(trial, tmp_path):
    rec = trial["rec"]
    path = writer.write_workbook(tmp_path / "a.xlsx", rec.frame_index, _sheets(trial, **{names.ANGLES: None}),
                                 trial["info"])
    _one_line_error(path, "a.xlsx", 'sheet "Joint Angles ZXY"', "no such sheet")
    cols, values = trial["sheets"][names.ANGLES]
    renamed = [c.replace("Right Knee Flexion/Extension", "Right Knee Flex") for c in cols]
    path = writer.write_workbook(tmp_path / "b.xlsx", rec.frame_index, _sheets(trial, **{names.ANGLES: (renamed, values)}),
                                 trial["info"])
    _one_line_error(path, "b.xlsx", 'sheet "Joint Angles ZXY"', 'no column "Right Knee Flexion/Extension"')
    path = writer.write_workbook(tmp_path / "c.xlsx", rec.frame_index, trial["sheets"], None)
    _one_line_error(path, "c.xlsx", 'sheet "General Information"')
    pos_cols, pos = trial["sheets"][names.POSITION]
    path = writer.write_workbook(tmp_path / "d.xlsx", rec.frame_index[::-1].copy(), trial["sheets"], trial["info"])
    _one_line_error(path, "d.xlsx", 'column "Frame": row 3', "expected increasing frame numbers")


def _patch_sheet(src, dst, sheet_no, edit):
    """Copy a workbook, passing one sheet's XML through ``edit``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == f"xl/worksheets/sheet{sheet_no}.xml":
                data = edit(data)
            zout.writestr(item, data)
    return dst


def test_text_and_formula_cells(trial, tmp_path):
    # sheet 2 is Joint Angles ZXY; its cell AW5 (Right Knee Flexion/Extension, row 5) made text, then a formula
    path = _patch_sheet(trial["xlsx"], tmp_path / "t.xlsx", 2, lambda d: _replace_cell(
        d, b"AW5", b'<c r="AW5" t="inlineStr"><is><t>n/a</t></is></c>'))
    _one_line_error(path, "t.xlsx", 'sheet "Joint Angles ZXY"', 'column "Right Knee Flexion/Extension": row 5',
                    "text 'n/a', expected a number")
    path = _patch_sheet(trial["xlsx"], tmp_path / "f.xlsx", 2, lambda d: _replace_cell(
        d, b"AW5", b'<c r="AW5"><f>AW4*2</f><v>1</v></c>'))
    _one_line_error(path, "f.xlsx", 'sheet "Joint Angles ZXY"', "formulas")
    key = trial["csv"]
    folder = tmp_path / "csv"
    folder.mkdir()
    for f in key.parent.iterdir():
        (folder / f.name).write_bytes(f.read_bytes())
    text = (folder / key.name).read_text().splitlines()
    cells = text[3].split(",")
    cells[48] = "oops"  # Right Knee Flexion/Extension
    text[3] = ",".join(cells)
    (folder / key.name).write_text("\n".join(text) + "\n")
    _one_line_error(folder / key.name, key.name, 'column "Right Knee Flexion/Extension": row 4', "text 'oops', expected a number")
    (folder / f"walk_{names.INFO}.csv").unlink()
    _one_line_error(folder / key.name, "General Information")


def _replace_cell(data: bytes, ref: bytes, new: bytes) -> bytes:
    start = data.index(b'<c r="' + ref + b'"')
    end = data.index(b"</c>", start) + 4
    return data[:start] + new + data[end:]


def _hostile_workbook(path, sheet_xml: bytes):
    """A workbook with a valid General Information and the given Joint Angles ZXY XML (sheet 2)."""
    plain = writer.write_workbook(path.with_name("plain-" + path.name), np.arange(1),
                                  {names.ANGLES: ([], np.empty((1, 0)))}, writer.info_rows(120.0))
    return _patch_sheet(plain, path, 2, lambda _: sheet_xml)


_HEAD = b'<worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main"><sheetData>'


def _read_in_child(path, limit_gb=3):
    """Read a workbook in a child process whose address space is capped (a dense grid would abort it)."""
    code = ("import resource,sys; resource.setrlimit(resource.RLIMIT_AS, (%d << 30, %d << 30))\n"
            "from gaitcli.io import read_recording\nfrom gaitcli.errors import GaitDataError\n"
            "try:\n    read_recording(sys.argv[1])\nexcept GaitDataError as e:\n    print(e.one_line()); sys.exit(1)\n"
            % (limit_gb, limit_gb))
    return subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)


def test_far_cell_and_million_empty_rows_are_refused_in_bounded_memory(tmp_path):
    far = _hostile_workbook(tmp_path / "far.xlsx", _HEAD + b'<row r="1"><c r="A1" t="inlineStr"><is><t>Frame</t></is>'
                            b'</c></row><row r="1048576"><c r="XFD1048576"><v>1</v></c></row></sheetData></worksheet>')
    rows = b"".join(b'<row r="%d"/>' % i for i in range(2, 1_000_002))
    empty = _hostile_workbook(tmp_path / "empty.xlsx", _HEAD + b'<row r="1"><c r="A1" t="inlineStr"><is><t>Frame</t>'
                              b"</is></c></row>" + rows + b'<row r="1000002"><c r="BZ1000002" s="1"/></row>'
                              b"</sheetData></worksheet>")
    for path in (far, empty):
        res = _read_in_child(path)
        assert res.returncode == 1, (res.returncode, res.stderr[-500:])
        assert "cells span" in res.stdout and 'sheet "Joint Angles ZXY"' in res.stdout
        assert len(res.stdout.strip().splitlines()) == 1


def test_zip_bomb_and_not_a_zip(tmp_path):
    bomb = _hostile_workbook(tmp_path / "bomb.xlsx", _HEAD + b" " * (64 << 20) + b"</sheetData></worksheet>")
    with zipfile.ZipFile(bomb) as zf:
        info = zf.getinfo("xl/worksheets/sheet2.xml")
        assert info.file_size / info.compress_size > 200
    _one_line_error(bomb, "bomb.xlsx", "zip bomb", "xl/worksheets/sheet2.xml")
    fake = tmp_path / "fake.xlsx"
    fake.write_text("Frame,Right Hip\n1,2\n")
    _one_line_error(fake, "fake.xlsx", "not a readable .xlsx workbook")


def test_scan_sheet_measures_the_grid(trial):
    rec = trial["rec"]
    zf = open_workbook_zip(str(trial["xlsx"]))
    parts = sheet_parts(zf, str(trial["xlsx"]))
    assert list(parts) == [names.INFO, *trial["sheets"]]
    extent = scan_sheet(zf, parts[names.ANGLES], "x", names.ANGLES)
    assert (extent.rows, extent.columns) == (rec.n_frames + 1, 1 + 3 * 22)
    assert extent.cells == extent.rows * extent.columns


def _decode(ref: str) -> tuple[int, int]:
    letters = "".join(ch for ch in ref if ch.isalpha())
    col = 0
    for ch in letters:
        col = col * 26 + ord(ch) - 64
    return int(ref[len(letters):]) - 1, col - 1


def test_decode_refs_against_plain_python():
    rng = np.random.default_rng(0)
    refs = ["A1", "Z9", "AA10", "AZ100", "ZZ65536", "XFD1048576", "B2"]
    for _ in range(200):
        n = int(rng.integers(1, 4))
        refs.append("".join(chr(65 + int(x)) for x in rng.integers(0, 26, n)) + str(int(rng.integers(1, 9_999_999))))
    win = np.frombuffer(b"".join((r + '"').encode().ljust(12, b"x") for r in refs), np.uint8).reshape(-1, 12)
    np.testing.assert_array_equal(_decode_refs(win), np.array([_decode(r) for r in refs]))
    bad = np.frombuffer(b'1A"xxxxxxxxx' + b'A"xxxxxxxxxx' + b"AAAA1\"xxxxxx" + b'A12345678"xx', np.uint8).reshape(-1, 12)
    assert (_decode_refs(bad)[:, 0] > 1_048_576).all()


def test_guard_errors_name_the_sheet(tmp_path):
    path = _hostile_workbook(tmp_path / "noref.xlsx", _HEAD + b'<row r="1"><c t="inlineStr"><is><t>Frame</t></is></c>'
                             b"</row></sheetData></worksheet>")
    with pytest.raises(GaitDataError, match='sheet "Joint Angles ZXY".*without a reference'):
        read_recording(path)
