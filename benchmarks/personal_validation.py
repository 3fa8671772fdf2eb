"""Issue #22 acceptance numbers: the personal healthy reference on simulated subjects.

Trains a reference model on simulated healthy subjects (or loads ``--model``),
simulates held-out subjects (healthy at slow and fast cadences, and gait
patterns at severity 1), and prints per phase the RMS (deg) of hip and knee
between the subject and (a) their personal healthy reference, (b) the cohort
average template, and (c) the ground-truth personal reference (true Table II
constraint, true healthy policy of the simulator), with the mean signed
and end-of-phase differences.  Run from the repository root:

    PYTHONPATH=$PWD python benchmarks/personal_validation.py --size small
    PYTHONPATH=$PWD python benchmarks/personal_validation.py --size large
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gaitcli.dataset import InputFile
from gaitcli.kinematics import flexion_from_state
from gaitcli.model import ReferenceModel
from gaitcli.personal import personal_reference, personal_trajectory
from gaitcli.samples import collect_samples
from gaitcli.sim_patterns import parse_pattern
from gaitcli.simulate import TABLE_II_A, LinearPolicy, simulate_dataset

SIZES = {  # (training subjects, training cadences, cycles, extra train args)
    "small": (["S1", "S2", "S3"], (95, 125), 6, ["--rbf-step1", "10", "--rbf-step2", "20"]),
    "large": (["S1", "S2", "S3", "S4", "S5"], (85, 100, 115, 130, 145), 10, []),
}
CASES = [("healthy", 85, "S6"), ("healthy", 135, "S6"), ("healthy", 85, "S7"), ("healthy", 135, "S7"),
         ("stiff-knee", 120, "S6"), ("crouch", 110, "S6"), ("short-step", 110, "S6")]


def train(root: Path, size: str) -> ReferenceModel:
    from typer.testing import CliRunner

    from gaitcli.cli import app

    subjects, cadences, cycles, extra = SIZES[size]
    simulate_dataset(root / "ref", subjects=subjects, cadences=cadences, n_cycles=cycles, seed=2)
    res = CliRunner().invoke(app, ["train", str(root / "ref"), "-o", str(root / "m.gaitref"), "--side", "left",
                                   "--jobs", "1", *extra])
    assert res.exit_code == 0, res.output
    return ReferenceModel.load(root / "m.gaitref")


def fmt(pairs) -> str:
    return " ".join(f"{h:5.2f}/{k:5.2f}" for h, k in pairs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", choices=sorted(SIZES), default="small")
    ap.add_argument("--model", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        model = ReferenceModel.load(args.model) if args.model else train(root, args.size)
        truth_rows = {k + 1: TABLE_II_A[k] for k in range(3)}
        print("case                  | personal RMS hip/knee per phase | template RMS        | truth-personal RMS "
              "| personal mean diff | truth mean diff | personal end diff | truth end diff | constraint deg")
        for pattern, cadence, subject in CASES:
            d = root / f"{pattern}_{cadence}_{subject}"
            simulate_dataset(d, subjects=[subject], cadences=(cadence,), n_cycles=6, seed=7,
                             pattern=parse_pattern(pattern, 1.0))
            legs = [lc for f in sorted(d.rglob("*.mvnx")) for lc in model.pipeline.analyse_file(InputFile(f, subject),
                                                                                               "left")]
            s = collect_samples(legs)
            rate = legs[0].leg.rate_hz
            ref, _ = personal_reference(s, model.constraint_, model.policy_.predict, model.curves_["mean"], rate)
            Xt = personal_trajectory(s, truth_rows, LinearPolicy(), 1.0 / rate)
            hip, knee = flexion_from_state(s.X)
            ht, kt = flexion_from_state(Xt)
            D = np.column_stack([hip - ht, knee - kt])
            t_rms = [np.sqrt((D[s.phase == k] ** 2).mean(0)) for k in ref.phases]
            t_mean = [D[s.phase == k].mean(0) for k in ref.phases]
            last = np.r_[(np.diff(s.phase) != 0) | (np.diff(s.cycle) != 0), True]
            t_end = [D[last & (s.phase == k)].mean(0) for k in ref.phases]
            print(f"{pattern:10s} {cadence:3d} {subject} | {fmt(ref.rms_deg)} | {fmt(ref.template_rms_deg)} | "
                  f"{fmt(t_rms)} | {fmt(ref.mean_diff_deg)} | {fmt(t_mean)} | {fmt(ref.end_diff_deg)} | {fmt(t_end)} | "
                  f"{' '.join(f'{model.constraint_[k].theta_deg:.1f}' for k in ref.phases)}")
            print(f"    {ref.sentence()}")


if __name__ == "__main__":
    main()
