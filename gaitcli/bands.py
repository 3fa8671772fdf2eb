"""Speed-matched healthy bands of the joint curves, and the kinematic deviation of a leg (issue #33).

The APD (Eq. 11) compares nullspace policies: a patient whose task part
``A^+ b`` differs (a stiff knee, a crouch) can keep a healthy policy and a
normal APD, while any template comparison sees the curve off its band.  This
module is that template comparison, made speed-fair like the APD: the
patient's joint curves are compared with what the healthy reference walks
**at the patient's own cadence**, not with one cohort mean.

Features (per joint, in degrees, of each accepted cycle's time-normalised
curve): the mean angle over each phase of the cycle (the cycle's own phase
boundaries, so the windows follow the phase model of the APD) and the
excursion (maximum minus minimum over the cycle).

The speed-matched expectation of every feature (and of every point of the
curve, for the band drawn in the report) is a weighted linear regression on
cadence over the training cycles, each training subject weighing one in total:
``y = a + b (cadence - c0)``.  Each of a new leg's cycles is matched at its
own cadence and the expectations are averaged like the leg's features (below,
``a + b (c* - c0)`` stands for that average); cycles more than
:data:`CADENCE_MARGIN` beyond the training cadences are not compared.  A new
leg's mean feature ``y*`` gets

``z = (y* - a - b (c* - c0)) / SE``,
``SE^2 = s^2 + var_jack(a + b (c* - c0)) + s_w^2 max(0, 1/n* - 1/n_ref)``,

where ``s^2`` is the spread of the training legs' mean features about the
line (each leg a unit), ``var_jack`` the leave-one-subject-out jackknife
variance of the prediction (the uncertainty of the line, growing away from
the cohort's cadences), and ``s_w^2`` the pooled cycle-to-cycle variance,
for a leg with fewer cycles than the training legs had.  ``z`` is compared
with Student's t on ``n_subjects - 1`` degrees of freedom at a two-sided
rate ``alpha / m`` for each of the ``m`` features (Bonferroni), so the
family's false-alarm rate is at most ``alpha`` for any number of training
subjects.  With few subjects the limit is wide (5 subjects, 8 features,
``alpha = 0.025``: +-5.6 SE), which says honestly how little five people
tell about healthy variation; :func:`limit_factor` gives it for any ``n``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

#: The kinematic family's false-alarm rate (the APD's per-phase limits share the other half of 5 %).
ALPHA_KINEMATIC = 0.025
#: Joint names of the curves' last axis (hip and knee flexion, degrees).
JOINT_NAMES = ("hip", "knee")


def feature_names(n_phases: int, joints: tuple[str, ...] = JOINT_NAMES) -> tuple[str, ...]:
    """Names of :func:`features` columns: per joint, ``"<joint> phase k"`` then ``"<joint> excursion"``."""
    return tuple(name for j in joints for name in [*(f"{j} phase {k}" for k in range(1, n_phases + 1)),
                                                   f"{j} excursion"])


def features(curves: np.ndarray, starts_pct: np.ndarray) -> np.ndarray:
    """Per cycle, per joint: the mean angle of each phase window and the excursion.

    Parameters
    ----------
    curves : ndarray (n, P, d)
        Time-normalised joint curves in degrees, P points over 0-100 % of the cycle.
    starts_pct : ndarray (n, K)
        Where each phase starts, percent of the cycle (phase 1 at 0); NaN for
        a phase the cycle does not have.

    Returns
    -------
    ndarray (n, d (K + 1))
        Columns in :func:`feature_names` order; a phase window without points
        gives NaN.

    Examples
    --------
    >>> c = np.zeros((1, 101, 1)); c[0, :, 0] = np.linspace(0, 100, 101)
    >>> features(c, np.array([[0.0, 50.0]])).round(1).tolist()
    [[24.5, 75.0, 100.0]]
    """
    n, P, d = curves.shape
    K = starts_pct.shape[1]
    grid = np.linspace(0.0, 100.0, P)
    # point p belongs to phase k when start_k <= grid_p < start_{k+1}; the last point to the last phase
    starts = np.where(np.isnan(starts_pct), np.inf, starts_pct)
    ends = np.concatenate([starts[:, 1:], np.full((n, 1), np.inf)], axis=1)
    ends = np.minimum.accumulate(ends[:, ::-1], axis=1)[:, ::-1]  # a missing phase ends where the next present one starts
    inside = (grid[None, None, :] >= starts[:, :, None]) & (grid[None, None, :] < ends[:, :, None])  # (n, K, P)
    counts = inside.sum(axis=2)  # (n, K)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.einsum("nkp,npd->ndk", inside, curves) / counts[:, None, :]  # (n, d, K)
    excursion = np.ptp(curves, axis=1)  # (n, d)
    return np.concatenate([means, excursion[:, :, None]], axis=2).reshape(n, d * (K + 1))


def limit_factor(n_subjects: int, n_features: int, alpha: float = ALPHA_KINEMATIC) -> float:
    """Two-sided Bonferroni limit on ``|z|``: ``t_{n-1}(1 - alpha / (2 m))``."""
    return float(stats.t.ppf(1.0 - alpha / (2.0 * n_features), n_subjects - 1))


@dataclass(frozen=True, eq=False)
class MatchedBand:
    """The healthy expectation at one cadence.

    Attributes
    ----------
    cadence_spm : float
    mean, sd : ndarray (P, d)
        Expected curve and the spread of a healthy leg about it (``SE`` of the
        module docstring, point by point), degrees.
    feature_mean, feature_se : ndarray (m,)
        Expected features and their ``SE``.
    n_subjects : int
    """

    cadence_spm: float
    mean: np.ndarray
    sd: np.ndarray
    feature_mean: np.ndarray
    feature_se: np.ndarray
    n_subjects: int


@dataclass(frozen=True, eq=False)
class KinematicDeviation:
    """A leg's features against the speed-matched healthy expectation.

    Attributes
    ----------
    cadence_spm : float
        The leg's mean cadence, where the reference was evaluated.
    names : tuple of str
    value, expected, se, z : ndarray (m,)
        The leg's mean feature, the healthy expectation, its SE, and
        ``(value - expected) / se``.
    limit : float
        ``|z|`` above which a feature is outside the healthy range.
    df : int
        Degrees of freedom of the limit (training subjects - 1).
    alpha : float
        The family's false-alarm rate.
    band : MatchedBand
    cadence_range : (float, float)
        Cadences compared (:attr:`KinematicReference.cadence_range`).
    n_cycles, cycles_outside : int
        Cycles compared, and cycles left out for a cadence outside that range.
    """

    cadence_spm: float
    names: tuple[str, ...]
    value: np.ndarray
    expected: np.ndarray
    se: np.ndarray
    z: np.ndarray
    limit: float
    df: int
    alpha: float
    band: MatchedBand
    cadence_range: tuple[float, float]
    n_cycles: int = 0
    cycles_outside: int = 0

    @property
    def flagged(self) -> np.ndarray:
        """Per feature: outside the healthy range."""
        return np.abs(self.z) > self.limit

    @property
    def deviation_deg(self) -> np.ndarray:
        return self.value - self.expected


@dataclass(frozen=True, eq=False)
class _Line:
    """Weighted regression ``a + b (c - c0)`` of many targets at once; ``b`` is 0 without a cadence spread."""

    c0: float
    coef: np.ndarray  # (2, q)

    @classmethod
    def fit(cls, cadence: np.ndarray, Y: np.ndarray, w: np.ndarray, slope: bool) -> "_Line":
        c0 = float(np.sum(w * cadence) / np.sum(w))
        A = np.stack([np.ones_like(cadence), cadence - c0], axis=1) if slope else np.ones((cadence.size, 1))
        sw = np.sqrt(w)[:, None]
        coef = np.linalg.lstsq(A * sw, Y * sw, rcond=None)[0]
        return cls(c0, coef if slope else np.vstack([coef, np.zeros_like(coef)]))

    def at(self, cadence) -> np.ndarray:
        c = np.atleast_1d(np.asarray(cadence, float))
        return self.coef[0][None, :] + (c - self.c0)[:, None] * self.coef[1][None, :]


#: Weighted cadence SD (steps/min) below which no slope is fitted (every cycle at one pace).
MIN_CADENCE_SD = 1.0
#: How far beyond the training cycles' cadences (a share of them) a cycle is still compared.
CADENCE_MARGIN = 0.05


class KinematicReference:
    """Speed-matched healthy curves and features of a training cohort (module docstring).

    Parameters
    ----------
    alpha : float, default=ALPHA_KINEMATIC
        False-alarm rate of the feature family.
    speed_matched : bool, default=True
        False: one cohort mean for every cadence (the plain template that
        clinics use, for comparison: it turns speed into deviation).

    Attributes
    ----------
    curves_ : ndarray (N, P, d)
        Every training cycle's curves (degrees).
    starts_ : ndarray (N, K)
    cadence_ : ndarray (N,)
    leg_ : ndarray of int (N,)
        Index into ``legs_``.
    legs_ : list of (subject, side)
    """

    def __init__(self, alpha: float = ALPHA_KINEMATIC, speed_matched: bool = True):
        self.alpha = alpha
        self.speed_matched = speed_matched

    def fit(self, curves: np.ndarray, starts_pct: np.ndarray, cadence_spm: np.ndarray, leg: np.ndarray,
            legs: list[tuple[str, str]]) -> "KinematicReference":
        """Keep the training cycles; every expectation is computed from them when asked.

        Raises
        ------
        ValueError
            Shapes that disagree, or fewer than 2 subjects.
        """
        n = curves.shape[0]
        if not (starts_pct.shape[0] == cadence_spm.shape[0] == leg.shape[0] == n) or curves.ndim != 3:
            raise ValueError("curves, starts, cadence and leg must describe the same cycles")
        self.curves_ = np.asarray(curves, float)
        self.starts_ = np.asarray(starts_pct, float)
        self.cadence_ = np.asarray(cadence_spm, float)
        self.leg_ = np.asarray(leg, int)
        self.legs_ = [(str(s), str(side)) for s, side in legs]
        if len(self.subjects) < 2:
            raise ValueError("a kinematic reference needs at least 2 subjects")
        self.features_ = features(self.curves_, self.starts_)
        return self

    @property
    def subjects(self) -> list[str]:
        return sorted({s for s, _ in self.legs_})

    @property
    def names(self) -> tuple[str, ...]:
        return feature_names(self.starts_.shape[1], JOINT_NAMES[: self.curves_.shape[2]])

    # ------------------------------------------------------------ matching
    def _weights(self, rows: np.ndarray) -> np.ndarray:
        """Cycle weights: each subject one in total, split equally over its legs, then over the leg's cycles."""
        leg = self.leg_[rows]
        legs, local, counts = np.unique(leg, return_inverse=True, return_counts=True)
        subject = np.array([self.legs_[g][0] for g in legs])
        _, of_subject, legs_per_subject = np.unique(subject, return_inverse=True, return_counts=True)
        return 1.0 / (legs_per_subject[of_subject] * counts)[local]

    def _fit_rows(self, rows: np.ndarray, Y: np.ndarray) -> _Line:
        w = self._weights(rows)
        c = self.cadence_[rows]
        mean = np.sum(w * c) / np.sum(w)
        slope = self.speed_matched and np.sqrt(np.sum(w * (c - mean) ** 2) / np.sum(w)) >= MIN_CADENCE_SD
        return _Line.fit(c, Y[rows], w, slope)

    def matched(self, cadence_spm, *, exclude: str | None = None) -> MatchedBand:
        """The healthy expectation of a leg whose cycles walked at ``cadence_spm`` (one value per cycle).

        Each cycle is matched at its own cadence and the expectations are
        averaged, as the leg's features are, so a recording at two speeds is
        compared with the reference at both.  ``exclude`` leaves one training
        subject out (the leave-one-subject-out check of :meth:`loso`).
        """
        cadences = np.atleast_1d(np.asarray(cadence_spm, float))
        n_cycles = cadences.size
        rows = np.flatnonzero([self.legs_[g][0] != exclude for g in self.leg_])
        P, d = self.curves_.shape[1:]
        Y = np.concatenate([self.features_, self.curves_.reshape(self.curves_.shape[0], P * d)], axis=1)
        line = self._fit_rows(rows, Y)
        pred = line.at(cadences).mean(axis=0)
        # spread of the legs' means about the line (each leg one unit)
        legs, local, counts = np.unique(self.leg_[rows], return_inverse=True, return_counts=True)
        leg_mean = np.zeros((legs.size, Y.shape[1]))
        np.add.at(leg_mean, local, Y[rows])
        leg_mean /= counts[:, None]
        leg_c = np.bincount(local, weights=self.cadence_[rows]) / counts
        s2 = np.sum((leg_mean - line.at(leg_c)) ** 2, axis=0) / max(legs.size - 1, 1)
        # jackknife over subjects: the uncertainty of the line at this cadence
        subject_of_row = np.array([self.legs_[g][0] for g in self.leg_[rows]])
        subjects = sorted(set(subject_of_row))
        preds = np.array([self._fit_rows(rows[subject_of_row != s], Y).at(cadences).mean(axis=0) for s in subjects])
        n_s = len(subjects)
        var_jack = (n_s - 1) / n_s * np.sum((preds - preds.mean(axis=0)) ** 2, axis=0)
        # pooled cycle-to-cycle variance, for a leg with fewer cycles than the training legs had
        s2_w = np.sum((Y[rows] - leg_mean[local]) ** 2, axis=0) / max(int(counts.sum() - legs.size), 1)
        extra = s2_w * max(0.0, 1.0 / max(n_cycles, 1) - 1.0 / counts.mean())
        se = np.maximum(np.sqrt(s2 + var_jack + extra), 1e-6)  # a floor: identical training legs
        m = self.features_.shape[1]
        return MatchedBand(float(cadences.mean()), pred[m:].reshape(P, d), se[m:].reshape(P, d), pred[:m], se[:m], n_s)

    @property
    def cadence_range(self) -> tuple[float, float]:
        """Cadences a cycle may have to be compared: the training cycles' range widened by :data:`CADENCE_MARGIN`."""
        return float(self.cadence_.min()) * (1 - CADENCE_MARGIN), float(self.cadence_.max()) * (1 + CADENCE_MARGIN)

    def deviation(self, curves: np.ndarray, starts_pct: np.ndarray, cadence_spm: np.ndarray, *,
                  exclude: str | None = None) -> KinematicDeviation | None:
        """One leg's cycles (curves (n, P, d), phase starts (n, K), cadence (n,)) against the healthy expectation.

        Cycles outside :attr:`cadence_range` are left out (the line is not
        extrapolated far beyond the speeds the reference walked) and counted;
        None when no cycle is left.
        """
        cadence_spm = np.asarray(cadence_spm, float)
        lo, hi = self.cadence_range
        inside = (cadence_spm >= lo) & (cadence_spm <= hi)
        if not inside.any():
            return None
        value = np.nanmean(features(curves[inside], starts_pct[inside]), axis=0)
        band = self.matched(cadence_spm[inside], exclude=exclude)
        z = (value - band.feature_mean) / band.feature_se
        return KinematicDeviation(
            cadence_spm=band.cadence_spm, names=self.names, value=value, expected=band.feature_mean,
            se=band.feature_se, z=z, limit=limit_factor(band.n_subjects, value.size, self.alpha),
            df=band.n_subjects - 1, alpha=self.alpha, band=band, cadence_range=(lo, hi),
            n_cycles=int(inside.sum()), cycles_outside=int((~inside).sum()))

    def loso(self) -> list[tuple[str, str, KinematicDeviation]]:
        """Each training leg against the others (its subject left out): the healthy false-alarm check."""
        if len(self.subjects) < 3:
            return []
        out = []
        for g, (subject, side) in enumerate(self.legs_):
            m = self.leg_ == g
            out.append((subject, side, self.deviation(self.curves_[m], self.starts_[m], self.cadence_[m],
                                                      exclude=subject)))
        return out

    # ------------------------------------------------------------ state
    def to_state(self) -> tuple[dict, dict[str, np.ndarray]]:
        return ({"alpha": self.alpha, "speed_matched": self.speed_matched, "legs": [list(g) for g in self.legs_]},
                {"curves": self.curves_, "starts": self.starts_, "cadence": self.cadence_, "leg": self.leg_})

    @classmethod
    def from_state(cls, meta: dict, arrays: dict[str, np.ndarray]) -> "KinematicReference":
        return cls(alpha=float(meta["alpha"]), speed_matched=bool(meta["speed_matched"])).fit(arrays["curves"], arrays["starts"], arrays["cadence"],
                                                   arrays["leg"], [tuple(g) for g in meta["legs"]])


def deviation_to_json(kd: KinematicDeviation, decimals: int = 3) -> dict:
    """The ``kinematics`` block of a score row (band curves rounded to ``decimals``)."""
    return {
        "cadence_spm": kd.cadence_spm, "cadence_range": list(kd.cadence_range), "names": list(kd.names),
        "value": kd.value.tolist(), "expected": kd.expected.tolist(), "se": kd.se.tolist(), "z": kd.z.tolist(),
        "limit": kd.limit, "df": kd.df, "alpha": kd.alpha, "n_subjects": kd.band.n_subjects,
        "n_cycles": kd.n_cycles, "cycles_outside": kd.cycles_outside,
        "band_mean": np.round(kd.band.mean.T, decimals).tolist(), "band_sd": np.round(kd.band.sd.T, decimals).tolist(),
    }


def deviation_from_json(d: dict) -> KinematicDeviation:
    """Inverse of :func:`deviation_to_json`.

    Raises
    ------
    KeyError, TypeError, ValueError
        A missing key, values of the wrong kind, lengths that disagree, or a
        limit that does not follow from ``df``, the number of features and
        ``alpha``.
    """
    names = tuple(str(n) for n in d["names"])
    arrays = {k: np.asarray(d[k], float) for k in ("value", "expected", "se", "z")}
    if any(a.shape != (len(names),) or not np.all(np.isfinite(a)) for a in arrays.values()) or not names:
        raise ValueError(f"value, expected, se and z must hold {len(names)} finite numbers, one per feature")
    if not np.all(arrays["se"] > 0):
        raise ValueError("se must be positive")
    mean, sd = np.asarray(d["band_mean"], float).T, np.asarray(d["band_sd"], float).T
    if mean.ndim != 2 or mean.shape != sd.shape or not np.all(np.isfinite(mean)) or not np.all(sd >= 0):
        raise ValueError("band_mean and band_sd must be finite curves of one shape, band_sd >= 0")
    df, alpha, n_subjects = int(d["df"]), float(d["alpha"]), int(d["n_subjects"])
    if n_subjects < 2 or df != n_subjects - 1 or not 0.0 < alpha < 0.5:
        raise ValueError(f"df {df} with {n_subjects} subjects and alpha {alpha}; expected df = subjects - 1, "
                         "alpha in (0, 0.5)")
    limit = limit_factor(n_subjects, len(names), alpha)
    if not np.isclose(float(d["limit"]), limit, rtol=1e-9):
        raise ValueError(f"limit {d['limit']} does not follow from {n_subjects} subjects, {len(names)} features "
                         f"and alpha {alpha} (expected {limit:.6g})")
    expected_z = (arrays["value"] - arrays["expected"]) / arrays["se"]
    if not np.allclose(arrays["z"], expected_z, rtol=1e-6, atol=1e-6):
        raise ValueError("z does not equal (value - expected) / se")
    cadence = float(d["cadence_spm"])
    lo, hi = (float(v) for v in d["cadence_range"])
    if not (np.isfinite(cadence) and cadence > 0 and 0 < lo <= hi):
        raise ValueError("cadence_spm and cadence_range must be positive, low <= high")
    n_cycles, outside = d["n_cycles"], d["cycles_outside"]
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 10**9 for v in (n_cycles, outside)) \
            or n_cycles < 1:
        raise ValueError("n_cycles must be a whole number >= 1 and cycles_outside >= 0")
    band = MatchedBand(cadence, mean, sd, arrays["expected"], arrays["se"], n_subjects)
    return KinematicDeviation(cadence, names, arrays["value"], arrays["expected"], arrays["se"], arrays["z"], limit,
                              df, alpha, band, (lo, hi), n_cycles, outside)
