"""The healthy threshold of the APD for the recording being scored.

Two parts:

* :func:`prediction_limit`: a one-sided normal prediction limit on ``ln APD``
  of ``n`` healthy values at false-alarm rate ``alpha``,
  ``mean + t_{n-1, 1-alpha} sd sqrt(1 + 1/n)`` (replacing ``mean + 2 SD``,
  whose false-alarm rate depends on ``n``), with the interval in which the
  limit's actual false-alarm rate lies with 90 % confidence (the limit is
  estimated from ``n`` values, so its actual rate is itself random; it is
  pivotal, so it is computed once per ``n`` by simulation with a fixed seed).
* :func:`matched_reference`: leave-one-subject-out APDs of the training
  subjects cut to recordings like the scored one -- the same number of cycles
  at the same speed(s), each scored cycle matched to the training cycle
  closest in duration -- from per-cycle sums stored at training.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import stats

#: Default false-alarm rate of the healthy limit.
ALPHA = 0.05
_PIVOT_DRAWS = 20000
_PIVOT_SEED = 20141


@dataclass(frozen=True)
class PredictionLimit:
    """A one-sided prediction limit on ``ln APD``.

    Attributes
    ----------
    mean_log, sd_log : float
        Of the healthy ``ln APD`` values.
    n : int
        Independent units the limit is based on (subjects).
    n_values : int
        Values (e.g. several recordings per subject).
    alpha : float
        Nominal false-alarm rate.
    threshold : float
        ``exp(mean + t_{n-1,1-alpha} sd sqrt(1 + 1/n))``.
    fa_interval : (float, float)
        5th and 95th percentiles of the actual false-alarm rate of a limit
        computed from ``n`` normal values (90 % confidence).
    """

    mean_log: float
    sd_log: float
    n: int
    n_values: int
    alpha: float
    threshold: float
    fa_interval: tuple[float, float]

    def z(self, apd: float) -> float:
        """``(ln APD - mean) / sd``."""
        return float((np.log(apd) - self.mean_log) / self.sd_log) if self.sd_log > 0 else float("nan")

    def label(self, apd: float) -> str:
        return "abnormal" if apd > self.threshold else "normal"

    def to_json(self) -> dict:
        return {"mean_log": self.mean_log, "sd_log": self.sd_log, "n": self.n, "n_values": self.n_values,
                "alpha": self.alpha, "threshold": self.threshold, "fa_interval": list(self.fa_interval)}

    @classmethod
    def from_json(cls, d: dict) -> "PredictionLimit":
        """Inverse of :meth:`to_json`; the threshold and interval are recomputed, not trusted."""
        n, alpha, mean, sd = int(d["n"]), float(d["alpha"]), float(d["mean_log"]), float(d["sd_log"])
        return cls(mean, sd, n, int(d["n_values"]), alpha, float(np.exp(mean + limit_factor(n, alpha) * sd)),
                   false_alarm_interval(n, alpha))


def limit_factor(n: int, alpha: float) -> float:
    """``t_{n-1, 1-alpha} sqrt(1 + 1/n)``: SDs above the mean of the prediction limit."""
    return float(stats.t.ppf(1.0 - alpha, n - 1) * np.sqrt(1.0 + 1.0 / n))


@lru_cache(maxsize=256)
def false_alarm_interval(n: int, alpha: float, level: float = 0.90) -> tuple[float, float]:
    """Central ``level`` interval of the actual false-alarm rate of the limit from ``n`` normal values.

    In standard units the limit is ``m + k s`` with ``m ~ N(0, 1/n)``,
    ``s^2 ~ chi2_{n-1}/(n-1)``; its actual rate is ``1 - Phi(m + k s)``.
    """
    rng = np.random.default_rng([_PIVOT_SEED, n])
    m = rng.normal(0.0, 1.0 / np.sqrt(n), _PIVOT_DRAWS)
    s = np.sqrt(rng.chisquare(n - 1, _PIVOT_DRAWS) / (n - 1))
    fa = stats.norm.sf(m + limit_factor(n, alpha) * s)
    lo, hi = np.quantile(fa, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def prediction_limit(values, *, alpha: float = ALPHA, n: int | None = None) -> PredictionLimit:
    """Prediction limit on ``ln`` of healthy APD ``values`` (module docstring).

    Parameters
    ----------
    values : array_like of float > 0
        Healthy APDs (e.g. :func:`matched_reference`).
    alpha : float, default=0.05
    n : int, optional
        Independent units behind the values (default: the number of values).
        With several values per subject, the number of subjects: the mean and
        SD use every value, the t quantile and ``sqrt(1 + 1/n)`` use ``n``.

    Raises
    ------
    ValueError
        Fewer than 2 values or units, a value <= 0, alpha not in (0, 0.5).
    """
    logs = np.log(np.asarray(values, float))
    if logs.size < 2 or not np.all(np.isfinite(logs)):
        raise ValueError(f"a prediction limit needs at least 2 positive finite values, got {logs.size}")
    n = logs.size if n is None else int(n)
    if n < 2:
        raise ValueError(f"a prediction limit needs at least 2 independent units, got {n}")
    if not 0.0 < alpha < 0.5:
        raise ValueError(f"alpha must be in (0, 0.5), got {alpha}")
    mean, sd = float(logs.mean()), float(logs.std(ddof=1))
    return PredictionLimit(mean, sd, n, int(logs.size), float(alpha),
                           float(np.exp(mean + limit_factor(n, alpha) * sd)), false_alarm_interval(n, alpha))


@dataclass(frozen=True)
class CycleTable:
    """Per-cycle sums of the training subjects, for :func:`matched_reference`.

    Attributes
    ----------
    group : ndarray of int (m,)
        Training subject-side of the row.
    phase : ndarray of int (m,)
    cycle : ndarray of int (m,)
        Cycle id (unique within a group).
    count : ndarray of int (m,)
        Samples of the cycle in the phase.
    sq_sum : ndarray (m,)
        Sum over those samples of the squared difference (e.g.
        :func:`gaitcli.apd.projected_difference`, LOSO policy).
    """

    group: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    count: np.ndarray
    sq_sum: np.ndarray

    def to_array(self) -> np.ndarray:
        return np.column_stack([self.group, self.phase, self.cycle, self.count, self.sq_sum]).astype(float)

    @classmethod
    def from_array(cls, a: np.ndarray) -> "CycleTable":
        a = np.asarray(a, float).reshape(-1, 5)
        return cls(a[:, 0].astype(int), a[:, 1].astype(int), a[:, 2].astype(int), a[:, 3].astype(int), a[:, 4])

    def durations(self, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Samples per cycle (all phases) of the rows selected (default: all), and each row's cycle index.

        Returns
        -------
        durations : ndarray (c,)
            One per distinct (group, cycle) among the rows.
        index : ndarray of int (number of rows,)
            Position of each row's cycle in ``durations``.
        """
        rows = np.ones(self.group.size, bool) if rows is None else rows
        key = self.group[rows] * (int(self.cycle.max()) + 1) + self.cycle[rows]
        _, index = np.unique(key, return_inverse=True)
        return np.bincount(index, weights=self.count[rows]), index


def _matched_cycles(train: np.ndarray, scored: np.ndarray) -> np.ndarray:
    """Indices of training cycles matching the scored cycles' durations one by one.

    Each scored cycle (longest first) takes the unused training cycle closest in
    duration; once every training cycle is used they are reused.  So the
    pseudo-recording has the scored recording's number of cycles and its speeds
    (one speed or several).
    """
    used = np.zeros(train.size, bool)
    out = []
    for d in np.sort(scored)[::-1]:
        if used.all():
            used[:] = False
        dist = np.where(used, np.inf, np.abs(train - d))
        j = int(np.argmin(dist))
        used[j] = True
        out.append(j)
    return np.asarray(out, int)


def matched_reference(table: CycleTable, durations: np.ndarray, phase_weights: dict[int, float],
                      sigma2: float = 1.0) -> np.ndarray:
    """Leave-one-subject-out APDs of training subjects cut to recordings like the scored one.

    For every training group (subject-side) one pseudo-recording: its cycles
    matched one by one to the scored recording's cycle durations
    (:func:`_matched_cycles`), so it has the same number of cycles at the same
    speed(s).

    Parameters
    ----------
    table : CycleTable
    durations : ndarray
        Samples per cycle of the scored recording (its cycle durations in
        frames; the training and the scored recording must share the frame rate).
    phase_weights : dict of int to float
        The scored recording's share of samples per phase, ``N_k / N``
        (``APD = sum_k (N_k/N) APD_k``).
    sigma2 : float
        ``sigma^2_ref``.

    Returns
    -------
    ndarray
        One APD per group, in the order of ``np.unique(table.group)``.
    """
    groups = np.unique(table.group)
    values = []
    for g in groups:
        rows = table.group == g
        dur, inv = table.durations(rows)
        pick = _matched_cycles(dur, np.asarray(durations, float))
        mult = np.bincount(pick, minlength=dur.size)[inv]  # a reused cycle counts twice
        total = 0.0
        for k, w in phase_weights.items():
            m = table.phase[rows] == k
            cnt = (mult[m] * table.count[rows][m]).sum()
            total += w * ((mult[m] * table.sq_sum[rows][m]).sum() / (cnt * sigma2) if cnt else np.nan)
        values.append(total)
    return np.asarray(values, float)
