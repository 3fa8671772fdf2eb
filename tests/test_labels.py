"""The combined label of a score row (issue #33): per-phase APD limits, the label's consistency checks,
and the kinematic label of legs the APD cannot assess."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gaitcli.calibration import matched_reference, prediction_limit
from gaitcli.dataset import InputFile, sha256_file
from gaitcli.errors import GaitDataError
from gaitcli.labels import ALPHA_APD
from gaitcli.learning import Step1Options
from gaitcli.model import ReferenceModel
from gaitcli.samples import collect_samples
from gaitcli.scoring import NotAssessable, SubjectScore, score_from_json, score_legs
from gaitcli.simulate import simulate_dataset


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    """A small model, the scores of a normal subject (6 cycles) and of one with 2 cycles (not assessable)."""
    root = tmp_path_factory.mktemp("labels")
    ref = simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(95, 115), n_cycles=6, seed=1,
                           noise_sd=0.5)
    model = ReferenceModel(step1=Step1Options(n_rbf=(10,)), n_rbf_step2=20, side="both")

    def legs(paths, subject=None):
        items = [InputFile(p, subject or p.parent.name) for p in paths]
        return [lc for item in items for lc in model.pipeline.analyse_file(item, "both")]

    model.fit(collect_samples(legs(ref)))
    digest = model.save(root / "m.gaitref")
    normal = simulate_dataset(root / "n", subjects=["S6"], cadences=(105,), n_cycles=6, seed=2, noise_sd=0.5)
    short = simulate_dataset(root / "s", subjects=["S5"], cadences=(105,), n_cycles=2, seed=4, noise_sd=0.5)
    rows = score_legs(model, legs(normal, "normal") + legs(short, "short"), model_sha256=digest)
    return model, legs(normal, "normal"), rows


def test_phase_limits_are_each_phase_against_its_own_matched_values(scored):
    model, legs, _ = scored
    samples = collect_samples([lc for lc in legs if lc.leg.side == "left"]).interior_samples()
    limits = model.phase_limits(samples, ALPHA_APD / 3)
    _, counts = np.unique(samples.cycle, return_counts=True)
    for k, limit in zip((1, 2, 3), limits):
        values = matched_reference(model.loso_cycles_, counts.astype(float), {k: 1.0}, model.sigma2_ref_)
        subjects = {model.loso_[g]["subject"] for g in range(len(model.loso_))}
        want = prediction_limit(values, alpha=ALPHA_APD / 3, n=len(subjects))
        assert limit.threshold == pytest.approx(want.threshold, rel=1e-12)
        assert limit.alpha == pytest.approx(ALPHA_APD / 3)


def test_row_label_follows_from_its_numbers(scored):
    _, _, rows = scored
    row = next(r for r in rows if isinstance(r, SubjectScore))
    assert row.label == row.apd_label == "normal"  # a healthy simulated walker
    assert row.kinematics is not None and not row.kinematics.flagged.any()
    assert len(row.apd_phase_threshold) == 3
    line = json.loads(json.dumps(row.to_json()))
    back = score_from_json(line, file="s.jsonl", line=1)
    assert back.label == row.label and back.label_reason == row.label_reason
    np.testing.assert_array_equal(back.kinematics.z, row.kinematics.z)
    # a label that does not follow: the per-phase limits say normal, the row says abnormal
    with pytest.raises(GaitDataError, match="label 'abnormal' contradicts the per-phase APD limits"):
        score_from_json(line | {"label": "abnormal"}, file="s.jsonl", line=1)
    # a phase APD above its limit makes the label abnormal
    over = line | {"apd_phase_threshold": [v / 2 for v in line["apd_phase"]]}
    with pytest.raises(GaitDataError, match="expected 'abnormal'"):
        score_from_json(over, file="s.jsonl", line=1)
    assert score_from_json(over | {"label": "abnormal"}, file="s.jsonl", line=1).label == "abnormal"
    with pytest.raises(GaitDataError, match="apd_label 'abnormal' contradicts apd"):
        score_from_json(line | {"apd_label": "abnormal"}, file="s.jsonl", line=1)
    partial = {k: v for k, v in line.items() if k != "kinematics"}
    with pytest.raises(GaitDataError, match="no key 'kinematics'"):
        score_from_json(partial, file="s.jsonl", line=1)
    legacy = {k: v for k, v in line.items() if k not in ("apd_label", "label_reason", "apd_phase_threshold",
                                                          "kinematics")}
    assert score_from_json(legacy, file="s.jsonl", line=1).kinematics is None


def test_a_leg_the_apd_cannot_assess_still_gets_its_curves_compared(scored):
    _, _, rows = scored
    short = [r for r in rows if isinstance(r, NotAssessable)]
    assert {r.subject for r in short} == {"short"}
    for r in short:
        assert r.kinematic_label == "normal" and r.kinematics is not None
        assert "within their healthy limits" in r.kinematic_reason
        line = json.loads(json.dumps(r.to_json()))
        assert score_from_json(line, file="s.jsonl", line=2).kinematic_label == "normal"
        with pytest.raises(GaitDataError, match="kinematic_label 'abnormal' contradicts"):
            score_from_json(line | {"kinematic_label": "abnormal"}, file="s.jsonl", line=2)
        with pytest.raises(GaitDataError, match="without the other keys"):
            score_from_json({k: v for k, v in line.items() if k != "kinematics"}, file="s.jsonl", line=2)
