"""Gait cycles from heel strikes, their acceptance, and spatiotemporal parameters.

A cycle runs from one heel strike to the next heel strike of the same foot
(paper Sec. 2.1).  Cycles that are too short or too long for walking, contain a
gap in the frame numbers, or whose heel-strike / toe-off order is wrong are
kept in the list with ``accepted=False`` and a ``reason``; never dropped
silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.events import GaitEvents
from gaitcli.kinematics import SHORTEST_CYCLE_S, LegKinematics
from gaitcli.settings import CYCLE_S, check, ranged


@dataclass(frozen=True)
class CycleBounds:
    """Acceptance bounds for a walking cycle (stride) duration, seconds (``0 < min_s < max_s <= 60``)."""

    min_s: float = ranged(SHORTEST_CYCLE_S, CYCLE_S)
    max_s: float = ranged(2.5, CYCLE_S)

    def __post_init__(self):
        check(self)
        if not self.min_s < self.max_s:
            raise ValueError(f"cycle bounds {self.min_s:g}..{self.max_s:g} s; expected min_s < max_s")


@dataclass(frozen=True)
class Cycle:
    """One gait cycle of one leg.

    Attributes
    ----------
    number : int
        0-based position in the leg's cycle list.
    start, end : int
        Row indices of the heel strike and the next heel strike (exclusive end).
    toe_off : int or None
        Row index of the toe-off inside the cycle, when known.
    accepted : bool
    reason : str
        Why the cycle was rejected ("" when accepted).
    """

    number: int
    start: int
    end: int
    toe_off: int | None
    accepted: bool
    reason: str = ""

    @property
    def frames(self) -> slice:
        return slice(self.start, self.end)


def segment_cycles(leg: LegKinematics, events: GaitEvents, bounds: CycleBounds = CycleBounds()) -> list[Cycle]:
    """Cut a leg's frames into cycles between consecutive heel strikes.

    Parameters
    ----------
    leg : LegKinematics
    events : GaitEvents
    bounds : CycleBounds, optional

    Returns
    -------
    list of Cycle
        All candidate cycles, accepted or not, in time order.
    """
    hs = np.asarray(events.heel_strikes, dtype=int)
    to = np.asarray(events.toe_offs, dtype=int)
    frames = leg.frame_index
    cycles = []
    for number, (start, end) in enumerate(zip(hs[:-1], hs[1:])):
        duration = (end - start) / leg.rate_hz
        inside = to[(to > start) & (to < end)]
        reason = ""
        if np.any(np.diff(frames[start:end + 1 if end < frames.size else end]) != 1):
            reason = "gap in frame numbers"
        elif duration < bounds.min_s:
            reason = f"too short for walking ({duration:.2f} s < {bounds.min_s:g} s)"
        elif duration > bounds.max_s:
            reason = f"too long for walking ({duration:.2f} s > {bounds.max_s:g} s)"
        elif to.size and inside.size != 1:
            reason = f"{inside.size} toe-offs between heel strikes (expected 1)"
        toe_off = int(inside[0]) if inside.size == 1 else None
        cycles.append(Cycle(number, int(start), int(end), toe_off, not reason, reason))
    return cycles


@dataclass(frozen=True)
class CycleParameters:
    """Spatiotemporal parameters of one cycle.

    Attributes
    ----------
    stride_time_s : float
    cadence_spm : float
        Steps per minute, ``120 / stride_time_s`` (one stride = two steps; some
        tools report strides per minute, half this value).
    stance_pct, swing_pct : float
        Percent of the cycle before / after toe-off (NaN without toe-off).
    stride_length_m, speed_mps : float
        Pelvis progression along the walking direction over the cycle and its
        rate (NaN without positions; near 0 on a treadmill).
    """

    stride_time_s: float
    cadence_spm: float
    stance_pct: float
    swing_pct: float
    stride_length_m: float
    speed_mps: float


def cycle_parameters(leg: LegKinematics, cycle: Cycle) -> CycleParameters:
    """Stride time, cadence, stance/swing percent, stride length and speed of a cycle."""
    stride = (cycle.end - cycle.start) / leg.rate_hz
    stance = 100.0 * (cycle.toe_off - cycle.start) / (cycle.end - cycle.start) if cycle.toe_off is not None else np.nan
    length = np.nan
    if leg.pelvis_fwd is not None:
        end = min(cycle.end, leg.n_frames - 1)
        length = abs(float(leg.pelvis_fwd[end] - leg.pelvis_fwd[cycle.start]))
    return CycleParameters(stride, 120.0 / stride, stance, 100.0 - stance, length, length / stride)


def symmetry_index(left: float, right: float) -> float:
    """Left/right symmetry index ``100 (L - R) / (0.5 (L + R))`` in percent (0 = symmetric)."""
    mean = 0.5 * (left + right)
    return float(100.0 * (left - right) / mean) if mean else float("nan")
