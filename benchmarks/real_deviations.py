"""Does the label see known deviations added to real healthy walks? (issue #33)

    python benchmarks/real_deviations.py [--children DIR] [--treadmill FILE] [--out FILE.json]

Real recordings, not the simulator: the six typically developing children of
``../shared/data/real/biomechzoo_children`` (Plug-in Gait C3D, both trials of each child, both legs)
and the treadmill trial ``../shared/data/real/treadmill_si02_gaitalytics.c3d``.

Split (fixed before any tuning): leave one child out.  For each child the reference is trained on
the other five (``gait train`` defaults, both legs); the held-out child is scored unmodified and with
each deviation added to one leg's joint angles in both of its trials (first the right leg, then the
left), everything else of the recordings left as it was (the file's events, the other leg, the
other joints).  Development targets (used while the method was built): HC002D, HC030A, HC031A;
acceptance targets: HC032A, HC033A, HC036A and the treadmill trial (scored against all six
children).  The deviations and their severities (fixed before tuning):

* ``stiff-knee s``: knee flexion excursion reduced by ``s`` (30 %, 60 %) about the trial's minimum
  knee flexion of that leg;
* ``crouch k/h``: knee flexion +k deg and hip flexion +h deg through the cycle (10/5, 20/10);
* ``hip-ext E``: hip extension limited by E deg (5, 10): the most extended 1.5 E deg of the trial's
  hip range squeezed to a third of it, so the peak extension is E deg less.

Each leg is counted by four labels: the paper's whole APD (``apd_label``), the APD of each phase
against its own limit, the speed-matched kinematic features, and the combined ``label`` of
``gait score``; a leg the APD cannot assess (too few cycles, or speeds the reference never walked)
counts under "kinematic" and "combined" with its kinematic label, and as not assessable under the
APD's columns.  Controls: the unmodified legs and the other leg of every deviated trial.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gaitcli.io  # noqa: E402
from gaitcli.dataset import InputFile, resolve_inputs  # noqa: E402
from gaitcli.kinematics import JOINTS  # noqa: E402
from gaitcli.model import ReferenceModel  # noqa: E402
from gaitcli.pipeline import Pipeline  # noqa: E402
from gaitcli.recording import Recording  # noqa: E402
from gaitcli.samples import subject_partitions  # noqa: E402
from gaitcli.scoring import NotAssessable, score_legs  # noqa: E402

SHARED = ROOT.parent / "shared" / "data" / "real"
DEV = ("HC002D", "HC030A", "HC031A")
FLEX = 2  # flexion/extension component of a joint angle


def _flexion(rec: Recording, joint: str, change: Callable[[np.ndarray], np.ndarray]) -> Recording:
    j = rec.meta.joints.index(joint)
    angles = rec.joint_angles.copy()
    angles[:, j, FLEX] = change(angles[:, j, FLEX])
    return replace(rec, joint_angles=angles)


def stiff_knee(share: float):
    def apply(rec: Recording, side: str) -> Recording:
        def change(knee):
            m = np.nanmin(knee)
            return m + (1.0 - share) * (knee - m)
        return _flexion(rec, JOINTS[side][1], change)
    return apply


def crouch(knee_deg: float, hip_deg: float):
    def apply(rec: Recording, side: str) -> Recording:
        hip, knee = JOINTS[side]
        return _flexion(_flexion(rec, knee, lambda a: a + knee_deg), hip, lambda a: a + hip_deg)
    return apply


def hip_extension_limited(deg: float):
    def apply(rec: Recording, side: str) -> Recording:
        def change(hip):
            top = np.nanmin(hip) + 1.5 * deg
            return np.where(hip < top, top - (top - hip) / 3.0, hip)
        return _flexion(rec, JOINTS[side][0], change)
    return apply


#: (name, severity class, deviation)
DEVIATIONS = (
    ("stiff-knee 30%", "smaller", stiff_knee(0.3)),
    ("stiff-knee 60%", "larger", stiff_knee(0.6)),
    ("crouch 10/5", "smaller", crouch(10.0, 5.0)),
    ("crouch 20/10", "larger", crouch(20.0, 10.0)),
    ("hip-ext 5", "smaller", hip_extension_limited(5.0)),
    ("hip-ext 10", "larger", hip_extension_limited(10.0)),
)
LABELS = ("apd", "apd phases", "kinematic", "combined")


class Deviated:
    """``gaitcli.io.read_recording`` with a deviation added to one leg of the named files."""

    def __init__(self, read):
        self.read, self.files, self.apply, self.side = read, set(), None, None

    def __call__(self, path, **kw):
        rec = self.read(path, **kw)
        if self.apply is not None and str(path) in self.files:
            rec = self.apply(rec, self.side)
        return rec


def labels_of(row) -> dict[str, bool] | None:
    """Each label of a scored leg; a leg the APD cannot assess has only its kinematic label (or none)."""
    if isinstance(row, NotAssessable):
        if not row.kinematic_label:
            return None
        return {"apd": None, "apd phases": None, "kinematic": row.kinematic_label == "abnormal",
                "combined": row.kinematic_label == "abnormal"}
    kin = row.kinematics
    return {"apd": row.apd_label == "abnormal",
            "apd phases": any(v > t for v, t in zip(row.apd_phase, row.apd_phase_threshold)),
            "kinematic": bool(kin is not None and kin.flagged.any()),
            "combined": row.label == "abnormal"}


def score(model, pipeline: Pipeline, items: list[InputFile], reader: Deviated, apply, side) -> dict:
    reader.files, reader.apply, reader.side = {str(i.path) for i in items}, apply, side
    legs = [lc for item in items for lc in pipeline.analyse_file(item, "both")]
    reader.apply = None
    return {(row.side): row for row in score_legs(model, legs)}


def train(pipeline: Pipeline, items: list[InputFile]) -> ReferenceModel:
    model = ReferenceModel(side="both", pipeline=pipeline)
    return model.fit(subject_partitions(items, "both", pipeline))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--children", type=Path, default=SHARED / "biomechzoo_children")
    ap.add_argument("--treadmill", type=Path, default=SHARED / "treadmill_si02_gaitalytics.c3d")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    if not args.children.is_dir():
        print(f"no children's recordings at {args.children}", file=sys.stderr)
        return 1
    reader = Deviated(gaitcli.io.read_recording)
    gaitcli.io.read_recording = reader
    pipeline = Pipeline()
    items = resolve_inputs([str(args.children)])
    children = sorted({i.subject for i in items})
    targets = [(c, [i for i in items if i.subject != c], [i for i in items if i.subject == c]) for c in children]
    if args.treadmill.is_file():
        targets.append(("SI02", items, resolve_inputs([str(args.treadmill)])))
    # counts[(split, condition, role)][label] = [flagged, scored, not assessable]
    counts = defaultdict(lambda: defaultdict(lambda: [0, 0, 0]))
    records = []
    for target, ref_items, own in targets:
        split = "dev" if target in DEV else "held-out"
        model = train(pipeline, ref_items)
        conditions = [("unmodified", "control", None, None)]
        conditions += [(name, cls, apply, side) for name, cls, apply in DEVIATIONS for side in ("right", "left")]
        for name, cls, apply, side in conditions:
            rows = score(model, pipeline, own, reader, apply, side)
            for leg, row in sorted(rows.items()):
                role = "deviated" if leg == side else "control"
                lab = labels_of(row)
                key = (split, name if role == "deviated" else "controls", role)
                for label in LABELS:
                    c = counts[key][label]
                    if lab is None or lab[label] is None:
                        c[2] += 1
                    else:
                        c[0] += lab[label]
                        c[1] += 1
                kin = getattr(row, "kinematics", None)
                records.append({"target": target, "split": split, "condition": name, "deviated_side": side,
                                "leg": leg, "role": role, "labels": lab,
                                "kin_z_max": None if kin is None else float(np.abs(kin.z).max()),
                                "reason": getattr(row, "label_reason", "") or getattr(row, "reason", "")})
                print(f"{target:7s} {name:15s} {leg:5s} {role:8s} "
                      + ("not assessable: " + row.reason[:60] if lab is None else
                         " ".join(f"{label}={'-' if lab[label] is None else 'A' if lab[label] else 'n'}"
                                  for label in LABELS)
                         + f"  {(getattr(row, 'label_reason', '') or row.kinematic_reason)[:90]}"), flush=True)
    print()
    print("Abnormal / scored legs (not assessable in brackets), per label; dev = development targets, "
          "held-out = acceptance targets")
    header = f"{'split':9s} {'condition':16s} {'class':8s} " + " ".join(f"{label:>14s}" for label in LABELS)
    print(header)
    classes = {name: cls for name, cls, _ in DEVIATIONS} | {"controls": "control"}
    for split in ("dev", "held-out"):
        for name in ["controls", *(n for n, _, _ in DEVIATIONS)]:
            role = "control" if name == "controls" else "deviated"
            c = counts.get((split, name, role))
            if not c:
                continue
            cells = " ".join(f"{f'{c[label][0]}/{c[label][1]} [{c[label][2]}]':>14s}" for label in LABELS)
            print(f"{split:9s} {name:16s} {classes[name]:8s} {cells}")
    if args.out:
        args.out.write_text(json.dumps({"records": records}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
