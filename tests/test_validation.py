"""Quick version of ``benchmarks/validate.py`` (2 seeds, fewer cycles and folds; < 2 min on 2 cores).

Asserts only the inequalities that hold in the full run (see docs/validation.md); claims the full run
reports as not reproduced are not asserted here.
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
    for name in ("fig10_recovery.png", "fig13_apd.png", "fig17_speed.png"):
        assert (summary["_out"].parent / "validation" / name).stat().st_size > 1000


@pytest.mark.parametrize("ref", ["linear", "limit-cycle"])
def test_normal_below_abnormal_every_seed(summary, ref):
    d = summary["fig13"][ref]
    assert d["n_seeds"] == 2
    assert all(d["separated_per_seed"]), d
    assert d["median_normal_apd"] < d["median_abnormal_apd"]


def test_normal_apd_consistent_across_speeds(summary):
    f = summary["fig17"]
    assert f["ratio_normal_apd"] <= 2.0, f["median_normal_apd"]


def test_proposed_upe_below_baselines_where_reproduced(summary):
    # full run: see docs/validation.md, Sec. 1 (cases listed in REPRODUCED_UPE)
    for case in REPRODUCED_UPE:
        d = summary["fig10"][case]
        assert d["proposed"]["upe"] < min(d["linear"]["upe"], d["rbf"]["upe"]), (case, d)


REPRODUCED_UPE = ()
