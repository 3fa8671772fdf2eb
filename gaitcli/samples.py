"""Labelled cycles to the (x, u) samples that learning and scoring use.

The data flow's ``cycles and phases -> (x, u) samples`` step: every frame of
an accepted cycle becomes one sample with its subject, side, phase k and a
globally unique cycle id (cross-validation and the bootstrap resample whole
cycles, never frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitcli.dataset import InputFile
from gaitcli.errors import GaitDataError
from gaitcli.pipeline import LegCycles, Pipeline


@dataclass(frozen=True)
class Samples:
    """State-action samples of one or more subjects.

    Attributes
    ----------
    X, U : ndarray (n, 2)
        Two-link state (rad) and action (rad/s).
    subject : ndarray of int (n,)
        Index into :attr:`subjects`.
    side : ndarray of str (n,)
        ``"left"`` / ``"right"``.
    phase : ndarray of int (n,)
        Phase 1..K.
    cycle : ndarray of int (n,)
        Cycle id, unique over the whole sample set.
    subjects : tuple of str
    interior : ndarray of bool (n,) or None
        True where the derivative filter's window lies inside the sample's
        phase, so ``u`` is that phase's action alone; near a phase switch the
        Savitzky-Golay window blends the two phases' velocities (on simulated
        gait this turned the task directions of phases 1 / 2 by 11 / 7 deg).
        None: not known (every sample counts as interior).
    rate_hz : float or None
        Frame rate of the recordings, when they share one.
    """

    X: np.ndarray
    U: np.ndarray
    subject: np.ndarray
    side: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    subjects: tuple[str, ...]
    interior: np.ndarray | None = None
    rate_hz: float | None = None

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    def select(self, mask: np.ndarray) -> "Samples":
        """The samples where ``mask`` is true."""
        return Samples(self.X[mask], self.U[mask], self.subject[mask], self.side[mask], self.phase[mask],
                       self.cycle[mask], self.subjects, None if self.interior is None else self.interior[mask],
                       self.rate_hz)

    def interior_mask(self) -> np.ndarray:
        """:attr:`interior`, all True when unknown."""
        return np.ones(self.n, bool) if self.interior is None else self.interior

    def interior_samples(self) -> "Samples":
        """The samples the APD is computed on: the interior ones (:attr:`interior`).

        Eq. (11) compares the actions of one phase's constraint; where the
        derivative window spans a phase switch, ``u`` mixes two constraints'
        task parts, whose size grows with walking speed.  A phase without any
        interior sample keeps all of its samples.
        """
        return self.select(self.scored_mask())

    def scored_mask(self) -> np.ndarray:
        """Which samples :meth:`interior_samples` keeps."""
        keep = self.interior_mask().copy()
        for k in np.unique(self.phase):
            m = self.phase == k
            if not keep[m].any():
                keep[m] = True
        return keep

    def groups(self) -> list[tuple[str, str, int]]:
        """The (subject, side, phase) subsets present, sorted (paper's D_{i,k})."""
        keys = {(self.subjects[s], str(side), int(k)) for s, side, k in zip(self.subject, self.side, self.phase)}
        return sorted(keys)

    def subset(self, subject: str, side: str, phase: int) -> "Samples":
        """One (subject, side, phase) subset."""
        s = self.subjects.index(subject)
        return self.select((self.subject == s) & (self.side == side) & (self.phase == phase))

    def n_cycles(self) -> int:
        return int(np.unique(self.cycle).size)


def collect_samples(legs: list[LegCycles]) -> Samples:
    """Samples of every frame inside an accepted, phase-labelled cycle.

    Subjects are ordered by name; cycle ids count up in input order.
    """
    subjects = tuple(sorted({lc.item.subject for lc in legs}))
    parts: dict[str, list] = {k: [] for k in ("X", "U", "subject", "side", "phase", "cycle", "interior")}
    next_id = 0
    for lc in legs:
        for pc in lc.phased:
            sl = pc.cycle.frames
            n = sl.stop - sl.start
            parts["X"].append(lc.leg.x[sl])
            parts["U"].append(lc.leg.u[sl])
            parts["subject"].append(np.full(n, subjects.index(lc.item.subject)))
            parts["side"].append(np.full(n, lc.leg.side))
            labels = lc.labels[sl].astype(int)
            parts["phase"].append(labels)
            parts["cycle"].append(np.full(n, next_id))
            parts["interior"].append(_interior(labels, lc.derivative_frames // 2))
            next_id += 1
    if next_id == 0:
        return Samples(np.empty((0, 2)), np.empty((0, 2)), np.empty(0, int), np.empty(0, "<U5"),
                       np.empty(0, int), np.empty(0, int), subjects)
    return Samples(
        np.concatenate(parts["X"]),
        np.concatenate(parts["U"]),
        np.concatenate(parts["subject"]),
        np.concatenate(parts["side"]),
        np.concatenate(parts["phase"]),
        np.concatenate(parts["cycle"]),
        subjects,
        np.concatenate(parts["interior"]),
        rates.pop() if len(rates := {float(lc.leg.rate_hz) for lc in legs if lc.phased}) == 1 else None,
    )


def _interior(labels: np.ndarray, half: int) -> np.ndarray:
    """Frames of one cycle at least ``half`` frames from a change of phase label (see :attr:`Samples.interior`).

    The cycle's ends count as changes: before initial contact the leg was in
    the last phase of the previous cycle, after the cycle in the first.
    """
    near = np.zeros(labels.size, bool)
    near[:half] = True
    near[labels.size - half:] = True
    for j in np.flatnonzero(np.diff(labels) != 0):  # the change lies between frames j and j + 1
        near[max(j + 1 - half, 0): j + 1 + half] = True
    return ~near


def cycle_curves(samples: Samples, n_points: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Hip and knee flexion of every cycle over the normalised cycle (0-100 %).

    Returns
    -------
    curves : ndarray (n_cycles, n_points, 2)
        Hip and knee flexion in degrees, linearly interpolated.
    phase_starts_pct : ndarray (n_cycles, K)
        Where each phase starts, in percent of the cycle (phase 1 at 0).
    """
    from gaitcli.kinematics import flexion_from_state

    ids = np.unique(samples.cycle)
    n_phases = int(samples.phase.max()) if samples.n else 0
    curves = np.empty((ids.size, n_points, 2))
    starts = np.full((ids.size, n_phases), np.nan)
    grid = np.linspace(0.0, 1.0, n_points)
    for i, c in enumerate(ids):
        m = samples.cycle == c
        hip, knee = flexion_from_state(samples.X[m])
        s = np.linspace(0.0, 1.0, hip.size)
        curves[i, :, 0] = np.interp(grid, s, hip)
        curves[i, :, 1] = np.interp(grid, s, knee)
        ph = samples.phase[m]
        for k in range(1, n_phases + 1):
            hit = np.flatnonzero(ph == k)
            if hit.size:
                starts[i, k - 1] = 100.0 * hit[0] / ph.size
    return curves, starts


@dataclass(frozen=True)
class SubjectRecordings:
    """A training partition read where it is processed: one subject's files.

    The :class:`gaitcli.model.Partition` of ``gait train``: a task given this
    reads and analyses the files itself, so the pooled samples of the cohort
    are never held in one process.

    Parameters
    ----------
    subject : str
    items : tuple of InputFile
        The subject's files, in input order.
    side : {"left", "right", "both"}
    pipeline : Pipeline
    """

    subject: str
    items: tuple[InputFile, ...]
    side: str
    pipeline: Pipeline = field(repr=False)

    def load(self) -> "tuple[Samples, list[str], list[str]]":
        """The subject's samples, a note per leg without accepted cycles or unreadable file, and the
        unreadable files (left out; training goes on without them)."""
        legs, notes, unreadable = [], [], []
        for item in self.items:
            try:
                legs += self.pipeline.analyse_file(item, self.side)
            except GaitDataError as exc:
                notes.append(f"error: {exc.one_line()} (file left out of training)")
                unreadable.append(str(item.path))
        notes += [note for lc in legs if (note := lc.no_cycles_note())]
        return collect_samples(legs), notes, unreadable


def subject_partitions(files: list[InputFile], side: str, pipeline: Pipeline) -> list[SubjectRecordings]:
    """The files grouped by subject (sorted by subject, files in input order)."""
    by_subject: dict[str, list[InputFile]] = {}
    for item in files:
        by_subject.setdefault(item.subject, []).append(item)
    return [SubjectRecordings(s, tuple(items), side, pipeline) for s, items in sorted(by_subject.items())]


def smooth_runs(D: np.ndarray, cycles: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of ``D`` over ``window`` samples within each run of one cycle id.

    The runs are the samples of one cycle (one phase of it, in time order); at
    a run's ends the window shrinks to the samples it has, so nothing is
    averaged across cycles.  ``window <= 1`` returns ``D`` unchanged.
    """
    if window <= 1 or D.shape[0] == 0:
        return D
    n = D.shape[0]
    before, after = (int(window) - 1) // 2, int(window) // 2
    cuts = np.flatnonzero(np.diff(cycles) != 0) + 1
    first, last = np.r_[0, cuts], np.r_[cuts, n]  # each run's [first, last)
    run = np.repeat(np.arange(first.size), last - first)
    i = np.arange(n)
    start, stop = np.maximum(i - before, first[run]), np.minimum(i + after + 1, last[run])
    # running sums of D less its mean: they stay small, so their differences keep D's precision
    mean = D.mean(axis=0)
    cs = np.concatenate([np.zeros((1,) + D.shape[1:]), np.cumsum(D - mean, axis=0)])
    return mean + (cs[stop] - cs[start]) / (stop - start).reshape((-1,) + (1,) * (D.ndim - 1))
