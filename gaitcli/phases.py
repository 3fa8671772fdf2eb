"""Phase models: which walking phase k each frame of a gait cycle belongs to.

Step 1 of the method (paper Algorithm 1) needs the data split into subsets in
which the constraint ``A_k`` is consistent; the paper uses walking phases.
Every model here answers ``boundaries(leg, cycle)``: the row indices where
phases 2..K start inside the cycle.  Phase labels are 1..K; 0 marks frames
outside accepted cycles.

* :class:`TableIIPhases` (``table2``): the paper's three phases (Sec. 3.3,
  Table II), computed on the two-link foot position ``r = (r1, r2)`` from the
  joint angles and the thigh/shank lengths:

  1. from initial contact until ``r1 < -0.8 r1^0`` (``r1^0``: r1 at initial
     contact);
  2. until the knee reaches maximum flexion (minimum of ``x2 = q2``);
  3. until the foot height returns below its height at initial contact, which
     is the next initial contact: the cycle's end.

  Where a Table II condition is not reached in a cycle, a fallback with the
  same functional role sets the boundary (the same rule in training and
  scoring; on the healthy sample data every boundary is Table II's):

  * phase 1 (loaded stance, the foot moving back under the hip) ends at the
    foot's most posterior point between initial contact and toe-off
    (``fallback:most-posterior``; ``fallback:toe-off`` when the foot is still
    moving back at toe-off) if ``r1`` never falls below ``-0.8 r1^0``, e.g.
    with little hip extension (crouch, short steps, a real treadmill leg with
    -4.8 deg hip extension);
  * phase 2 (knee flexing to lift the foot) ends at the knee-flexion maximum
    after phase 1 if it is interior and at least ``knee_clear_deg`` (5 deg)
    more flexed than at the end of phase 1; otherwise (stiff knee) at
    ``swing_share`` (0.3) of the swing, from toe-off (or the end of phase 1,
    if later) to the next initial contact (``fallback:swing-share``): in
    healthy gait peak knee flexion comes at about 30 % of swing (toe-off at
    60 %, peak at 72 % of the cycle; the healthy sample data: median 0.30,
    5-95 % 0.18-0.48).

  Only a cycle that needs a fallback and has no toe-off is rejected.
* :class:`ContactPhases` (``contacts``): stance (heel strike to toe-off) and
  swing (toe-off to the next heel strike).
* :class:`EqualPhases` (``equal:K``): K phases of equal duration.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gaitcli.cycles import Cycle
from gaitcli.events import DEFAULT_LINKS_M, lowpass
from gaitcli.kinematics import LegKinematics, foot_position


class PhaseError(ValueError):
    """A cycle's phase boundaries cannot be found (the cycle is then rejected)."""


@dataclass(frozen=True)
class TableIIPhases:
    """The paper's three-phase model (Sec. 3.3, Table II).

    Parameters
    ----------
    cutoff_hz : float, default=8.0
        Zero-phase low-pass applied to the joint angles before the foot position
        ``r1`` of the phase-1 end crossing is computed (0 = off).  Near the end of
        stance the foot moves back only 3-5 mm per frame at 120 Hz, so unfiltered
        angle noise of 0.5 deg (7-9 mm of ``r1``) would move that boundary by
        several frames.
    heel_strike_window_s : float, default=0.125
        Half-width of the window around the heel strike from which ``r1^0`` is
        estimated: a straight line on each side of the heel strike, continuous
        at it, fitted to the unfiltered ``r1``.  The heel strike is a corner of
        ``r1`` (the velocity changes there), which a low-pass filter would round
        off, and a single frame carries the full angle noise.
    knee_clear_deg : float, default=5.0
        The knee-flexion maximum after phase 1 ends phase 2 only if it is at
        least this much more flexed than the knee at the end of phase 1 (and
        not on the cycle's last frame); otherwise the swing-share fallback.
    swing_share : float, default=0.3
        Fallback end of phase 2 as a share of the swing (toe-off to the next
        initial contact).

    Notes
    -----
    On simulated trials (S1/S4/S7 x 93/119/140 spm, 8 cycles, seeds 4-13, true
    heel strikes) the share of phase-1 ends within 2 frames of the truth is
    100 % without noise and 97 % with 0.5 deg white noise on the angles (the
    previous rule, 12 Hz and ``r1^0`` from the filtered heel-strike frame: 89 %).
    With the exact ``r1^0`` the crossing alone gives 99 % at 0.5 deg, so the
    Table II rule itself, a threshold on a slowly moving foot, limits what any
    ``r1^0`` estimate can reach.  The knee maximum of the phase-2 end is taken
    on the unfiltered angle: it is a sharp turn, which filtering would blunt.
    """

    cutoff_hz: float = 8.0
    heel_strike_window_s: float = 0.125
    knee_clear_deg: float = 5.0
    swing_share: float = 0.3
    n_phases = 3
    spec = "table2"

    def boundaries(self, leg: LegKinematics, cycle: Cycle) -> list[int]:
        """Rows where phases 2 and 3 start (see :meth:`locate`)."""
        return self.locate(leg, cycle)[0]

    def locate(self, leg: LegKinematics, cycle: Cycle) -> tuple[list[int], tuple[str, str]]:
        """Phase 2 and 3 start rows and the rule that set each (Table II or its fallback).

        Raises
        ------
        PhaseError
            When a fallback is needed and the cycle has no toe-off.
        """
        lengths = leg.link_lengths_m or DEFAULT_LINKS_M
        seg = slice(cycle.start, cycle.end)
        n = cycle.end - cycle.start
        toe_off = None if cycle.toe_off is None else cycle.toe_off - cycle.start
        pad = int(round(0.25 * leg.rate_hz))  # filter with context, then cut the cycle out
        lo, hi = max(cycle.start - pad, 0), min(cycle.end + pad, leg.n_frames)
        x = lowpass(leg.x[lo:hi], leg.rate_hz, self.cutoff_hz)[cycle.start - lo : cycle.end - lo]
        r1 = foot_position(x, lengths)[:, 0]
        r1_0 = self.heel_strike_r1(leg, cycle, lengths)
        below = np.flatnonzero(r1[1:] < -0.8 * r1_0) + 1
        if r1_0 > 0 and below.size:
            b1, rule1 = int(below[0]), "table2"
        else:
            if toe_off is None:
                raise PhaseError("phase 1 end (r1 < -0.8 r1 at heel strike) not reached and no toe-off to fall back on")
            b1 = 1 + int(np.argmin(r1[1 : toe_off + 1]))
            rule1 = "fallback:toe-off" if b1 == toe_off else "fallback:most-posterior"
        q2 = leg.x[seg, 1]
        b2 = b1 + int(np.argmin(q2[b1:]))
        if b1 < b2 < n - 1 and q2[b1] - q2[b2] >= np.deg2rad(self.knee_clear_deg):
            rule2 = "table2"
        else:
            swing = max(b1, toe_off if toe_off is not None else b1)
            b2 = swing + max(int(round(self.swing_share * (n - swing))), 1)
            if b2 >= n:
                raise PhaseError("no frames left for phases 2 and 3 after the end of phase 1")
            rule2 = "fallback:swing-share"
        return [cycle.start + b1, cycle.start + b2], (rule1, rule2)

    def heel_strike_r1(self, leg: LegKinematics, cycle: Cycle, lengths) -> float:
        """``r1^0``: the foot's forward position at the heel strike, from a line on each side of it.

        Least squares on the unfiltered ``r1`` of the frames within
        ``heel_strike_window_s`` of the heel strike (inside the recording and
        before the next heel strike) with the model
        ``r1(t) = a + b (t - t_hs)_- + c (t - t_hs)_+``; ``a`` is returned.
        """
        m = max(int(round(self.heel_strike_window_s * leg.rate_hz)), 1)
        lo, hi = max(cycle.start - m, 0), min(cycle.start + m + 1, cycle.end)
        r1 = foot_position(leg.x[lo:hi], lengths)[:, 0]
        t = np.arange(lo, hi, dtype=float) - cycle.start
        design = np.stack([np.ones_like(t), np.minimum(t, 0.0), np.maximum(t, 0.0)], axis=1)
        return float(np.linalg.lstsq(design, r1, rcond=None)[0][0])


@dataclass(frozen=True)
class ContactPhases:
    """Stance (heel strike to toe-off) and swing (toe-off to next heel strike)."""

    n_phases = 2
    spec = "contacts"

    def boundaries(self, leg: LegKinematics, cycle: Cycle) -> list[int]:
        """The toe-off row (swing start)."""
        return self.locate(leg, cycle)[0]

    def locate(self, leg: LegKinematics, cycle: Cycle) -> tuple[list[int], tuple[str]]:
        """The toe-off row and its rule (``"toe-off"``)."""
        if cycle.toe_off is None:
            raise PhaseError("no toe-off in this cycle")
        return [cycle.toe_off], ("toe-off",)


@dataclass(frozen=True)
class EqualPhases:
    """K phases of equal duration (by percent of cycle)."""

    k: int = 3

    @property
    def n_phases(self) -> int:
        return self.k

    @property
    def spec(self) -> str:
        return f"equal:{self.k}"

    def boundaries(self, leg: LegKinematics, cycle: Cycle) -> list[int]:
        """Rows where phases 2..K start."""
        return self.locate(leg, cycle)[0]

    def locate(self, leg: LegKinematics, cycle: Cycle) -> tuple[list[int], tuple[str, ...]]:
        """Rows where phases 2..K start and their rules (``"equal"`` each)."""
        n = cycle.end - cycle.start
        return [cycle.start + int(round(n * j / self.k)) for j in range(1, self.k)], ("equal",) * (self.k - 1)


PhaseModel = TableIIPhases | ContactPhases | EqualPhases


@dataclass(frozen=True)
class PhasedCycle:
    """An accepted cycle with its phase start rows and the rule that set each boundary.

    Attributes
    ----------
    cycle : Cycle
    starts : tuple of int
        Phase start rows, ``starts[0] == cycle.start`` (the initial contact).
    rules : tuple of str
        One per boundary ``starts[1:]``: ``"table2"``, ``"fallback:most-posterior"``,
        ``"fallback:toe-off"``, ``"fallback:swing-share"`` (:class:`TableIIPhases`),
        ``"toe-off"`` (:class:`ContactPhases`) or ``"equal"`` (:class:`EqualPhases`).
    """

    cycle: Cycle
    starts: tuple[int, ...]
    rules: tuple[str, ...] = ()


def assign_phases(
    leg: LegKinematics, cycles: list[Cycle], model: PhaseModel
) -> tuple[np.ndarray, list[Cycle], list[PhasedCycle]]:
    """Label every frame with its phase.

    Returns
    -------
    labels : ndarray of int (n_frames,)
        Phase 1..K inside accepted cycles, 0 elsewhere.
    cycles : list of Cycle
        The input cycles; those whose boundaries could not be found are now
        rejected with the reason.
    phased : list of PhasedCycle
        The accepted cycles with their phase start rows.
    """
    labels = np.zeros(leg.n_frames, dtype=np.int8)
    out, phased = [], []
    for cycle in cycles:
        if cycle.accepted:
            try:
                inner, rules = model.locate(leg, cycle)
            except PhaseError as exc:
                cycle = replace(cycle, accepted=False, reason=str(exc))
            else:
                starts = (cycle.start, *inner)
                edges = (*starts, cycle.end)
                for k in range(len(starts)):
                    labels[edges[k]:edges[k + 1]] = k + 1
                phased.append(PhasedCycle(cycle, starts, tuple(rules)))
        out.append(cycle)
    return labels, out, phased


#: Plain names of the phases of the named phase models (reports and label reasons).
PHASE_NAMES = {
    "table2": ("stance", "pre-swing to mid-swing", "mid-swing to heel strike"),
    "contacts": ("stance", "swing"),
}


def phase_names(spec: str, n_phases: int) -> tuple[str, ...]:
    """Plain names of the phases of the model's phase model.

    ``table2`` and ``contacts`` have named phases; ``equal:K`` phases are named
    by their share of the cycle (``"0-33 %"``); anything else ``"phase k"``.
    """
    if spec in PHASE_NAMES and len(PHASE_NAMES[spec]) == n_phases:
        return PHASE_NAMES[spec]
    if spec.startswith("equal:"):
        edges = [round(100 * j / n_phases) for j in range(n_phases + 1)]
        return tuple(f"{a}\u2013{b} % of the cycle" for a, b in zip(edges[:-1], edges[1:]))
    return tuple(f"phase {k}" for k in range(1, n_phases + 1))
