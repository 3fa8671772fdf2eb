"""Issue #20 acceptance of ``gait calibrate-events`` on real C3D trials it was not made from (skipped without ../shared).

* Treadmill SI02: split fixed in advance at the middle of the trial (``0.5 * (first + last
  frame time)``); calibrate with ``--window-s :MID`` on the file events of the first half, check
  with ``--check`` and ``--window-s MID:`` on the second, and the other way round.  The detector
  always sees the whole trial, never the events.
* The six children's straight overground walks: leave one child (= one file) out; the
  calibration of the other five is checked on the held-out file.  Pooled over the six folds.
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from conftest import REAL, real_file
from gaitcli.cli import app

runner = CliRunner()
SIDES = ("left", "right")


def table(res) -> pd.DataFrame:
    assert res.exit_code == 0, res.output
    return pd.read_csv(io.StringIO(res.stdout)).set_index(["side", "event"])


def calibrate_and_check(cal_files, check_files, tmp_path, *extra_cal, extra_check=(), events="velocity"):
    cal = tmp_path / f"{events}.json"
    table(runner.invoke(app, ["calibrate-events", *map(str, cal_files), "--events", events, "--reference", "file",
                              *extra_cal, "-o", str(cal)]))
    return table(runner.invoke(app, ["calibrate-events", *map(str, check_files), "--reference", "file", "--check",
                                     str(cal), *extra_check]))


@pytest.mark.parametrize("events", ["velocity", "zeni"])
def test_treadmill_calibrated_on_one_half_meets_the_acceptance_on_the_other(tmp_path, events):
    from gaitcli.io.c3d import read_c3d

    path = real_file("treadmill_si02_gaitalytics.c3d")
    t = read_c3d(path).time_s
    mid = f"{0.5 * (t[0] + t[-1]):.3f}"
    for fit, held in ((f":{mid}", f"{mid}:"), (f"{mid}:", f":{mid}")):
        df = calibrate_and_check([path], [path], tmp_path, "--window-s", fit, extra_check=("--window-s", held),
                                 events=events)
        assert df.calibrated.all()
        for side in SIDES:
            hs, to = df.loc[(side, "heel_strike")], df.loc[(side, "toe_off")]
            assert hs.n_matched >= hs.n_reference - 1 and hs.n_matched >= 5
            assert hs.mae_ms <= 10.0 and abs(hs.mean_ms) <= 5.0, (events, fit, side, hs.to_dict())
            assert to.mae_ms <= 20.0, (events, fit, side, to.to_dict())


def test_children_leave_one_child_out_removes_the_bias(tmp_path):
    walks = sorted(REAL.glob("biomechzoo_children/*/*.c3d.gz"))
    if not walks:
        pytest.skip("../shared/data/real/biomechzoo_children not available")
    manifest = pd.read_csv(REAL / "biomechzoo_children" / "manifest.csv")
    straight = {p.split("/")[-1] + ".gz" for p in manifest[manifest.condition == "Straight"].path}
    walks = [w for w in walks if w.name in straight]
    assert len(walks) == 6
    pooled = {}
    for held in walks:
        folder = tmp_path / held.name.split(".")[0]
        folder.mkdir()
        df = calibrate_and_check([w for w in walks if w != held], [held], folder)
        for key, row in df.iterrows():
            n = int(row.n_matched)
            # rows carry mean and MAE of each fold; pool them weighted by the matched events
            acc = pooled.setdefault(key, [0, 0.0, 0.0])
            acc[0] += n
            acc[1] += n * (row.mean_ms if n else 0.0)
            acc[2] += n * (row.mae_ms if n else 0.0)
    for side in SIDES:
        n, total, abs_total = pooled[(side, "heel_strike")]
        assert n >= 12
        # uncalibrated on the same events: -7.7 / -11.5 ms bias, 9.2 / 13.1 ms MAE (docs/validation.md)
        assert abs(total / n) <= 5.0 and abs_total / n <= 10.0, (side, total / n, abs_total / n)
        n, total, abs_total = pooled[(side, "toe_off")]
        assert abs(total / n) <= 5.0 and abs_total / n <= 10.0, (side, total / n, abs_total / n)


def test_treadmill_force_plates_are_a_reference_too(tmp_path):
    import json

    path = real_file("treadmill_si02_gaitalytics.c3d")
    out = tmp_path / "plates.json"
    df = table(runner.invoke(app, ["calibrate-events", str(path), "--reference", "forceplate", "-o", str(out)]))
    cal = json.loads(out.read_text())
    assert cal["reference"] == "forceplate"
    for side in SIDES:
        hs = df.loc[(side, "heel_strike")]
        assert hs.n_reference >= 10 and hs.n_matched >= hs.n_reference - 1
        # velocity against the plates before correction: a few ms (docs/validation.md), never Zeni's -25 ms
        assert abs(hs.mean_ms) <= 6.0 and hs.mae_ms <= 12.0
        assert cal["sides"][side]["heel_strike_s"] == pytest.approx(-hs.mean_ms / 1000.0, abs=1e-6)
