"""Quick version of ``benchmarks/validate.py`` (2 seeds, fewer cycles and folds; < 2 min on 2 cores).

Asserts only the inequalities that hold in the full run (docs/validation.md).  Not asserted, because
the full run shows they do not hold: proposed UPE below the baselines (Fig. 10, identifiability),
every normal APD below every abnormal APD for the LIMIT-CYCLE reference (overlap in some seeds),
separation at every single speed (Fig. 17, slow/average overlap), APD close to the true difference
for the linear reference.
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    import validate

    out = tmp_path_factory.mktemp("validation") / "validation.md"
    s = validate.main(["--quick", "--seeds", "2", "--out", str(out), "--jobs", "2"])
    s["_out"] = out
    return s


def test_document_written(summary):
    text = summary["_out"].read_text()
    assert "## Simulated-data claims" in text
    for name in ("fig10_recovery.png", "fig11_motion.png", "fig13_apd.png", "fig17_speed.png"):
        assert (summary["_out"].parent / "validation" / name).stat().st_size > 1000


def test_normal_below_abnormal_every_seed_linear_reference(summary):
    d = summary["fig13"]["linear"]
    assert d["n_seeds"] == 2
    assert all(d["separated_per_seed"]), d


def test_limit_cycle_reference_medians_ordered(summary):
    # every-seed separation does not hold for this reference in the full run; the medians do
    d = summary["fig13"]["limit-cycle"]
    assert d["median_normal_apd"] < d["median_abnormal_apd"]
    assert d["ratio_apd"] > d["ratio_linear"] and d["ratio_apd"] > d["ratio_rbf"]


def test_apd_gap_wider_than_templates_linear_reference(summary):
    d = summary["fig13"]["linear"]
    assert d["ratio_apd"] > d["ratio_linear"] and d["ratio_apd"] > d["ratio_rbf"]


def test_normal_apd_consistent_across_speeds(summary):
    f = summary["fig17"]
    assert f["ratio_normal_apd"] <= 2.0, f["median_normal_apd"]
    assert f["rbf_grows"], f["median_normal_rbf"]


@pytest.mark.parametrize("case", ["a", "b", "c"])
def test_proposed_nmse_below_baselines(summary, case):
    # the only Fig. 10 criterion reproduced in every case (proposed uses the true task term, see doc)
    d = summary["fig10"][case]
    assert d["proposed"]["nmse"] < min(d["linear"]["nmse"], d["rbf"]["nmse"]), d
    # UPE: not reproduced in the full run (Step-2 rank ~22/100), so not asserted
