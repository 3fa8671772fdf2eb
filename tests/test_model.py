"""ReferenceModel: Algorithm 1 end to end on simulated data, calibration, safe deterministic file format."""

from __future__ import annotations

import dataclasses
import json
import zipfile

import numpy as np
import pytest

from gaitcli.errors import GaitDataError
from gaitcli.pipeline import Pipeline
from gaitcli.dataset import InputFile
from gaitcli.kinematics import leg_kinematics
from gaitcli.learning import Step1Options
from gaitcli import model as model_module
from gaitcli.model import ReferenceModel
from gaitcli.samples import collect_samples
from gaitcli.simulate import TABLE_II_A, simulate_dataset
from gaitcli.io.mvnx import read_mvnx

FAST = Step1Options(n_rbf=(10, 20), cv_folds=2, max_nfev=60)


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    root = tmp_path_factory.mktemp("cohort")
    paths = simulate_dataset(root, subjects=["S1", "S2", "S3"], cadences=(93, 119, 140), n_cycles=6, seed=3)
    legs = []
    for p in sorted(paths):
        item = InputFile(p, p.parent.name)
        legs.append(Pipeline().analyse_leg(item, leg_kinematics(read_mvnx(p), "left")))
    return collect_samples(legs)


@pytest.fixture(scope="module")
def model(cohort):
    return ReferenceModel(step1=FAST, n_rbf_step2=20, side="left").fit(cohort)


def test_fit_learns_every_subset_and_calibrates(model, cohort):
    assert sorted(model.components_) == [(s, "left", k) for s in ("S1", "S2", "S3") for k in (1, 2, 3)]
    assert all(c.n_rbf in (10, 20) for c in model.components_.values())
    assert [r["subject"] for r in model.loso_] == ["S1", "S2", "S3"]
    apds = np.array([r["apd"] for r in model.loso_])
    assert np.all(apds > 0) and np.all(np.isfinite(apds))
    cal = model.calibration_
    assert cal.mean_log == pytest.approx(np.log(apds).mean())
    # the 5 % one-sided normal prediction limit of 3 values: t_{2, 0.95} = 2.919986 (tables), sqrt(1 + 1/3)
    assert cal.threshold == pytest.approx(np.exp(np.log(apds).mean() + 2.919986 * np.sqrt(4 / 3)
                                                 * np.log(apds).std(ddof=1)), rel=1e-6)
    # each leave-one-subject-out APD, recomputed here: |N_-i (u - pi_-i(x))|^2 over the subject's samples, with
    # the policy re-solved without it and the cohort constraint from the other subjects' task directions
    for i, row in enumerate(model.loso_):
        # on the interior samples (the derivative window inside one phase), as scoring
        own = cohort.select(cohort.subject == cohort.subjects.index(row["subject"])).interior_samples()
        assert 0.6 < own.n / np.sum(cohort.subject == cohort.subjects.index(row["subject"])) < 0.95
        pi_minus = model.policy_.without(i)
        sq = []
        for k in (1, 2, 3):
            c11, c12, c22 = np.sum([r["scatter"][k - 1] for j, r in enumerate(model.loso_) if j != i], axis=0)
            e = np.linalg.eigh(np.array([[c11, c12], [c12, c22]]))[1][:, -1]  # the others' summed scatters
            N = np.eye(2) - np.outer(e, e)
            m = own.phase == k
            d = (own.U[m] - pi_minus.predict(own.X[m])) @ N.T
            # the model's 0.1 s moving average within each cycle (12 frames at 120 Hz), written out here
            cyc = own.cycle[m]
            d = np.concatenate([np.array([d[c == cyc][max(0, j - 5): j + 7].mean(axis=0) for j in range(np.sum(c == cyc))])
                                for c in np.unique(cyc)])
            sq.append(np.einsum("nd,nd->n", d, d))
        assert row["apd"] == pytest.approx(np.concatenate(sq).mean() / model.sigma2_ref_, rel=1e-9)
        assert row["apd_phase"] == pytest.approx([s.mean() / model.sigma2_ref_ for s in sq], rel=1e-9)
    # the cohort constraint of each phase: the simulator's Table II row (ground truth) to 0.5 deg, because
    # the task directions come from interior samples only (with every sample: 116 / 107.5 deg in phases 1 / 2)
    truth = np.mod(np.rad2deg(np.arctan2(TABLE_II_A[:, 1], TABLE_II_A[:, 0])), 180.0)
    for k, c in model.constraint_.items():
        assert c.n == 3 and abs(c.theta_deg - truth[k - 1]) < 0.5 and c.sd_deg < 0.5
    # sigma^2_ref is the total (population) variance of pi_ref over the training states
    P = model.predict(cohort.X)
    assert model.sigma2_ref_ == pytest.approx(np.sum((P - P.mean(0)) ** 2) / P.shape[0], rel=1e-9)
    assert model.curves_["mean"].shape == (101, 2)


def test_save_load_roundtrip_and_byte_identical(model, cohort, tmp_path, monkeypatch):
    a, b = tmp_path / "a.gaitref", tmp_path / "b.gaitref"
    model.save(a)
    ReferenceModel(step1=FAST, n_rbf_step2=20, side="left").fit(cohort).save(b)
    assert a.read_bytes() == b.read_bytes(), "same data and seed must give a byte-identical model"
    loaded = ReferenceModel.load(a)
    X = cohort.X[::50]
    np.testing.assert_array_equal(loaded.predict(X), model.predict(X))
    np.testing.assert_array_equal(loaded.linear_.predict(X), model.linear_.predict(X))
    np.testing.assert_array_equal(loaded.rbf_.predict(X), model.rbf_.predict(X))
    assert loaded.calibration_.threshold == pytest.approx(model.calibration_.threshold)
    assert {k: c.theta_deg for k, c in loaded.constraint_.items()} == {k: c.theta_deg for k, c in model.constraint_.items()}
    np.testing.assert_array_equal(loaded.loso_cycles_.to_array(), model.loso_cycles_.to_array())
    half = cohort.select(cohort.subject == 0)
    assert loaded.healthy_limit(half).threshold == model.healthy_limit(half).threshold
    # the same cycles recorded at 60 Hz: durations compared at the training rate, so the same limit
    assert model.cohort_["rate_hz"] == 120.0 and half.rate_hz == 120.0
    every_other = half.select(np.arange(half.n) % 2 == 0)
    at_60 = dataclasses.replace(every_other, rate_hz=60.0)
    seen = []
    real = model_module.matched_reference
    monkeypatch.setattr(model_module, "matched_reference", lambda table, durations, *a: seen.append(durations)
                        or real(table, durations, *a))
    model.healthy_limit(at_60)
    model.healthy_limit(dataclasses.replace(every_other, rate_hz=None))
    frames = np.unique(every_other.cycle, return_counts=True)[1]
    np.testing.assert_array_equal(seen[0], 2.0 * frames)  # 60 Hz frames in 120 Hz frames
    np.testing.assert_array_equal(seen[1], frames)  # rate unknown: taken as the training rate
    # cycles slower or faster than every training cycle are counted: the training subject's own are not;
    # the same cycles played at twice the speed (half the frames at 120 Hz) are all shorter than any
    inner = half.interior_samples()  # what scoring compares (the table holds interior samples too)
    assert model.cycles_outside(inner) == (0, 0) and model.within_speeds(inner).all()
    fast = dataclasses.replace(inner.select(np.arange(inner.n) % 2 == 0), rate_hz=120.0)
    assert model.cycles_outside(fast) == (0, half.n_cycles()) and half.n_cycles() == frames.size
    assert not model.within_speeds(fast).any()
    slow = dataclasses.replace(inner, rate_hz=60.0)  # the same frames taken as 60 Hz: twice as long
    assert model.cycles_outside(slow) == (half.n_cycles(), 0)
    with zipfile.ZipFile(a) as zf:
        assert not any(n.endswith(".pkl") for n in zf.namelist())
        meta = json.loads(zf.read("meta.json"))
    assert meta["params"]["side"] == "left" and meta["params"]["pipeline"]["phases"]["name"] == "table2"


def test_tampered_or_foreign_model_refused(model, tmp_path):
    good = tmp_path / "m.gaitref"
    model.save(good)
    bad = tmp_path / "bad.gaitref"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "arrays/pi_W.npy":
                data = data[:-8] + np.float64(42.0).tobytes()
            zout.writestr(info, data)
    with pytest.raises(GaitDataError, match="checksum mismatch"):
        ReferenceModel.load(bad)
    junk = tmp_path / "junk.gaitref"
    junk.write_bytes(b"not a zip")
    with pytest.raises(GaitDataError, match="not a readable gaitcli model file"):
        ReferenceModel.load(junk)


def test_too_few_subjects_or_cycles(cohort):
    one = cohort.select(cohort.subject == 0)
    with pytest.raises(GaitDataError, match="at least 2 healthy subjects"):
        ReferenceModel(step1=FAST).fit(one)
    few = cohort.select(cohort.cycle < 2 + cohort.cycle.min())
    with pytest.raises(GaitDataError):
        ReferenceModel(step1=FAST).fit(few)


def _edit(meta, path, value):
    node = meta
    *parents, last = path.split(".")
    for p in parents:
        node = node[int(p)] if isinstance(node, list) else node[p]
    node[last] = value


@pytest.mark.parametrize(
    ("field", "value", "named"),
    [
        ("sigma2_ref", -1.0, "sigma2_ref"),
        ("calibration.sd_log", 1e300, "calibration.sd_log"),
        ("calibration.sd_log", 0.0, "calibration.sd_log"),
        ("calibration.alpha", 0.9, "calibration.alpha"),
        ("calibration.n", 1, "calibration.n"),
        ("constraints.0.sd_deg", -1.0, "constraints.0.sd_deg"),
        ("constraints.1.A", [1.0, 1.0], "constraints.1.A"),
        ("constraints", [], "constraints"),
        ("params.side", "middle", "params.side"),
        ("params.policy_target", "mean", "params.policy_target"),
        ("calibration.loso", [], "calibration.loso"),
        ("params.pipeline.phases", {"name": "table9"}, "params"),
        ("params.pipeline.derivative.order", 0, "params.pipeline.derivative.order"),
        ("params.pipeline.bounds.max_s", 1e300, "params.pipeline.bounds.max_s"),
        ("n_phases", 2, "arrays/phase_start_pct.npy"),
    ],
)
def test_edited_and_rechecksummed_model_fields_are_validated(model, tmp_path, field, value, named):
    """A re-checksummed edit is no longer caught by the checksum; every field is checked on load (issue #23)."""
    from gaitcli.modelfile import write_model

    meta, arrays = model.to_state()
    _edit(meta, field, value)
    path = tmp_path / "edited.gaitref"
    write_model(path, meta, arrays)
    with pytest.raises(GaitDataError) as info:
        ReferenceModel.load(path)
    where = named if named.startswith("arrays/") else f"meta.json: {named}"
    assert f": {where}: " in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(("name", "change"), [("pi_W", "nan"), ("pi_W", "shape"), ("linear_B", "shape")])
def test_edited_model_arrays_are_validated(model, tmp_path, name, change):
    from gaitcli.modelfile import write_model

    meta, arrays = model.to_state()
    a = arrays[name].copy()
    if change == "nan":
        a[0, 0] = np.nan
    else:
        a = a[:, :-1]
    arrays[name] = a
    path = tmp_path / "edited.gaitref"
    write_model(path, meta, arrays)
    with pytest.raises(GaitDataError, match=f"arrays/{name}.npy"):
        ReferenceModel.load(path)


def test_a_freshly_fitted_model_has_the_metadata_of_its_file(model, tmp_path):
    path = tmp_path / "m.gaitref"
    model.save(path)
    assert ReferenceModel.load(path).meta_ == model.meta_


def test_the_same_recording_as_two_subjects_is_refused(cohort):
    one = cohort.select(cohort.subject == 0)
    twin = type(one)(np.concatenate([one.X, one.X]), np.concatenate([one.U, one.U]),
                     np.concatenate([np.zeros(one.n, int), np.ones(one.n, int)]),
                     np.concatenate([one.side, one.side]), np.concatenate([one.phase, one.phase]),
                     np.concatenate([one.cycle, one.cycle + one.cycle.max() + 1]), ("A", "B"))
    with pytest.raises(GaitDataError, match="do not vary"):
        ReferenceModel(step1=FAST, n_rbf_step2=20).fit(twin)


def test_cycles_slower_than_every_training_walk_are_left_out_of_the_score(model, cohort):
    """Issue #18: the healthy APD at a speed the cohort never walked is unknown, so such cycles are not scored."""
    from gaitcli.samples import Samples
    from gaitcli.scoring import assessment_problem, score_subject

    own = cohort.select((cohort.subject == 0) & np.isin(cohort.cycle, np.unique(cohort.cycle)[:9]))
    # the same cycles with every frame twice: twice as long as any training cycle, under new cycle ids
    twice = np.repeat(np.arange(own.n), 2)
    slowed = Samples(own.X[twice], own.U[twice], own.subject[twice], own.side[twice], own.phase[twice],
                     own.cycle[twice] + 10**6, own.subjects, own.interior_mask()[twice], own.rate_hz)
    both = Samples(*(np.concatenate([getattr(own, f), getattr(slowed, f)])
                     for f in ("X", "U", "subject", "side", "phase", "cycle")), own.subjects,
                   np.concatenate([own.interior_mask(), slowed.interior_mask()]), own.rate_hz)
    alone = score_subject(model, own, subject="S1", side="left", n_boot=20)
    mixed = score_subject(model, both, subject="S1", side="left", n_boot=20)
    n = own.n_cycles()
    assert alone.cycles_outside_reference == 0 and mixed.cycles_outside_reference == n
    assert mixed.n_cycles == alone.n_cycles == n
    assert mixed.apd == alone.apd and mixed.threshold == alone.threshold and mixed.label == alone.label
    assert assessment_problem(model, both) is None
    reason, advice = assessment_problem(model, slowed)
    assert reason.startswith(f"{n} of {n} cycles are slower than every walk of the healthy reference")
    assert "speed" in advice
    with pytest.raises(GaitDataError, match="every cycle is slower or faster"):
        score_subject(model, slowed, subject="S1", side="left")


def test_step2_fits_the_observed_action_in_the_cohort_constraints_nullspace(model, cohort):
    """policy_target="cohort": pi_ref is the least-squares fit of |N_ref,k (u - pi(x))|^2 over the interior samples,
    checked against an independent dense least-squares solve (Eq. 7 with the cohort's N_k instead of Step 1's u_ns)."""
    assert model.policy_target == "cohort"
    p = model.policy_
    rows, targets, states = [], [], []
    for i in range(len(cohort.subjects)):
        for k, c in model.constraint_.items():
            sub = cohort.select((cohort.subject == i) & (cohort.phase == k))
            sub = sub.select(sub.scored_mask())
            n = c.N @ np.array([1.0, 0.0]) if abs(c.N[0, 0]) > 1e-9 else c.N @ np.array([0.0, 1.0])
            n = n / np.linalg.norm(n)  # the nullspace direction: N_k = n n^T
            assert np.allclose(np.outer(n, n), c.N, atol=1e-12)
            keep = np.abs(sub.U @ n) >= p.v_min_
            Phi = p.basis_(sub.X[keep])
            rows.append(np.kron(n[None, :], Phi))  # column j*M + m multiplies W[j, m]
            targets.append(sub.U[keep] @ n)
            states.append((sub.X[keep], n))
    A, y = np.vstack(rows), np.concatenate(targets)
    w, *_ = np.linalg.lstsq(A, y, rcond=None)
    assert p.n_used_ == y.size
    mine = np.concatenate([model.predict(X) @ n for X, n in states])
    np.testing.assert_allclose(A @ p.W_.ravel(), mine, rtol=1e-9, atol=1e-12)  # the rows are the model's terms
    # the same ridge solution from the dense rows: lam = rel_reg * mean eigenvalue of A^T A
    G = A.T @ A
    ridge = np.linalg.solve(G + p.rel_reg * np.trace(G) / G.shape[0] * np.eye(G.shape[0]), A.T @ y)
    np.testing.assert_allclose(mine, A @ ridge, rtol=1e-6, atol=1e-6)
    best = np.sum((A @ w - y) ** 2)
    assert np.sum((mine - y) ** 2) < 0.01 * np.sum(y ** 2)
    # the paper's target (Step 1's u_ns) gives another policy, worse on this objective
    paper = ReferenceModel(step1=FAST, n_rbf_step2=20, side="left", policy_target="step1").fit(cohort)
    theirs = np.concatenate([paper.predict(X) @ n for X, n in states])
    assert np.sum((theirs - y) ** 2) > max(best, np.sum((mine - y) ** 2)) * 1.01
    with pytest.raises(ValueError, match="policy_target"):
        ReferenceModel(step1=FAST, policy_target="mean").fit(cohort)
