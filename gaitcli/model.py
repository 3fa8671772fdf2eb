"""The reference model: a healthy cohort's nullspace policy, baselines and calibration.

:class:`ReferenceModel` follows the scikit-learn estimator conventions:
hyperparameters in ``__init__``, ``fit(samples)`` returns ``self``, learned
attributes end in ``_``.  Fitting runs Algorithm 1 of the paper (Step 1 per
subject, side and phase; Step 2 pooled), fits the Eq. (3) "average template"
baselines on the same data, learns each phase's cohort constraint and stores
the per-cycle leave-one-subject-out terms from which scoring sets the healthy
limit of a recording (:mod:`gaitcli.calibration`).

File format (``.gaitref``), safe and deterministic: a zip archive (fixed
timestamps) of ``meta.json`` (schema version, package version, every
hyperparameter, phase model, side, diagnostics, training files with SHA-256),
``arrays/<name>.npy`` (read with ``allow_pickle=False``) and
``checksum.sha256`` over both, verified on load.  No pickle anywhere.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np

from gaitcli import __version__
from gaitcli.errors import GaitDataError
from gaitcli.modelfile import FORMAT, jsonable, read_model, write_model
from gaitcli.apd import fit_phases, projected_difference
from gaitcli.bands import KinematicReference
from gaitcli.calibration import ALPHA, CycleTable, PredictionLimit, matched_reference, prediction_limit
from gaitcli.identifiability import CohortConstraint, cohort_constraint, phase_identifiability, speed_spread
from gaitcli.learning import LinearTemplate, NullspacePolicy, RBFTemplate, Step1Options, Step2Share, step2_share
from gaitcli.parallel import Backend, call, parallel_map
from gaitcli.cycles import CycleBounds
from gaitcli.kinematics import DerivativeFilter
from gaitcli.pipeline import Pipeline
from gaitcli.settings import MIN_PHASE_CYCLES, declared
from gaitcli.rbf import MAX_KMEANS_POINTS, RBFBasis
from gaitcli.samples import Samples, cycle_curves
from gaitcli.threads import single_threaded_blas

SCHEMA_VERSION = 5
#: What Step 2 may fit ``pi_ref`` to (:class:`ReferenceModel` ``policy_target``).
POLICY_TARGETS = ("cohort", "step1")
#: Fewest healthy subjects a reference is trained from.  The leave-one-subject-out calibration scores
#: each subject against the others, so it needs at least two, and its spread (the threshold) needs
#: at least two values.
MIN_SUBJECTS = 2
#: Step 2 counts as identified when its rank reaches this fraction of the rank the same features
#: would have without constraints (``rank_free``): 1 when the constraints vary enough, about 0.5 when
#: every sample shows the same single constraint row of the two DOFs (Sec. 4.3.3).
IDENTIFIABLE_FRACTION = 0.75


class ReferenceModel:
    """Reference nullspace policy of a healthy cohort (paper Algorithm 1 + calibration).

    Parameters
    ----------
    step1 : Step1Options, optional
        Step-1 hyperparameters (RBF candidates, CV folds, solver budget, seed).
    n_rbf_step2 : int, default=50
        RBFs of the policy (paper Sec. 4.5.2: 50).
    rel_reg : float, default=1e-6
        Step-2 Tikhonov strength relative to the mean eigenvalue.
    alpha : float, default=0.05
        False-alarm rate of the healthy limit (a prediction limit on log APD,
        :func:`gaitcli.calibration.prediction_limit`).
    smoothing_s : float, default=0.1
        Length of the moving average of the APD's per-sample difference within
        each cycle (:func:`gaitcli.apd.projected_difference`), seconds.
    policy_target : {"cohort", "step1"}, default="cohort"
        What Step 2 (Eq. 7) fits ``pi_ref`` to.  ``"cohort"``: the observed
        action projected onto the nullspace of the cohort's constraint of its
        phase, ``N_ref,k u`` (interior samples), the quantity Eq. (11) scores;
        a subject-phase whose Step-1 estimate is poor then cannot bias the
        policy.  ``"step1"``: each subject's Step-1 estimate ``u_ns`` (Eq. 5),
        as the paper (its reproduction, ``benchmarks/validate.py``).  With
        ``"cohort"`` the cohort constraint from all training subjects is also
        used for the leave-one-out policies (a subject's scatter moves the
        constraint by a fraction of a degree).
    seed : int, default=0
    side : {"left", "right", "both"}, default="left"
        Which leg(s) the reference is trained on (and can score).
    pipeline : Pipeline, optional
        Derivative filter, event detector, offset, cycle bounds and phase
        model the training recordings were analysed with; stored in the
        model file, and scoring uses the same.
    n_jobs : int, default=1
        Worker processes for the per-subject tasks of :meth:`fit` (results
        do not depend on it; not stored in the model file).
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler to run the tasks on
        instead (same results; not stored in the model file).

    Attributes
    ----------
    components_ : dict
        ``{(subject, side, phase): NullspaceComponent}`` (Step 1).
    policy_ : NullspacePolicy
        ``pi_ref`` (Step 2).
    sigma2_ref_ : float
        Total variance of ``pi_ref`` over the training states (Eq. 11 normaliser).
    linear_, rbf_ : LinearTemplate, RBFTemplate
        Eq. (3) baselines.
    constraint_ : dict of int to CohortConstraint
        The cohort's constraint of each phase (scoring's ``N_k``, Eq. 11),
        from the training subjects' task-variation scatters (:func:`gaitcli.identifiability.cohort_constraint`).
    loso_ : list of dict
        Per (subject, side), in group order: the leave-one-subject-out APD of
        its whole training recording (policy and cohort constraint learnt
        without it), per-phase terms, its task-variation scatter and whether
        its own data identify each phase's constraint.
    loso_cycles_ : CycleTable
        The same terms per cycle and phase, from which scoring builds
        training recordings like the scored one (:func:`gaitcli.calibration.matched_reference`).
    calibration_ : PredictionLimit
        The healthy limit for whole training recordings (summary only; a
        score's limit is matched to its recording).
    curves_ : dict
        Reference hip/knee flexion band over the normalised cycle.
    files_ : list of dict
        Training files (path, subject, sha256).
    notes_ : list of str
        What training left out and why (a subject-phase with too few cycles,
        an unreadable file, a leg without cycles).
    unreadable_ : list of str
        Training files that could not be read (left out).
    meta_ : dict
        The model file's ``meta.json`` contents (set by :meth:`fit` and by
        :meth:`load`).
    n_phases_ : int
    timings_ : dict of str to float
        Wall time of each stage of the last fit (``step1`` includes loading the
        partitions, ``step2`` the baselines; not saved: files stay deterministic).
    """

    def __init__(
        self,
        *,
        step1: Step1Options = Step1Options(),
        n_rbf_step2: int = 50,
        rel_reg: float = 1e-6,
        alpha: float = ALPHA,
        smoothing_s: float = 0.1,
        policy_target: str = "cohort",
        seed: int = 0,
        side: str = "left",
        pipeline: Pipeline = Pipeline(),
        n_jobs: int = 1,
        scheduler: str | None = None,
    ):
        self.step1 = step1
        self.n_rbf_step2 = n_rbf_step2
        self.rel_reg = rel_reg
        self.alpha = alpha
        self.smoothing_s = smoothing_s
        self.policy_target = policy_target
        self.seed = seed
        self.side = side
        self.pipeline = pipeline
        self.n_jobs = n_jobs
        self.scheduler = scheduler

    # ------------------------------------------------------------------ fit
    def fit(self, data: "Samples | Sequence[Partition]", *, files: list[dict] | None = None, progress=None,
            warn: Callable[[str], None] | None = None) -> "ReferenceModel":
        """Learn ``pi_ref`` from healthy subjects (Algorithm 1) and calibrate it.

        The work is split by subject (a *partition*) and runs in three maps
        on ``n_jobs`` worker processes or the Dask cluster at ``scheduler``
        (:mod:`gaitcli.parallel`); each task loads its own subject, so the
        pooled samples are never held in one process:

        1. Step 1 (Eq. 5) per side and phase; returns the components, a
           subsample of the states for the policy's k-means basis, the
           cycle-curve sums and counts;
        2. Step 2 (Eq. 7) and the baselines: each partition returns its normal
           equations (:func:`gaitcli.learning.step2_share`); they are summed
           here in subject order and solved;
        3. calibration: each (subject, side) is scored as a new subject would
           be (:func:`gaitcli.apd.cohort_policy_difference`, cycle by cycle),
           against Step 2 re-solved without its own share
           (:meth:`NullspacePolicy.without`; the Step-1 fits of the other
           subjects are not repeated) and the cohort constraint without its
           own scatter, plus its share of ``sigma^2_ref``.

        Results are reduced in subject order, so the model does not depend on
        the backend or the number of workers.

        Parameters
        ----------
        data : Samples or sequence of partitions
            Accepted, phase-labelled cycles of the healthy cohort, or one
            partition per subject: objects with ``subject`` and ``load() ->
            (Samples, notes, unreadable files)``, such as :class:`gaitcli.samples.SubjectRecordings`
            (read where they are processed).
        files : list of dict, optional
            Provenance of the training files.
        progress : callable, optional
            ``progress(done, total, label)`` after each task.
        warn : callable, optional
            Called with each note of the partitions (e.g. a leg without cycles).

        Raises
        ------
        GaitDataError
            Fewer than :data:`MIN_SUBJECTS` subjects with a fully fitted leg.
        ValueError
            ``policy_target`` is not one of :data:`POLICY_TARGETS` (before any work).
        """
        if self.policy_target not in POLICY_TARGETS:
            raise ValueError(f"policy_target must be one of {POLICY_TARGETS}, got {self.policy_target!r}")
        parts = sorted(_partitions(data) if isinstance(data, Samples) else data, key=lambda p: p.subject)
        with single_threaded_blas(), Backend(self.n_jobs, self.scheduler) as backend:
            return self._fit(parts, files, progress, warn or (lambda note: None), backend)

    def _fit(self, parts: list, files, progress, warn, backend: Backend) -> "ReferenceModel":
        clock = time.perf_counter
        self.timings_ = {}
        t0 = clock()
        names = [p.subject for p in parts]
        step1 = parallel_map(call, [Step1Task(p, self.step1, self.pipeline.phases.n_phases, self.smoothing_s)
                                    for p in parts],
                             backend, progress, [f"Step 1 {s}" for s in names])
        self.notes_ = [note for r in step1 for note in r.notes]
        self.unreadable_ = [path for r in step1 for path in r.unreadable]
        for note in self.notes_:
            warn(note)
        step1 = [r for r in step1 if r.groups]
        if len(step1) < MIN_SUBJECTS:
            raise GaitDataError(
                f"training needs at least {MIN_SUBJECTS} healthy subjects with at least {MIN_PHASE_CYCLES} accepted "
                f"cycles in every phase of a leg, found {len(step1)}"
            )
        parts = [p for p in parts if p.subject in {r.subject for r in step1}]
        names = [p.subject for p in parts]
        self.components_ = {key: c for r in step1 for key, c in r.components.items()}
        groups = [g for r in step1 for g in r.share_groups]
        self.timings_["step1"] = clock() - t0
        t0 = clock()
        # the cohort constraint of each phase, from every (subject, side)'s task-variation scatter
        phases = sorted({k for _, _, k in self.components_})
        scatters = {key: r.scatters[key] for r in step1 for key in r.scatters}

        def constraint(k: int, without: tuple[str, str] | None = None) -> CohortConstraint:
            return cohort_constraint(np.array([c for key, c in sorted(scatters.items())
                                               if key[2] == k and key[:2] != without]), k)

        self.constraint_ = {k: constraint(k) for k in phases}
        # Step 2 (Eq. 7): basis and |u_ns| floor from the pooled summaries, then a map-reduce of the
        # normal equations; groups = (subject, side), in sorted order
        target = {k: c.N for k, c in self.constraint_.items()} if self.policy_target == "cohort" else None
        policy = NullspacePolicy(self.n_rbf_step2, self.rel_reg, seed=self.seed)
        basis = policy.fit_basis(np.concatenate([r.kmeans_X for r in step1]))
        n_samples = sum(r.n_samples for r in step1)
        v_min = policy.v_min(sum(r.sum_sq_v for r in step1), n_samples)
        shares = parallel_map(call, [Step2Task(p, r.components, basis, v_min, target) for p, r in zip(parts, step1)],
                              backend, progress, [f"Step 2 {s}" for s in names])
        shares = [share for per_part in shares for share in per_part]
        self.policy_ = policy.fit_normal_equations(basis, v_min, [(s.G, s.h, s.n_used) for s in shares], n_samples)
        # Eq. (3) baselines on the raw (x, u) of the same cohort, from the same map
        self.linear_ = LinearTemplate().fit_normal_equations(sum(s.ZZ for s in shares),
                                                             sum(s.ZU for s in shares))
        self.rbf_ = RBFTemplate(self.n_rbf_step2, seed=self.seed).fit_normal_equations(
            basis, sum(s.PP for s in shares), sum(s.PU for s in shares))
        self.timings_["step2"] = clock() - t0
        t0 = clock()
        # leave-one-subject-out: each (subject, side) scored as a new subject would be, per cycle, against
        # Step 2 re-solved without its share and the cohort constraint without its scatter
        index = {g: i for i, g in enumerate(groups)}
        tasks = [CalibrationTask(p, r.groups, self.policy_.predictor(), self.smoothing_frames(r.rate_hz),
                                 [self.policy_.without(index[g]) for g in r.groups],
                                 [{k: constraint(k, without=g).N for k in phases} for g in r.groups], r.components)
                 for p, r in zip(parts, step1)]
        calib = parallel_map(call, tasks, backend, progress, [f"calibration {s}" for s in names])
        # sigma^2_ref: total population variance of pi_ref over all training states
        self.sigma2_ref_ = float(_merge_moments([c.policy_moments for c in calib])[2].sum()) / n_samples
        self.policy_.sigma2_ = self.sigma2_ref_
        cal_groups = [g for c in calib for g in c.groups]
        per_group = [g_rows for c in calib for g_rows in c.cycles]
        self.loso_cycles_ = CycleTable.from_array(np.array(
            [(i, k, cycle, n, v) for i, g_rows in enumerate(per_group) for k, cycle, n, v in g_rows], float))
        identifiable = {key: r.identifiable[key] for r in step1 for key in r.identifiable}
        self.loso_ = [_loso_row(self.loso_cycles_, i, g, self.sigma2_ref_, {k: scatters[(*g, k)] for k in phases})
                      | {"identifiable": [identifiable[(*g, k)] for k in phases]} for i, g in enumerate(cal_groups)]
        weak = [k for k in phases if not any(identifiable[key] for key in identifiable if key[2] == k)]
        if weak:
            note = (f"phase{'s' if len(weak) > 1 else ''} {', '.join(map(str, weak))}: no training recording "
                    "identifies the constraint on its own (several walking speeds and a narrow interval), so the "
                    "cohort constraint rests on the step-to-step variation of one speed; record the healthy "
                    "subjects at two or more clearly different speeds")
            self.notes_.append(note)
            warn(note)
        self.calibration_ = prediction_limit([r["apd"] for r in self.loso_], alpha=self.alpha,
                                             n=len({r["subject"] for r in self.loso_}))
        if not self.calibration_.sd_log > 0:
            raise GaitDataError(
                f"the {len(self.loso_)} leave-one-subject-out APDs do not vary (SD of their logarithms "
                f"{self.calibration_.sd_log!r}), so no healthy range can be set: is the same recording given as "
                "two subjects? Expected recordings of different healthy people"
            )
        self.timings_["calibration"] = clock() - t0
        n_cycles, mean, m2 = _merge_moments([r.curve_moments for r in step1])
        start_sum = sum(_padded(r.start_sum, max(phases)) for r in step1)
        start_count = sum(_padded(r.start_count, max(phases)) for r in step1)
        with np.errstate(invalid="ignore", divide="ignore"):
            start_pct = start_sum / start_count
        self.curves_ = {
            "mean": mean,
            "sd": np.sqrt(m2 / (n_cycles - 1)) if n_cycles > 1 else np.zeros_like(mean),
            "phase_start_pct": start_pct,
        }
        self.kinematic_ = _kinematic_reference(step1)
        rates = {r.rate_hz for r in step1}
        self.cohort_ = {
            "subjects": [r.subject for r in step1],
            "n_cycles": n_cycles,
            "n_samples": n_samples,
            "rate_hz": rates.pop() if len(rates) == 1 else None,
        }
        self.files_ = list(files or [])
        self.n_phases_ = int(max(phases))
        self.meta_ = self.to_state()[0]
        return self

    def smoothing_frames(self, rate_hz: float | None) -> int:
        """Samples of the APD's moving average at a frame rate (:func:`smoothing_frames`)."""
        return smoothing_frames(self.smoothing_s, rate_hz)

    def scoring_window(self, samples: Samples) -> int:
        """Samples of the APD's moving average when scoring ``samples``: at their frame rate, else the training rate."""
        return self.smoothing_frames(samples.rate_hz or self.cohort_.get("rate_hz"))

    def within_speeds(self, samples: Samples) -> np.ndarray:
        """Per sample: whether its cycle lasts as long as some training cycle (the cohort walked this fast).

        A cycle longer or shorter than every training cycle (compared at the
        training frame rate, like :meth:`healthy_limit`) is slower or faster
        than every walk of the cohort: the healthy APD at that speed, and so
        its limit, is unknown (the healthy APD changes with speed, and
        :meth:`healthy_limit` would take the nearest training speed's), so
        scoring leaves such cycles out (:func:`gaitcli.scoring.score_subject`).
        """
        pace, inverse = self._pace(samples)
        return (pace == 0)[inverse]

    def cycles_outside(self, samples: Samples) -> tuple[int, int]:
        """Cycles of ``samples`` slower (longer) and faster (shorter) than every training cycle."""
        pace, _ = self._pace(samples)
        return int(np.sum(pace > 0)), int(np.sum(pace < 0))

    def _pace(self, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
        """Per cycle of ``samples``: +1 longer than every training cycle, -1 shorter, 0 within their range;
        and each sample's position in that array."""
        self.check_is_fitted()
        durations, inverse = self._durations(samples)
        train, _ = self.loso_cycles_.durations()
        return (durations > train.max()).astype(int) - (durations < train.min()), inverse

    def _durations(self, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
        """Samples per cycle of ``samples`` (in frames at the training rate when both rates are known),
        and each sample's position in that array."""
        _, inverse, counts = np.unique(samples.cycle, return_inverse=True, return_counts=True)
        if self.cohort_.get("rate_hz") and samples.rate_hz:
            return counts * (self.cohort_["rate_hz"] / samples.rate_hz), inverse
        return counts.astype(float), inverse

    def healthy_limit(self, samples: Samples) -> PredictionLimit:
        """The healthy limit of the APD for a recording like ``samples`` (one subject and side).

        Each training (subject, side) gives one healthy APD of a pseudo-recording
        with the scored recording's number of cycles at its speed(s): every
        scored cycle matched to the training cycle closest in duration
        (:func:`gaitcli.calibration.matched_reference`), each term left out of
        the policy and the constraint it is scored with.  The limit is the
        prediction limit of those values at false-alarm rate ``alpha``
        (:func:`gaitcli.calibration.prediction_limit`), its ``n`` the number of
        training subjects.  Cycle durations are compared in frames at the
        training frame rate (``cohort_["rate_hz"]``; a recording at another
        rate is converted when both rates are known).
        """
        self.check_is_fitted()
        weights = {k: float(np.mean(samples.phase == k)) for k in sorted(int(k) for k in np.unique(samples.phase))}
        return self._matched_limit(samples, weights, self.alpha)

    def phase_limits(self, samples: Samples, alpha: float) -> list[PredictionLimit]:
        """Per phase of ``samples``: the healthy limit of that phase's APD term alone, at rate ``alpha``.

        As :meth:`healthy_limit`, with each phase against its own healthy
        distribution (the matched training terms of that phase); with ``alpha``
        the family's rate divided by the number of phases, the phases share
        one false-alarm rate (issue #33).
        """
        self.check_is_fitted()
        return [self._matched_limit(samples, {k: 1.0}, alpha) for k in sorted(int(k) for k in np.unique(samples.phase))]

    def _matched_limit(self, samples: Samples, weights: dict[int, float], alpha: float) -> PredictionLimit:
        values = matched_reference(self.loso_cycles_, self._durations(samples)[0], weights, self.sigma2_ref_)
        ok = np.isfinite(values) & (values > 0)
        groups = np.unique(self.loso_cycles_.group)[ok]
        return prediction_limit(values[ok], alpha=alpha, n=len({self.loso_[g]["subject"] for g in groups}))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """``pi_ref(x)`` at states X (n, 2), rad/s."""
        return self.policy_.predict(X)

    def diagnostics(self) -> dict:
        """Step-1 diagnostics per subset and the Step-2 identifiability summary."""
        subsets = [
            {
                "subject": s, "side": side, "phase": k, "n_rbf": c.n_rbf, "n_samples": c.n_samples,
                "n_cycles": c.n_cycles, "npe": c.npe, "v_ratio": c.v_ratio, "n_small": c.n_small,
                "status": c.status, "cv_errors": {str(m): e for m, e in c.cv_errors.items()},
            }
            for (s, side, k), c in sorted(self.components_.items())
        ]
        p = self.policy_
        return {
            "subsets": subsets,
            "step2": {
                "rank": p.rank_, "rank_free": p.rank_free_, "dim": int(p.W_.size), "cond": p.cond_,
                "n_used": p.n_used_, "n_dropped": p.n_dropped_, "rel_reg": p.rel_reg, "v_min": p.v_min_,
                "identifiable": None if p.rank_free_ is None else bool(p.rank_ >= IDENTIFIABLE_FRACTION * p.rank_free_),
            },
        }

    def check_is_fitted(self) -> None:
        """Raise when the model has not been fitted or loaded (scikit-learn's ``check_is_fitted``)."""
        if not hasattr(self, "policy_"):
            raise NotFittedError("this ReferenceModel is not fitted yet; call fit() or ReferenceModel.load()")

    # ------------------------------------------------------------------ I/O
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(metadata, arrays) as written to a model file; each estimator contributes its own state."""
        self.check_is_fitted()
        policy_meta, policy_arrays = self.policy_.to_state()
        linear_meta, linear_arrays = self.linear_.to_state()
        rbf_meta, rbf_arrays = self.rbf_.to_state()
        arrays = {
            **{f"pi_{k}": v for k, v in policy_arrays.items()},
            **{f"linear_{k}": v for k, v in linear_arrays.items()},
            **{f"rbf_{k}": v for k, v in rbf_arrays.items()},
            "curve_mean": self.curves_["mean"],
            "curve_sd": self.curves_["sd"],
            "phase_start_pct": self.curves_["phase_start_pct"],
            "loso_cycles": self.loso_cycles_.to_array(),
        }
        kin_meta = None
        if self.kinematic_ is not None:
            kin_meta, kin_arrays = self.kinematic_.to_state()
            arrays |= {f"kin_{k}": v for k, v in kin_arrays.items()}
        meta = {
            "format": FORMAT,
            "schema_version": SCHEMA_VERSION,
            "gaitcli_version": __version__,
            "params": {
                "step1": asdict(self.step1) | {"n_rbf": list(self.step1.n_rbf)},
                "n_rbf_step2": self.n_rbf_step2,
                "rel_reg": self.rel_reg,
                "alpha": self.alpha,
                "smoothing_s": self.smoothing_s,
                "policy_target": self.policy_target,
                "seed": self.seed,
                "side": self.side,
                "pipeline": self.pipeline.to_dict(),
            },
            "policy": policy_meta,
            "linear": linear_meta,
            "rbf": rbf_meta,
            "n_phases": self.n_phases_,
            "sigma2_ref": self.sigma2_ref_,
            "constraints": [c.to_json() for _, c in sorted(self.constraint_.items())],
            "calibration": {"loso": self.loso_} | self.calibration_.to_json(),
            "kinematic": kin_meta,
            "diagnostics": self.diagnostics(),
            "cohort": self.cohort_,
            "files": self.files_,
            "notes": self.notes_,
        }
        return jsonable(meta), arrays

    def save(self, path: str | Path) -> str:
        """Write the model atomically (:func:`gaitcli.modelfile.write_model`); returns the file's SHA-256."""
        return write_model(path, *self.to_state())

    @classmethod
    def load(cls, path: str | Path) -> "ReferenceModel":
        """Read, verify and validate a model file.

        Every field is checked for type, range and shape before it is used
        (:func:`validate_state`), so an edited and re-checksummed file cannot
        turn scores into nonsense.

        Raises
        ------
        GaitDataError
            Not a model file, checksum mismatch, unknown schema version, or a
            field of the wrong type, range or shape (named in the message).
        """
        meta, arrays = read_model(path)
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise GaitDataError(
                f"schema version {meta.get('schema_version')!r}, this gaitcli reads version {SCHEMA_VERSION}; "
                "train the reference again with this version (gait train)",
                file=str(path), where="meta.json: schema_version",
            )
        try:
            validate_state(meta, arrays)
            return cls.from_state(meta, arrays)
        except ModelFieldError as exc:
            where = exc.field if exc.field.startswith("arrays/") else f"meta.json: {exc.field}"
            raise GaitDataError(f"{exc.message}; expected a file written by gait train", file=str(path),
                                where=where) from None

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray]) -> "ReferenceModel":
        """Inverse of :meth:`to_state` (``meta`` must have passed :func:`validate_state`)."""
        p = meta["params"]
        step1 = Step1Options(**(p["step1"] | {"n_rbf": tuple(p["step1"]["n_rbf"])}))
        model = cls(step1=step1, n_rbf_step2=p["n_rbf_step2"], rel_reg=p["rel_reg"], alpha=p["alpha"],
                    smoothing_s=p["smoothing_s"], policy_target=p["policy_target"],
                    seed=p["seed"], side=p["side"], pipeline=Pipeline.from_dict(p["pipeline"]))
        model.policy_ = NullspacePolicy.from_state(meta["policy"], _prefixed(arrays, "pi_"))
        model.linear_ = LinearTemplate.from_state(meta["linear"], _prefixed(arrays, "linear_"))
        model.rbf_ = RBFTemplate.from_state(meta["rbf"], _prefixed(arrays, "rbf_"))
        model.sigma2_ref_ = meta["sigma2_ref"]
        cal = meta["calibration"]
        model.loso_ = cal["loso"]
        model.calibration_ = PredictionLimit.from_json(cal)
        model.constraint_ = {c["phase"]: CohortConstraint.from_json(c) for c in meta["constraints"]}
        model.loso_cycles_ = CycleTable.from_array(arrays["loso_cycles"])
        model.curves_ = {"mean": arrays["curve_mean"], "sd": arrays["curve_sd"],
                         "phase_start_pct": arrays["phase_start_pct"]}
        model.kinematic_ = (None if meta["kinematic"] is None
                            else KinematicReference.from_state(meta["kinematic"], _prefixed(arrays, "kin_")))
        model.cohort_ = meta["cohort"]
        model.files_ = meta["files"]
        model.notes_ = meta["notes"]
        model.unreadable_ = []
        model.meta_ = meta
        model.n_phases_ = meta["n_phases"]
        return model


def _kinematic_reference(step1: list[_Step1Result]) -> KinematicReference | None:
    """The speed-matched kinematic reference of every accepted training cycle (None: no frame rate, or
    fewer than 2 subjects with cycles)."""
    parts = [(r.subject, r.cycles) for r in step1 if r.cycles is not None]
    if len({s for s, _ in parts}) < 2:
        return None
    legs = sorted({(s, str(side)) for s, c in parts for side in c.side})
    index = {g: i for i, g in enumerate(legs)}
    return KinematicReference().fit(
        np.concatenate([c.curves for _, c in parts]), np.concatenate([c.starts for _, c in parts]),
        np.concatenate([c.cadence for _, c in parts]),
        np.concatenate([[index[(s, str(side))] for side in c.side] for s, c in parts]).astype(int), legs)


def smoothing_frames(smoothing_s: float, rate_hz: float | None) -> int:
    """Samples of a moving average of ``smoothing_s`` seconds at ``rate_hz`` (1 when the rate is unknown)."""
    return max(1, int(round(smoothing_s * rate_hz))) if rate_hz else 1


class NotFittedError(ValueError, AttributeError):
    """A :class:`ReferenceModel` used before :meth:`~ReferenceModel.fit` or :meth:`~ReferenceModel.load`."""


class ModelFieldError(ValueError):
    """A model-file field of the wrong type, range or shape."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field, self.message = field, message


def _prefixed(arrays: dict[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    return {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}


def _get(meta: dict, path: str):
    """The value at a dotted path; a numeric part indexes a list (``constraints.0.theta_deg``)."""
    node = meta
    for part in path.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise ModelFieldError(path, "missing")
    return node


def _number(meta: dict, path: str, *, low: float = -np.inf, high: float = np.inf, positive: bool = False,
            integer: bool = False, nullable: bool = False) -> float | None:
    v = _get(meta, path)
    if v is None and nullable:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise ModelFieldError(path, f"{json.dumps(v)[:40]} is not {'a whole number' if integer else 'a number'}")
    if not np.isfinite(v) or v < low or v > high or (positive and v <= 0):
        bound = "positive" if positive else f"in {low:g}..{high:g}"
        raise ModelFieldError(path, f"{v!r} is not a finite number {bound}")
    return v


def _array(arrays: dict, name: str, shape: tuple) -> np.ndarray:
    if name not in arrays:
        raise ModelFieldError(f"arrays/{name}.npy", "missing")
    a = arrays[name]
    if a.ndim != len(shape) or any(want is not None and got != want for got, want in zip(a.shape, shape)):
        raise ModelFieldError(f"arrays/{name}.npy", f"shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)) and name not in ("phase_start_pct", "kin_starts"):
        raise ModelFieldError(f"arrays/{name}.npy", "holds NaN or infinite values")
    return a


def _declared_settings(meta: dict) -> None:
    """Every numeric analysis setting of the pipeline within the range its dataclass declares
    (:mod:`gaitcli.settings`: the same ranges the command line accepts)."""
    for path, cls in (("params.pipeline.derivative", DerivativeFilter), ("params.pipeline.bounds", CycleBounds),
                      ("params.pipeline", Pipeline)):
        for name, rng in declared(cls).items():
            value = _get(meta, f"{path}.{name}")
            if not rng.contains(value):
                raise ModelFieldError(f"{path}.{name}", f"{json.dumps(value)[:40]}; expected {rng.expected()}")


def validate_state(meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Check every field of a model file's state for type, range and shape.

    Raises
    ------
    ModelFieldError
        Naming the first bad field (``meta.json`` path or array name).
    """
    if _get(meta, "params.side") not in ("left", "right", "both"):
        raise ModelFieldError("params.side", f"{_get(meta, 'params.side')!r} is not left, right or both")
    if _get(meta, "params.policy_target") not in POLICY_TARGETS:
        raise ModelFieldError("params.policy_target",
                              f"{_get(meta, 'params.policy_target')!r} is not one of {', '.join(POLICY_TARGETS)}")
    _declared_settings(meta)
    try:
        Pipeline.from_dict(_get(meta, "params.pipeline"))
        Step1Options(**(_get(meta, "params.step1") | {"n_rbf": tuple(_get(meta, "params.step1.n_rbf"))}))
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ModelFieldError("params", f"settings malformed ({exc})") from None
    if not _get(meta, "params.pipeline.bounds.min_s") < _get(meta, "params.pipeline.bounds.max_s"):
        raise ModelFieldError("params.pipeline.bounds", "expected min_s < max_s")
    _number(meta, "params.alpha", low=1e-4, high=0.49)
    _number(meta, "params.smoothing_s", low=0.0, high=2.0)
    d = _number(meta, "policy.dofs", low=2, high=2, integer=True)
    m = _number(meta, "policy.n_rbf", low=2, high=1000, integer=True)
    _number(meta, "policy.basis_sigma2", positive=True)
    _number(meta, "rbf.basis_sigma2", positive=True)
    _number(meta, "linear.ridge", low=0.0)
    _number(meta, "rbf.ridge", low=0.0)
    _number(meta, "sigma2_ref", positive=True)
    centres = _array(arrays, "pi_centres", (None, d))
    _array(arrays, "pi_W", (d, centres.shape[0]))
    if centres.shape[0] > m:
        raise ModelFieldError("arrays/pi_centres.npy", f"{centres.shape[0]} centres for {m} RBFs")
    rbf_centres = _array(arrays, "rbf_centres", (None, d))
    _array(arrays, "rbf_W", (d, rbf_centres.shape[0]))
    _array(arrays, "linear_B", (d, d + 1))
    k = _number(meta, "n_phases", low=1, high=20, integer=True)
    _array(arrays, "curve_mean", (None, 2))
    _array(arrays, "curve_sd", (None, 2))
    _array(arrays, "phase_start_pct", (k,))
    constraints = _get(meta, "constraints")
    if not isinstance(constraints, list) or [c.get("phase") if isinstance(c, dict) else None
                                             for c in constraints] != list(range(1, k + 1)):
        raise ModelFieldError("constraints", f"expected one cohort constraint per phase 1..{k}")
    for j, c in enumerate(constraints):
        row = c.get("A")
        if (not isinstance(row, list) or len(row) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in row)
                or not 0.99 < float(np.hypot(*row)) < 1.01):
            raise ModelFieldError(f"constraints.{j}.A", f"{json.dumps(row)[:40]} is not a unit row of 2 numbers")
        _number(meta, f"constraints.{j}.theta_deg", low=0.0, high=180.0)
        _number(meta, f"constraints.{j}.sd_deg", low=0.0, high=90.0)
        _number(meta, f"constraints.{j}.n", low=1, integer=True)
    loso = _get(meta, "calibration.loso")
    if not isinstance(loso, list) or len(loso) < 2:
        raise ModelFieldError("calibration.loso", "expected at least 2 leave-one-subject-out scores")
    for i, row in enumerate(loso):
        apd = row.get("apd") if isinstance(row, dict) else None
        phase = row.get("apd_phase") if isinstance(row, dict) else None
        if (not isinstance(apd, (int, float)) or isinstance(apd, bool) or not np.isfinite(apd) or apd <= 0
                or not isinstance(phase, list) or len(phase) != k
                or not all(isinstance(v, (int, float)) and np.isfinite(v) and v > 0 for v in phase)):
            raise ModelFieldError(f"calibration.loso[{i}]", f"expected a positive apd and {k} positive apd_phase")
    _number(meta, "calibration.mean_log")
    _number(meta, "calibration.sd_log", positive=True, high=20.0)
    _number(meta, "calibration.alpha", low=1e-4, high=0.49)
    _number(meta, "calibration.n", low=2, integer=True)
    table = _array(arrays, "loso_cycles", (None, 5))
    if (table.shape[0] == 0 or np.any(table[:, :4] != np.round(table[:, :4])) or np.any(table[:, 3] < 1)
            or np.any(table[:, 4] < 0) or not set(np.unique(table[:, 0]).astype(int)) == set(range(len(loso)))
            or not set(np.unique(table[:, 1]).astype(int)) <= set(range(1, k + 1))):
        raise ModelFieldError("arrays/loso_cycles.npy", "expected rows (group, phase, cycle, samples >= 1, "
                              "sum >= 0) for every leave-one-subject-out group")
    _validate_kinematic(meta, arrays, k)
    for key in ("cohort", "files", "notes"):
        _get(meta, key)
    _number(meta, "cohort.rate_hz", positive=True, high=1e5, nullable=True)


def _validate_kinematic(meta: dict, arrays: dict[str, np.ndarray], n_phases: int) -> None:
    """The kinematic reference's state (``kinematic`` and ``arrays/kin_*``), or null."""
    kin = _get(meta, "kinematic")
    if kin is None:
        return
    _number(meta, "kinematic.alpha", low=1e-4, high=0.49)
    if not isinstance(_get(meta, "kinematic.speed_matched"), bool):
        raise ModelFieldError("kinematic.speed_matched", "expected true or false")
    legs = _get(meta, "kinematic.legs")
    if (not isinstance(legs, list) or len({g[0] for g in legs if isinstance(g, list) and g}) < 2
            or not all(isinstance(g, list) and len(g) == 2 and isinstance(g[0], str) and g[1] in ("left", "right")
                       for g in legs)):
        raise ModelFieldError("kinematic.legs", "expected [subject, side] pairs of at least 2 subjects")
    curves = _array(arrays, "kin_curves", (None, None, 2))
    n = curves.shape[0]
    _array(arrays, "kin_starts", (n, n_phases))
    cadence = _array(arrays, "kin_cadence", (n,))
    leg = _array(arrays, "kin_leg", (n,))
    if not np.all((cadence > 0) & (cadence < 1000)):
        raise ModelFieldError("arrays/kin_cadence.npy", "expected cadences in steps per minute (0-1000)")
    if n == 0 or not set(np.unique(leg).tolist()) == set(range(len(legs))):
        raise ModelFieldError("arrays/kin_leg.npy", "expected a leg index 0.. of kinematic.legs for every cycle")


class Partition(Protocol):
    """One subject's training data, loaded where it is processed (a worker or this process)."""

    subject: str

    def load(self) -> tuple[Samples, list[str], list[str]]:
        """The subject's samples, notes for the user (e.g. a leg without accepted cycles) and the
        files that could not be read (left out)."""


@dataclass(frozen=True, eq=False)
class SubjectSamples:
    """A :class:`Partition` held in memory: one subject's samples."""

    subject: str
    samples: Samples

    def load(self) -> tuple[Samples, list[str], list[str]]:
        return self.samples, [], []


def _partitions(samples: Samples) -> list[SubjectSamples]:
    """One in-memory partition per subject with samples."""
    return [SubjectSamples(name, samples.select(samples.subject == i))
            for i, name in enumerate(samples.subjects) if np.any(samples.subject == i)]


def _moments(A: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """``(n, mean, sum of squared deviations)`` over the first axis."""
    mean = A.mean(axis=0)
    return A.shape[0], mean, ((A - mean) ** 2).sum(axis=0)


def _merge_moments(parts: list[tuple[int, np.ndarray, np.ndarray]]) -> tuple[int, np.ndarray, np.ndarray]:
    """Chan et al.'s pairwise combination of :func:`_moments`, in list order (deterministic)."""
    n, mean, m2 = parts[0]
    for nb, mb, m2b in parts[1:]:
        total = n + nb
        delta = mb - mean
        mean = mean + delta * (nb / total)
        m2 = m2 + m2b + delta**2 * (n * nb / total)
        n = total
    return n, mean, m2


def _padded(a: np.ndarray, size: int) -> np.ndarray:
    return np.pad(a, (0, size - a.size))


@dataclass(frozen=True, eq=False)
class _Step1Result:
    """What a Step-1 task returns for one subject: models and summaries, no samples.

    ``groups`` are the (subject, side) pairs with every phase fitted (the ones
    calibrated); ``share_groups`` those with at least one phase fitted (the
    ones in Step 2), both sorted.
    """

    subject: str
    notes: list[str]
    unreadable: list[str]
    groups: list[tuple[str, str]]
    share_groups: list[tuple[str, str]]
    components: dict
    n_samples: int
    sum_sq_v: float
    kmeans_X: np.ndarray
    curve_moments: tuple
    start_sum: np.ndarray
    start_count: np.ndarray
    scatters: dict = field(default_factory=dict)
    identifiable: dict = field(default_factory=dict)
    rate_hz: float | None = None
    cycles: "CycleSet | None" = None


@dataclass(frozen=True, eq=False)
class CycleSet:
    """Every accepted cycle of one subject for the kinematic reference: curves (n, 101, 2) in degrees,
    phase starts (n, K) in percent, cadence (n,) in steps per minute, side (n,)."""

    curves: np.ndarray
    starts: np.ndarray
    cadence: np.ndarray
    side: np.ndarray


def cycle_set(samples: Samples) -> CycleSet | None:
    """The cycles of ``samples`` as a :class:`CycleSet` (None without a frame rate: no cadence)."""
    if samples.n == 0 or not samples.rate_hz:
        return None
    curves, starts = cycle_curves(samples)
    ids, first, counts = np.unique(samples.cycle, return_index=True, return_counts=True)
    return CycleSet(curves, starts, 120.0 * samples.rate_hz / counts, samples.side[first])


@dataclass(frozen=True, eq=False)
class Step1Task:
    """Worker: Step 1 (Eq. 5) for every side and phase of one subject, and its summaries.

    Also each (side, phase)'s task-variation scatter (:func:`gaitcli.identifiability.phase_identifiability`),
    the subject's share of the cohort constraint, and whether the subject's
    own data identify it (several speeds).

    A (side, phase) subset with fewer than :data:`MIN_PHASE_CYCLES` accepted
    cycles is left out with a note (an overground walk gives 1-3 cycles per
    side); a side is calibrated only when all ``n_phases`` phases were fitted.
    """

    part: "Partition"
    options: Step1Options
    n_phases: int
    smoothing_s: float = 0.0

    def __call__(self) -> _Step1Result:
        samples, notes, unreadable = self.part.load()
        window = smoothing_frames(self.smoothing_s, samples.rate_hz)
        keys, subsets = [], []
        for subject, side, k in samples.groups():
            sub = samples.subset(subject, side, k)
            if sub.n_cycles() < MIN_PHASE_CYCLES:
                notes.append(f"subject {subject!r} {side} phase {k}: {sub.n_cycles()} accepted cycles, fewer than "
                             f"{MIN_PHASE_CYCLES}; left out of Step 1")
                continue
            keys.append((subject, side, k))
            subsets.append(sub)
        if not keys:
            return _Step1Result(self.part.subject, notes, unreadable, [], [], {}, 0, 0.0, np.empty((0, 2)), (),
                                np.empty(0), np.empty(0))
        components, states, sum_sq_v, scatters, identifiable = {}, [], 0.0, {}, {}
        spread = {side: speed_spread(samples.cycle[samples.side == side]) for side in np.unique(samples.side)}
        for key, sub in zip(keys, subsets):
            (fit,) = fit_phases(sub, self.options)
            components[key] = fit.component
            states.append(fit.X)
            sum_sq_v += float(np.einsum("nd,nd->", fit.V, fit.V))
            inner = sub.interior_mask()
            ident = phase_identifiability(sub.X[inner], sub.U[inner], sub.cycle[inner], spread=spread[key[1]],
                                          phase=key[2], seed=self.options.seed, window=window)
            scatters[key] = ident.scatter
            identifiable[key] = ident.identifiable
        X = np.concatenate(states)  # pooled order: side, then phase
        share_groups = sorted({(s, side) for s, side, _ in keys})
        complete = [g for g in share_groups if sum(1 for key in keys if key[:2] == g) == self.n_phases]
        curves, starts = cycle_curves(samples)
        return _Step1Result(
            subject=self.part.subject,
            notes=notes,
            unreadable=unreadable,
            groups=complete,
            share_groups=share_groups,
            components=components,
            n_samples=X.shape[0],
            sum_sq_v=sum_sq_v,
            kmeans_X=X[:: -(-X.shape[0] // MAX_KMEANS_POINTS)],
            curve_moments=_moments(curves),
            start_sum=np.nansum(starts, axis=0),
            start_count=np.sum(~np.isnan(starts), axis=0),
            scatters=scatters,
            identifiable=identifiable,
            rate_hz=samples.rate_hz,
            cycles=cycle_set(samples),
        )


def _group_arrays(samples: Samples, components: dict, subject: str, side: str,
                  target: dict[int, np.ndarray] | None = None):
    """``(X, V, U)`` of one (subject, side) in pooled order (by phase).

    ``V`` is Step 2's target: the Step-1 components' ``u_ns`` (``target`` None),
    or ``N_k u`` with ``target = {k: N_k}`` on the samples scoring uses
    (:meth:`Samples.scored_mask`) and 0 elsewhere
    (Step 2 leaves out samples with ``|V| < v_min``; in two joints ``V V^T / |V|^2``
    of a nonzero ``N_k u`` is ``N_k`` itself).
    """
    keys = sorted(k for k in components if k[:2] == (subject, side))
    subs = [samples.subset(*key) for key in keys]
    if target is None:
        V = np.concatenate([components[key].predict(sub.X) for key, sub in zip(keys, subs)])
    else:
        V = np.concatenate([(sub.U @ target[key[2]].T) * sub.scored_mask()[:, None] for key, sub in zip(keys, subs)])
    return np.concatenate([s.X for s in subs]), V, np.concatenate([s.U for s in subs])


@dataclass(frozen=True, eq=False)
class Step2Task:
    """Worker: one subject's share of the Step-2 and baseline normal equations, per side."""

    part: "Partition"
    components: dict
    basis: RBFBasis
    v_min: float
    target: dict[int, np.ndarray] | None = None

    def __call__(self) -> list[Step2Share]:
        samples, _, _ = self.part.load()
        groups = sorted({key[:2] for key in self.components})
        return [step2_share(self.basis, *_group_arrays(samples, self.components, subject, side, self.target),
                            self.v_min)
                for subject, side in groups]


@dataclass(frozen=True, eq=False)
class _CalibrationResult:
    """Leave-one-subject-out terms of one subject's sides: per group, rows (phase, cycle, samples, sum).

    The sums are of ``|N_-i (u - pi_-i(x))|^2`` (still to be divided by
    ``sigma^2_ref``); cycles are numbered 0.. within the group, so the model
    does not depend on how the subjects were loaded.
    """

    groups: list[tuple[str, str]]
    cycles: list[list[tuple[int, int, int, float]]]
    policy_moments: tuple


@dataclass(frozen=True, eq=False)
class CalibrationTask:
    """Worker: score each side of one subject as a new subject, cycle by cycle, without its own data.

    Also returns the moments of ``pi_ref`` over the subject's Step-2 training
    states (its share of ``sigma^2_ref``).

    Parameters
    ----------
    part : Partition
    groups : list of (subject, side)
        The sides to calibrate (every phase fitted in Step 1).
    policy : NullspacePolicy
        ``pi_ref`` (for the moments).
    window : int
        Samples of the APD's moving average (:meth:`ReferenceModel.smoothing_frames`).
    minus : list of NullspacePolicy
        Per group, Step 2 re-solved without that group's share.
    constraints : list of dict of int to ndarray (2, 2)
        Per group, the cohort's ``N_k`` per phase without that group's scatter.
    components : dict
        The subject's Step-1 components (their states are its Step-2 training states).
    """

    part: "Partition"
    groups: list[tuple[str, str]]
    policy: NullspacePolicy
    window: int
    minus: list[NullspacePolicy]
    constraints: list[dict[int, np.ndarray]]
    components: dict = field(default_factory=dict)

    def __call__(self) -> _CalibrationResult:
        samples, _, _ = self.part.load()
        cycles = []
        for (subject, side), pi_minus, N in zip(self.groups, self.minus, self.constraints):
            own = samples.select((samples.subject == samples.subjects.index(subject))
                                 & (samples.side == side)).interior_samples()  # as scoring does
            ids, local = np.unique(own.cycle, return_inverse=True)
            rows = []
            for k in sorted(N):
                m = own.phase == k
                c = local[m]
                sq = projected_difference(own.X[m], own.U[m], pi_minus.predict, N[k], c, self.window)
                sums, counts = np.bincount(c, weights=sq, minlength=ids.size), np.bincount(c, minlength=ids.size)
                rows += [(k, int(j), int(counts[j]), float(sums[j])) for j in np.flatnonzero(counts)]
            cycles.append(rows)
        X = [_group_arrays(samples, self.components, *g)[0] for g in sorted({k[:2] for k in self.components})]
        return _CalibrationResult(self.groups, cycles, _moments(self.policy.predict(np.concatenate(X))))


def _loso_row(table: CycleTable, group: int, subject_side: tuple[str, str], sigma2: float,
              scatters: dict[int, np.ndarray]) -> dict:
    """The leave-one-subject-out APD of one group's whole training recording, its per-phase terms, and its
    task-variation scatter per phase (``[C_11, C_12, C_22]``, :attr:`PhaseIdentifiability.scatter`)."""
    m = table.group == group
    phases = sorted(scatters)
    per_phase = [float(table.sq_sum[m & (table.phase == k)].sum() / (table.count[m & (table.phase == k)].sum()
                                                                      * sigma2)) for k in phases]
    return {"subject": subject_side[0], "side": subject_side[1],
            "apd": float(table.sq_sum[m].sum() / (table.count[m].sum() * sigma2)), "apd_phase": per_phase,
            "scatter": [[float(scatters[k][0, 0]), float(scatters[k][0, 1]), float(scatters[k][1, 1])] for k in phases]}
