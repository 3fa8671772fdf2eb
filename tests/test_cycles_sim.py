"""Events, cycles and Table II phases on simulated MVNX against the simulator's ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gaitcli.dataset import InputFile
from gaitcli.gaitcycle import CycleOptions, analyse_leg, cycles_table
from gaitcli.ingest import load_legs
from gaitcli.simulate import simulate_dataset


def errors(paths):
    hs_err, boundary_err, n_cycles, n_true = [], [], 0, 0
    for p in paths:
        truth = json.loads(p.with_name(p.name.replace(".mvnx", ".truth.json")).read_text())
        item = InputFile(p, p.parent.name)
        for lc in (analyse_leg(item, leg, CycleOptions()) for leg in load_legs(item, "both")):
            t = truth[lc.leg.side]
            # a heel contact already on at frame 0 is not a heel strike (no rising edge)
            n_true += sum(1 for h in t["heel_strike_frames"][:-1] if h > 0)
            detected = lc.leg.frame_index[lc.events.heel_strikes]
            for h in t["heel_strike_frames"]:
                if 0 < h < lc.leg.frame_index[-1]:
                    hs_err.append(np.min(np.abs(detected - h)))
            for pc in lc.phased:
                for starts, key in zip(pc.starts[1:], ("phase2_frames", "phase3_frames")):
                    boundary_err.append(np.min(np.abs(np.array(t[key]) - lc.leg.frame_index[starts])))
            n_cycles += len(lc.accepted)
    return np.array(hs_err), np.array(boundary_err), n_cycles, n_true


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_heel_strikes_and_phases_match_ground_truth(tmp_path, noise):
    paths = simulate_dataset(tmp_path, subjects=["S1", "S4", "S7"], cadences=(93, 119, 140), n_cycles=8,
                             noise_sd=noise, seed=4)  # fmt: skip
    hs, boundaries, n_cycles, n_true = errors(paths)
    assert hs.size >= 130 and np.mean(hs <= 1) >= 0.99
    assert n_cycles == n_true  # every complete cycle of the recording is found and accepted
    if noise == 0.0:
        assert np.mean(boundaries <= 2) >= 0.99
    else:  # the phase-1 end (r1 < -0.8 r1^0, slow foot at the end of stance) under 0.5 deg noise
        assert np.mean(boundaries <= 2) >= 0.93


def test_cycles_table_columns_and_cadence(tmp_path):
    paths = simulate_dataset(tmp_path, subjects=["S2"], cadences=(119,), n_cycles=6, seed=2)
    item = InputFile(paths[0], "S2")
    df = cycles_table([analyse_leg(item, leg, CycleOptions()) for leg in load_legs(item, "both")])
    for col in ("file", "subject", "side", "cycle", "start_s", "end_s", "duration_s", "phase2_s", "phase3_s",
                "stance_pct", "cadence_spm", "speed_mps", "accepted", "reason", "stride_time_si_pct"):
        assert col in df.columns
    ok = df[df.accepted]
    np.testing.assert_allclose(ok.cadence_spm, 120.0 / ok.duration_s)
    assert (ok.phase2_s > ok.start_s).all() and (ok.phase3_s > ok.phase2_s).all() and (ok.end_s > ok.phase3_s).all()
