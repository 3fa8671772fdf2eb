"""The reference model: a healthy cohort's nullspace policy, baselines and calibration.

:class:`ReferenceModel` follows the scikit-learn estimator conventions:
hyperparameters in ``__init__``, ``fit(samples)`` returns ``self``, learned
attributes end in ``_``.  Fitting runs Algorithm 1 of the paper (Step 1 per
subject, side and phase; Step 2 pooled), fits the Eq. (3) "average template"
baselines on the same data, and calibrates the APD by leave-one-subject-out.

File format (``.gaitref``), safe and deterministic: a zip archive (fixed
timestamps) of ``meta.json`` (schema version, package version, every
hyperparameter, phase model, side, diagnostics, training files with SHA-256),
``arrays/<name>.npy`` (read with ``allow_pickle=False``) and
``checksum.sha256`` over both, verified on load.  No pickle anywhere.
"""

from __future__ import annotations

import hashlib
import io
import json
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np

from gaitcli import __version__
from gaitcli.errors import GaitDataError
from gaitcli.io.atomic import atomic_path
from gaitcli.learning import LinearTemplate, NullspacePolicy, RBFTemplate, Step1Options, Step2Share, step2_share
from gaitcli.parallel import Backend, parallel_map
from gaitcli.rbf import MAX_KMEANS_POINTS, RBFBasis
from gaitcli.samples import Samples, cycle_curves
from gaitcli.scoring import Calibration, approximate_policy_difference, fit_phases
from gaitcli.threads import single_threaded_blas

SCHEMA_VERSION = 1
#: Step 2 counts as identified when its rank reaches this fraction of the rank the same features
#: would have without constraints (``rank_free``): 1 when the constraints vary enough, about 0.5 when
#: every sample shows the same single constraint row of the two DOFs (Sec. 4.3.3).
IDENTIFIABLE_FRACTION = 0.75
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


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
    z_threshold : float, default=2.0
        Calibration threshold in SDs of the log leave-one-subject-out APDs.
    seed : int, default=0
    side, phases, events : str
        Recorded for scoring: which leg(s), phase model spec and event
        detector the model was trained with.
    event_offset, min_cycle_s, max_cycle_s : int, float, float
        The event offset (frames) and cycle bounds used in training; scoring
        uses the same.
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
    calibration_ : Calibration
    loso_ : list of dict
        Leave-one-subject-out APD per (subject, side) with per-phase terms.
    curves_ : dict
        Reference hip/knee flexion band over the normalised cycle.
    files_ : list of dict
        Training files (path, subject, sha256).
    n_phases_ : int
    timings_ : dict of str to float
        Wall time of each stage of the last fit (``step1`` includes loading the
        partitions, ``step2`` the baselines; not saved: files stay deterministic).
    score_n_rbf_ : dict of int to int
        Number of Step-1 RBFs per phase used when scoring (median of the
        cross-validated choices in training).
    """

    def __init__(
        self,
        *,
        step1: Step1Options = Step1Options(),
        n_rbf_step2: int = 50,
        rel_reg: float = 1e-6,
        z_threshold: float = 2.0,
        seed: int = 0,
        side: str = "left",
        phases: str = "table2",
        events: str = "auto",
        event_offset: int = 0,
        min_cycle_s: float = 0.6,
        max_cycle_s: float = 2.5,
        n_jobs: int = 1,
        scheduler: str | None = None,
    ):
        self.step1 = step1
        self.n_rbf_step2 = n_rbf_step2
        self.rel_reg = rel_reg
        self.z_threshold = z_threshold
        self.seed = seed
        self.side = side
        self.phases = phases
        self.events = events
        self.event_offset = event_offset
        self.min_cycle_s = min_cycle_s
        self.max_cycle_s = max_cycle_s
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
           be, against Step 2 re-solved without its own share
           (:meth:`NullspacePolicy.without`; the Step-1 fits of the other
           subjects are not repeated), plus its share of ``sigma^2_ref``.

        Results are reduced in subject order, so the model does not depend on
        the backend or the number of workers.

        Parameters
        ----------
        data : Samples or sequence of partitions
            Accepted, phase-labelled cycles of the healthy cohort, or one
            partition per subject: objects with ``subject`` and ``load() ->
            (Samples, notes)``, such as :class:`gaitcli.ingest.SubjectRecordings`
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
            Fewer than 2 subjects, or a subject-phase with too few cycles.
        """
        parts = sorted(_partitions(data) if isinstance(data, Samples) else data, key=lambda p: p.subject)
        with single_threaded_blas(), Backend(self.n_jobs, self.scheduler) as backend:
            return self._fit(parts, files, progress, warn or (lambda note: None), backend)

    def _fit(self, parts: list, files, progress, warn, backend: Backend) -> "ReferenceModel":
        clock = time.perf_counter
        self.timings_ = {}
        t0 = clock()
        names = [p.subject for p in parts]
        step1 = parallel_map(_step1_task, [(p, self.step1) for p in parts], backend, progress,
                             [f"Step 1 {s}" for s in names])
        for r in step1:
            for note in r.notes:
                warn(note)
        step1 = [r for r in step1 if r.groups]
        if len(step1) < 2:
            raise GaitDataError(f"training needs at least 2 healthy subjects with accepted cycles, found {len(step1)}")
        parts = [p for p in parts if p.subject in {r.subject for r in step1}]
        names = [p.subject for p in parts]
        self.components_ = {key: c for r in step1 for key, c in r.components.items()}
        groups = [g for r in step1 for g in r.groups]
        self.timings_["step1"] = clock() - t0
        t0 = clock()
        # Step 2 (Eq. 7): basis and |u_ns| floor from the pooled summaries, then a map-reduce of the
        # normal equations; groups = (subject, side), in sorted order
        policy = NullspacePolicy(self.n_rbf_step2, self.rel_reg, seed=self.seed)
        basis = policy.fit_basis(np.concatenate([r.kmeans_X for r in step1]))
        n_samples = sum(r.n_samples for r in step1)
        v_min = policy.v_min(sum(r.sum_sq_v for r in step1), n_samples)
        shares = parallel_map(_step2_task, [(p, r.components, basis, v_min) for p, r in zip(parts, step1)], backend,
                              progress, [f"Step 2 {s}" for s in names])
        shares = [share for per_part in shares for share in per_part]
        self.policy_ = policy.fit_normal_equations(basis, v_min, [(s.G, s.h, s.n_used) for s in shares], n_samples)
        # Eq. (3) baselines on the raw (x, u) of the same cohort, from the same map
        self.linear_ = LinearTemplate().fit_normal_equations(sum(s.ZZ for s in shares),
                                                             sum(s.ZU for s in shares))
        self.rbf_ = RBFTemplate(self.n_rbf_step2, seed=self.seed).fit_normal_equations(
            basis, sum(s.PP for s in shares), sum(s.PU for s in shares))
        self.timings_["step2"] = clock() - t0
        t0 = clock()
        # a new subject's Step 1 uses, per phase, the median M chosen by cross-validation here
        phases = sorted({k for _, _, k in self.components_})
        self.score_n_rbf_ = {
            k: int(np.median([c.n_rbf for (_, _, kk), c in self.components_.items() if kk == k])) for k in phases
        }
        # leave-one-subject-out calibration: each subject scored exactly as a new subject would be
        # (Step 1 at score_n_rbf_), against Step 2 re-solved without the subject's share
        index = {g: i for i, g in enumerate(groups)}
        tasks = [(p, r.groups, self.step1, self.score_n_rbf_, self.policy_.predictor(),
                  [self.policy_.without(index[g]) for g in r.groups]) for p, r in zip(parts, step1)]
        calib = parallel_map(_calibration_task, tasks, backend, progress, [f"calibration {s}" for s in names])
        # sigma^2_ref: total population variance of pi_ref over all training states
        self.sigma2_ref_ = float(_merge_moments([c.policy_moments for c in calib])[2].sum()) / n_samples
        self.policy_.sigma2_ = self.sigma2_ref_
        self.loso_ = [{"subject": subject, "side": side, "apd": value / self.sigma2_ref_,
                       "apd_phase": [v / self.sigma2_ref_ for v in phase_values]}
                      for c in calib for (subject, side), (value, phase_values) in zip(c.groups, c.apd)]
        self.calibration_ = Calibration.from_scores([r["apd"] for r in self.loso_], self.z_threshold)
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
        self.cohort_ = {
            "subjects": [r.subject for r in step1],
            "n_cycles": n_cycles,
            "n_samples": n_samples,
        }
        self.files_ = list(files or [])
        self.n_phases_ = int(max(phases))
        return self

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

    # ------------------------------------------------------------------ I/O
    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(metadata, arrays) as written to a model file."""
        p = self.policy_
        arrays = {
            "pi_centres": p.basis_.centres,
            "pi_W": p.W_,
            "linear_B": self.linear_.B_,
            "rbf_centres": self.rbf_.basis_.centres,
            "rbf_W": self.rbf_.W_,
            "curve_mean": self.curves_["mean"],
            "curve_sd": self.curves_["sd"],
            "phase_start_pct": self.curves_["phase_start_pct"],
        }
        meta = {
            "format": "gaitcli-reference-model",
            "schema_version": SCHEMA_VERSION,
            "gaitcli_version": __version__,
            "params": {
                "step1": asdict(self.step1) | {"n_rbf": list(self.step1.n_rbf)},
                "n_rbf_step2": self.n_rbf_step2,
                "rel_reg": self.rel_reg,
                "z_threshold": self.z_threshold,
                "seed": self.seed,
                "side": self.side,
                "phases": self.phases,
                "events": self.events,
                "event_offset": self.event_offset,
                "min_cycle_s": self.min_cycle_s,
                "max_cycle_s": self.max_cycle_s,
            },
            "dofs": int(p.d_),
            "score_n_rbf": {str(k): m for k, m in self.score_n_rbf_.items()},
            "n_phases": self.n_phases_,
            "pi_sigma2": p.basis_.sigma2,
            "rbf_sigma2": self.rbf_.basis_.sigma2,
            "sigma2_ref": self.sigma2_ref_,
            "calibration": {
                "loso": self.loso_,
                "mean_log": self.calibration_.mean_log,
                "sd_log": self.calibration_.sd_log,
                "z_threshold": self.calibration_.z_threshold,
                "threshold": self.calibration_.threshold,
            },
            "diagnostics": self.diagnostics(),
            "cohort": self.cohort_,
            "files": self.files_,
        }
        return meta, arrays

    def save(self, path: str | Path) -> str:
        """Write the model atomically; returns the file's SHA-256."""
        meta, arrays = self.to_arrays()
        meta_bytes = _canonical_json(meta)
        array_bytes = {name: _npy_bytes(a) for name, a in sorted(arrays.items())}
        checksum = _checksum(meta_bytes, array_bytes)
        with atomic_path(path) as tmp:
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                _write_member(zf, "meta.json", meta_bytes)
                for name, data in array_bytes.items():
                    _write_member(zf, f"arrays/{name}.npy", data)
                _write_member(zf, "checksum.sha256", checksum.encode())
        from gaitcli.dataset import sha256_file

        return sha256_file(path)

    @classmethod
    def load(cls, path: str | Path) -> "ReferenceModel":
        """Read and verify a model file.

        Raises
        ------
        GaitDataError
            Not a model file, checksum mismatch, unknown schema version.
        """
        path_s = str(path)
        try:
            with zipfile.ZipFile(path) as zf:
                names = set(zf.namelist())
                if not {"meta.json", "checksum.sha256"} <= names:
                    raise GaitDataError("not a gaitcli model file (no meta.json/checksum.sha256)", file=path_s)
                meta_bytes = zf.read("meta.json")
                stored = zf.read("checksum.sha256").decode("ascii", "replace").strip()
                array_bytes = {
                    n[len("arrays/"):-len(".npy")]: zf.read(n)
                    for n in sorted(names)
                    if n.startswith("arrays/") and n.endswith(".npy")
                }
        except (zipfile.BadZipFile, OSError, EOFError, KeyError) as exc:
            raise GaitDataError(f"not a readable gaitcli model file ({exc})", file=path_s) from None
        if _checksum(meta_bytes, array_bytes) != stored:
            raise GaitDataError("checksum mismatch: the model file is corrupt or was modified", file=path_s)
        try:
            meta = json.loads(meta_bytes)
            arrays = {n: np.array(np.load(io.BytesIO(b), allow_pickle=False)) for n, b in array_bytes.items()}
        except (ValueError, json.JSONDecodeError) as exc:
            raise GaitDataError(f"model contents unreadable ({exc})", file=path_s) from None
        if not isinstance(meta, dict) or meta.get("format") != "gaitcli-reference-model":
            raise GaitDataError("not a gaitcli reference model", file=path_s, where="meta.json: format")
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise GaitDataError(
                f"schema version {meta.get('schema_version')!r}, this gaitcli reads version {SCHEMA_VERSION}",
                file=path_s,
                where="meta.json: schema_version",
            )
        try:
            return cls._from_arrays(meta, arrays)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise GaitDataError(
                f"model contents incomplete or malformed ({type(exc).__name__}: {exc}); expected a file "
                "written by gait train", file=path_s, where="meta.json",
            ) from None

    @classmethod
    def _from_arrays(cls, meta: dict, arrays: dict[str, np.ndarray]) -> "ReferenceModel":
        p = meta["params"]
        step1 = Step1Options(**(p["step1"] | {"n_rbf": tuple(p["step1"]["n_rbf"])}))
        model = cls(step1=step1, n_rbf_step2=p["n_rbf_step2"], rel_reg=p["rel_reg"], z_threshold=p["z_threshold"],
                    seed=p["seed"], side=p["side"], phases=p["phases"], events=p["events"],
                    event_offset=p["event_offset"], min_cycle_s=p["min_cycle_s"], max_cycle_s=p["max_cycle_s"])
        policy = NullspacePolicy(p["n_rbf_step2"], p["rel_reg"], seed=p["seed"])
        policy.basis_ = RBFBasis(arrays["pi_centres"], meta["pi_sigma2"])
        policy.W_ = arrays["pi_W"]
        policy.d_ = meta["dofs"]
        step2 = meta["diagnostics"]["step2"]
        policy.rank_, policy.rank_free_, policy.cond_ = step2["rank"], step2.get("rank_free"), step2["cond"]
        policy.n_used_, policy.n_dropped_, policy.v_min_ = step2["n_used"], step2["n_dropped"], step2["v_min"]
        policy.sigma2_ = meta["sigma2_ref"]
        model.policy_ = policy
        model.sigma2_ref_ = meta["sigma2_ref"]
        model.linear_ = LinearTemplate()
        model.linear_.B_ = arrays["linear_B"]
        model.rbf_ = RBFTemplate(p["n_rbf_step2"], seed=p["seed"])
        model.rbf_.basis_ = RBFBasis(arrays["rbf_centres"], meta["rbf_sigma2"])
        model.rbf_.W_ = arrays["rbf_W"]
        cal = meta["calibration"]
        model.loso_ = cal["loso"]
        model.calibration_ = Calibration(tuple(r["apd"] for r in cal["loso"]), cal["mean_log"], cal["sd_log"], cal["z_threshold"])
        model.curves_ = {"mean": arrays["curve_mean"], "sd": arrays["curve_sd"], "phase_start_pct": arrays["phase_start_pct"]}
        model.cohort_ = meta["cohort"]
        model.files_ = meta["files"]
        model.meta_ = meta
        model.n_phases_ = meta["n_phases"]
        model.score_n_rbf_ = {int(k): int(m) for k, m in meta["score_n_rbf"].items()}
        return model


class Partition(Protocol):
    """One subject's training data, loaded where it is processed (a worker or this process)."""

    subject: str

    def load(self) -> tuple[Samples, list[str]]:
        """The subject's samples and notes for the user (e.g. a leg without accepted cycles)."""


@dataclass(frozen=True, eq=False)
class SubjectSamples:
    """A :class:`Partition` held in memory: one subject's samples."""

    subject: str
    samples: Samples

    def load(self) -> tuple[Samples, list[str]]:
        return self.samples, []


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
    """What a Step-1 task returns for one subject: models and summaries, no samples."""

    subject: str
    notes: list[str]
    groups: list[tuple[str, str]]
    components: dict
    n_samples: int
    sum_sq_v: float
    kmeans_X: np.ndarray
    curve_moments: tuple
    start_sum: np.ndarray
    start_count: np.ndarray


def _step1_task(args) -> _Step1Result:
    """Worker: Step 1 (Eq. 5) for every side and phase of one subject, and its summaries."""
    part, options = args
    samples, notes = part.load()
    keys = samples.groups()
    if not keys:
        return _Step1Result(part.subject, notes, [], {}, 0, 0.0, np.empty((0, 2)), (), np.empty(0), np.empty(0))
    subsets = []
    for subject, side, k in keys:
        sub = samples.subset(subject, side, k)
        if sub.n_cycles() < 3:
            raise GaitDataError(
                f"subject {subject!r} {side} phase {k} has {sub.n_cycles()} accepted cycles; "
                "training needs at least 3 per subject"
            )
        subsets.append(sub)
    components, states, sum_sq_v = {}, [], 0.0
    for key, sub in zip(keys, subsets):
        (fit,) = fit_phases(sub, options)
        components[key] = fit.component
        states.append(fit.X)
        sum_sq_v += float(np.einsum("nd,nd->", fit.V, fit.V))
    X = np.concatenate(states)  # pooled order: side, then phase
    curves, starts = cycle_curves(samples)
    return _Step1Result(
        subject=part.subject,
        notes=notes,
        groups=sorted({(s, side) for s, side, _ in keys}),
        components=components,
        n_samples=X.shape[0],
        sum_sq_v=sum_sq_v,
        kmeans_X=X[:: -(-X.shape[0] // MAX_KMEANS_POINTS)],
        curve_moments=_moments(curves),
        start_sum=np.nansum(starts, axis=0),
        start_count=np.sum(~np.isnan(starts), axis=0),
    )


def _group_arrays(samples: Samples, components: dict, subject: str, side: str):
    """``(X, V, U)`` of one (subject, side) in pooled order (by phase), ``V`` from its Step-1 components."""
    keys = sorted(k for k in components if k[:2] == (subject, side))
    subs = [samples.subset(*key) for key in keys]
    V = np.concatenate([components[key].predict(sub.X) for key, sub in zip(keys, subs)])
    return np.concatenate([s.X for s in subs]), V, np.concatenate([s.U for s in subs])


def _step2_task(args) -> list[Step2Share]:
    """Worker: one subject's share of the Step-2 and baseline normal equations, per side."""
    part, components, basis, v_min = args
    samples, _ = part.load()
    groups = sorted({key[:2] for key in components})
    return [step2_share(basis, *_group_arrays(samples, components, subject, side), v_min) for subject, side in groups]


@dataclass(frozen=True, eq=False)
class _CalibrationResult:
    """Leave-one-subject-out APDs of one subject's sides (still to be divided by ``sigma^2_ref``)."""

    groups: list[tuple[str, str]]
    apd: list[tuple[float, tuple[float, ...]]]
    policy_moments: tuple


def _calibration_task(args) -> _CalibrationResult:
    """Worker: score each side of one subject as a new subject against Step 2 without its share.

    Also returns the moments of ``pi_ref`` over the subject's training states
    (its share of ``sigma^2_ref``).
    """
    part, groups, options, n_rbf, policy, minus = args
    samples, _ = part.load()
    apd, predictions = [], []
    for (subject, side), pi_minus in zip(groups, minus):
        own = samples.select((samples.subject == samples.subjects.index(subject)) & (samples.side == side))
        fits = fit_phases(own, options, n_rbf, prior=pi_minus.predict)
        a = approximate_policy_difference(fits, pi_minus.predict, 1.0)
        apd.append((a.value, a.phase_values))
        predictions.append(policy.predict(np.concatenate([f.X for f in fits])))
    return _CalibrationResult(groups, apd, _moments(np.concatenate(predictions)))


def _canonical_json(obj) -> bytes:
    return json.dumps(jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def jsonable(obj):
    """Plain JSON types; non-finite floats become null."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    return obj


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(a, dtype=np.float64), allow_pickle=False)
    return buf.getvalue()


def _checksum(meta_bytes: bytes, array_bytes: dict[str, bytes]) -> str:
    h = hashlib.sha256()
    h.update(b"meta.json\0" + meta_bytes)
    for name in sorted(array_bytes):
        h.update(f"\0arrays/{name}.npy\0".encode() + array_bytes[name])
    return h.hexdigest()


def _write_member(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)
