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
from dataclasses import asdict
from pathlib import Path

import numpy as np

from gaitcli import __version__
from gaitcli.errors import GaitDataError
from gaitcli.io.atomic import atomic_path
from gaitcli.learning import LinearTemplate, NullspacePolicy, RBFTemplate, Step1Options
from gaitcli.rbf import RBFBasis
from gaitcli.samples import Samples, cycle_curves
from gaitcli.scoring import Calibration, PhaseFit, approximate_policy_difference, fit_phases
from gaitcli.threads import single_threaded_blas

SCHEMA_VERSION = 1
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
        Worker processes for the independent Step-1 fits (results do not
        depend on it; not stored in the model file).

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
        Wall time of each stage of the last fit (not saved: files stay deterministic).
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

    # ------------------------------------------------------------------ fit
    def fit(self, samples: Samples, *, files: list[dict] | None = None, progress=None) -> "ReferenceModel":
        """Learn ``pi_ref`` from healthy samples (Algorithm 1) and calibrate it.

        Parameters
        ----------
        samples : Samples
            Accepted, phase-labelled cycles of the healthy cohort.
        files : list of dict, optional
            Provenance of the training files.
        progress : callable, optional
            ``progress(done, total, label)`` after each Step-1 subset.

        Raises
        ------
        GaitDataError
            Fewer than 2 subjects, or a subject-phase with too few cycles.
        """
        with single_threaded_blas():
            return self._fit(samples, files, progress)

    def _fit(self, samples: Samples, files: list[dict] | None, progress) -> "ReferenceModel":
        groups = sorted({(s, side) for s, side, _ in samples.groups()})
        if len({s for s, _ in groups}) < 2:
            raise GaitDataError(
                f"training needs at least 2 healthy subjects with accepted cycles, found {len({s for s, _ in groups})}"
            )
        keys = samples.groups()
        clock = time.perf_counter
        self.timings_ = {}
        t0 = clock()
        self.components_ = {}
        fits_by_group: dict[tuple[str, str], list[PhaseFit]] = {g: [] for g in groups}
        subsets = []
        for subject, side, k in keys:
            sub = samples.subset(subject, side, k)
            if sub.n_cycles() < 3:
                raise GaitDataError(
                    f"subject {subject!r} {side} phase {k} has {sub.n_cycles()} accepted cycles; "
                    "training needs at least 3 per subject"
                )
            subsets.append(sub)
        labels = [f"Step 1 {s} {side} phase {k}" for s, side, k in keys]
        step1_fits = parallel_map(_fit_one, [(sub, self.step1, None) for sub in subsets], self.n_jobs, progress, labels)
        for (subject, side, k), (fit,) in zip(keys, step1_fits):
            self.components_[(subject, side, k)] = fit.component
            fits_by_group[(subject, side)].append(fit)
        self.timings_["step1"] = clock() - t0
        t0 = clock()
        # Step 2 (Eq. 7) on the pooled (x, u_ns) of every subset; groups = (subject, side)
        X = np.concatenate([f.X for g in groups for f in fits_by_group[g]])
        V = np.concatenate([f.V for g in groups for f in fits_by_group[g]])
        gid = np.concatenate([np.full(f.X.shape[0], i) for i, g in enumerate(groups) for f in fits_by_group[g]])
        self.policy_ = NullspacePolicy(self.n_rbf_step2, self.rel_reg, seed=self.seed).fit(X, V, gid)
        self.sigma2_ref_ = self.policy_.sigma2_
        self.timings_["step2"] = clock() - t0
        t0 = clock()
        # Eq. (3) baselines on the raw (x, u) of the same cohort
        U = np.concatenate([f.U for g in groups for f in fits_by_group[g]])
        self.linear_ = LinearTemplate().fit(X, U)
        self.rbf_ = RBFTemplate(self.n_rbf_step2, seed=self.seed).fit(X, U)
        self.timings_["baselines"] = clock() - t0
        t0 = clock()
        # a new subject's Step 1 uses, per phase, the median M chosen by cross-validation here
        self.score_n_rbf_ = {
            k: int(np.median([c.n_rbf for (_, _, kk), c in self.components_.items() if kk == k]))
            for k in sorted({k for _, _, k in keys})
        }
        # leave-one-subject-out calibration: each subject scored exactly as a new subject would be
        # (Step 1 at score_n_rbf_), against Step 2 re-solved without the subject's share
        self.loso_ = []
        own = [samples.select((samples.subject == samples.subjects.index(s)) & (samples.side == side)) for s, side in groups]
        own_fits = parallel_map(_fit_one, [(o, self.step1, self.score_n_rbf_) for o in own], self.n_jobs, progress,
                                [f"calibration {s} {side}" for s, side in groups])
        for i, ((subject, side), fits) in enumerate(zip(groups, own_fits)):
            pi_minus = self.policy_.without(i)
            apd = approximate_policy_difference(fits, pi_minus.predict, self.sigma2_ref_)
            self.loso_.append({"subject": subject, "side": side, "apd": apd.value, "apd_phase": list(apd.phase_values)})
        self.calibration_ = Calibration.from_scores([r["apd"] for r in self.loso_], self.z_threshold)
        self.timings_["calibration"] = clock() - t0
        curves, starts = cycle_curves(samples)
        self.curves_ = {
            "mean": curves.mean(axis=0),
            "sd": curves.std(axis=0, ddof=1) if curves.shape[0] > 1 else np.zeros_like(curves[0]),
            "phase_start_pct": np.nanmean(starts, axis=0),
        }
        self.cohort_ = {
            "subjects": sorted({s for s, _ in groups}),
            "n_cycles": samples.n_cycles(),
            "n_samples": samples.n,
        }
        self.files_ = list(files or [])
        self.n_phases_ = int(max(k for _, _, k in keys))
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
                "rank": p.rank_, "dim": int(p.W_.size), "cond": p.cond_, "n_used": p.n_used_,
                "n_dropped": p.n_dropped_, "rel_reg": p.rel_reg, "v_min": p.v_min_,
                "identifiable": bool(p.rank_ >= 0.5 * p.W_.size),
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
        policy.rank_, policy.cond_ = step2["rank"], step2["cond"]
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


_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _fit_one(args) -> list[PhaseFit]:
    """Worker: Step 1 and Eq. 10 for the phases of one sample set."""
    samples, options, n_rbf = args
    return fit_phases(samples, options, n_rbf)


def parallel_map(fn, items: list, n_jobs: int, progress=None, labels: list[str] | None = None) -> list:
    """``[fn(item) for item in items]`` on ``n_jobs`` worker processes, results in input order.

    Every task is deterministic and independent, so the results equal the
    serial ones; ``progress(done, total, label)`` is called as tasks finish.
    """
    total = len(items)
    if n_jobs <= 1 or total <= 1:
        out = []
        for i, item in enumerate(items):
            out.append(fn(item))
            if progress is not None:
                progress(i + 1, total, labels[i] if labels else "")
        return out
    import concurrent.futures as cf
    import multiprocessing as mp
    import os
    import signal

    results: list = [None] * total
    # fresh interpreters with single-threaded BLAS: forked or multi-threaded BLAS pools
    # oversubscribe the cores and run slower than serial
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    os.environ.update({k: "1" for k in _BLAS_THREAD_VARS})  # inherited by the workers as they start
    # workers ignore SIGINT: Ctrl-C (sent to the whole process group) is the parent's to
    # handle, so no worker prints a KeyboardInterrupt traceback
    pool = cf.ProcessPoolExecutor(max_workers=min(n_jobs, total), mp_context=mp.get_context("spawn"),
                                  initializer=signal.signal, initargs=(signal.SIGINT, signal.SIG_IGN))
    with pool:
        try:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        try:
            for done, fut in enumerate(cf.as_completed(futures), start=1):
                i = futures[fut]
                results[i] = fut.result()
                if progress is not None:
                    progress(done, total, labels[i] if labels else "")
        except BaseException:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()  # stop the running fits now, not after they finish
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return results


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
