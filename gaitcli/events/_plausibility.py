"""Plausibility of one trial's events: does every detected cycle start at a real initial contact of walking?

A detector can be wrong without failing: on a walker whose stance foot slides the
velocity detector finds contacts half a cycle off, and stepping in place gives
"cycles" that are not walking.  :func:`check_events` tests the events of one leg,
given the other leg's events of the same detector, per trial (the medians over
its cycles, so that one odd step does not decide).  Events with fewer than two
initial contacts fail first (``no initial contacts found``: no cycle to check),
whatever their source.  Then:

* ``stance share``: one toe-off between two initial contacts, the median stance
  share within :data:`STANCE_SHARE` (every source);
* ``still foot`` (positions only): during stance the foot rests on the ground:
  its median speed relative to the ground (:func:`gaitcli.events._velocity.foot_speed`,
  a share of the walking speed) below :data:`STILL_STANCE`.  Every kinematic
  detector relies on a resting stance foot; where the foot slides (a body model
  the detectors do not expect, as the simulated walkers) their events are not
  evidence, and events half a cycle off or of the other side put "stance" in
  the swing (about 2.3 x the walking speed on the real trials).  Positions
  without a walking speed over the ground (:func:`foot_speed` None: the pelvis
  moves less than 0.1 m/s faster than the ground the feet rest on, which every
  real walk, treadmill included, exceeds) fail too: where the feet slide with
  the body no kinematic detector's events are evidence (the simulated walkers
  at 93 steps/min, whose every detector agrees with the others but lies 8-16 %
  of the cycle from the true contacts);
* ``alternation`` (both legs' events of the same source): the other leg's
  initial contact at :data:`ALTERNATION` of the cycle (median over cycles);
* ``agreement`` (a kinematic detector whose independent second detector,
  :data:`SECOND_DETECTOR`, finds contacts on the leg): the second detector's
  nearest initial contact, as a share of the cycle wrapped to +-50 % (a contact
  it missed lies a whole cycle away and counts as 0), within
  :data:`AGREEMENT` (median over cycles).  Foot velocity and foot position
  against the pelvis are different signals, as are the shank's angular
  velocity and the two-link foot position.

MVNX foot contacts (``contacts``) are not checked: they are the recording
system's own contact model, and the only ones at hand are the simulator's
truth, whose body breaks every check above (its legs are not coupled, so its
contacts fall anywhere in the other leg's cycle; its stance foot slides at
0.5-2.5 x the walking speed; its crouch walker's stance share is 33 %).

:func:`walking_excursion` is the per-cycle test that a cycle is walking at all, for
every source: the foot's fore-aft excursion relative to the pelvis (positions,
else the two-link foot from the angles and leg lengths) must reach
:data:`MIN_EXCURSION_M`, or the pelvis progress :data:`MIN_PROGRESS_M` over the
cycle (the simulator's severe crouch and stiff-knee walkers step 0.11-0.17 m but
travel 0.32-0.44 m per cycle).  :func:`walking_anywhere` is its form for a leg
without an accepted cycle: the largest ranges over any stretch as long as the
longest cycle.

Derivation of the thresholds (``benchmarks/event_plausibility.py``; real
recordings of ``../shared/data/real``: treadmill SI02 and the six children's
straight walks and 90 degree turns, their file events and the velocity and zeni
detectors' events; range over legs of the per-leg median, excursion over cycles):

============================  ===========  ===========  ===================================
statistic                     real range   threshold    what it rejects
============================  ===========  ===========  ===================================
stance share                  0.56-0.67    0.45-0.75    velocity on the simulated walkers
                                                        0.32-0.39
stance foot speed / walking   0.01-0.03    <= 0.10      sliding stance foot (simulated
                                                        walkers 0.2-0.7), half-cycle shift
contralateral contact         0.46-0.54    0.35-0.65    both legs' contacts together
                                                        (issue #34: 0.05)
foot excursion (each cycle)   0.31-0.70 m  >= 0.20 m    stepping in place 0.06-0.13 m
pelvis progression per cycle  0 (treadmill)  >= 0.10 m  stepping in place <= 0.015 m
                              0.8-1.3 m                 (0.02-0.47 m in 33 s)
second detector's contact     0.00-0.05    <= 0.25      a half-cycle shift 0.45-0.50
(velocity~zeni, shank~height)
============================  ===========  ===========  ===================================

A cycle is walking when either of the last two holds.

The alternation range is the issue's "roughly 35-65 %"; the others lie between
the real range and the failure they reject, nearer the failure.  The agreement
(per leg, the median over its cycles; 22-26 legs of the real trials per pair):
velocity~zeni 0.019-0.044, zeni~velocity 0.019-0.044, highpass~velocity
0.015-0.046, shank~height and height~shank 0.000-0.024, the largest single
cycle 0.046; every event of the first detector shifted by half its median cycle
gives 0.45-0.50.  0.25 is the middle between agreeing and half a cycle off,
five times the largest real disagreement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.events._base import DEFAULT_LINKS_M, GaitEvents
from gaitcli.events._signals import has_lab_positions
from gaitcli.events._velocity import foot_speed
from gaitcli.kinematics import LegKinematics, foot_position

#: Median stance share (toe-off minus contact over the cycle) of a walking leg.
STANCE_SHARE = (0.45, 0.75)
#: Largest median stance-foot speed relative to the ground, as a share of the walking speed.
STILL_STANCE = 0.10
#: Where the other leg's initial contact lies in the cycle (median share).
ALTERNATION = (0.35, 0.65)
#: Smallest fore-aft excursion of the foot relative to the pelvis over a walking cycle, metres.
MIN_EXCURSION_M = 0.20
#: Smallest pelvis progression over a cycle that makes short steps walking (overground), metres.
MIN_PROGRESS_M = 0.10
#: Largest median distance to the second detector's nearest initial contact, share of the cycle.
AGREEMENT = 0.25
#: The independent second detector of each kinematic detector (``agreement``; see the module docstring).
SECOND_DETECTOR = {"velocity": "zeni", "highpass": "velocity", "zeni": "velocity", "shank": "height",
                   "height": "shank"}
#: Sources whose events are not checked (see the module docstring).
UNCHECKED_SOURCES = frozenset({"contacts"})


@dataclass(frozen=True)
class EventCheck:
    """The outcome of :func:`check_events` for one leg.

    Attributes
    ----------
    source : str
        The detector(s) of the events checked (``velocity``, ``file+velocity``).
    checked : tuple of str
        The checks applied (``stance share``, ``still foot``, ``alternation``).
    reason : str
        Why the events failed ("" when they passed).
    """

    source: str
    checked: tuple[str, ...]
    reason: str = ""

    @property
    def passed(self) -> bool:
        return not self.reason

    def words(self) -> str:
        """``events checked: stance share, alternation; source velocity`` (``failed: ...`` when they failed)."""
        text = f"events checked: {', '.join(self.checked) or 'none'}; source {self.source}"
        return text if self.passed else f"{text}; failed: {self.reason}"


def unchecked(source: str) -> bool:
    """True for events whose every source is exempt (:data:`UNCHECKED_SOURCES`)."""
    return set(source.split("+")) <= UNCHECKED_SOURCES


def stance_shares(events: GaitEvents) -> np.ndarray:
    """Per cycle (consecutive initial contacts with exactly one toe-off between), the stance share."""
    hs, to = np.asarray(events.heel_strikes, int), np.asarray(events.toe_offs, int)
    out = []
    for a, b in zip(hs[:-1], hs[1:]):
        inside = to[(to > a) & (to < b)]
        if inside.size == 1:
            out.append((inside[0] - a) / (b - a))
    return np.asarray(out, dtype=float)


def contralateral_shares(events: GaitEvents, other: GaitEvents) -> np.ndarray:
    """Per cycle of ``events``, where the first initial contact of ``other`` inside it lies (share of the cycle)."""
    hs, oh = np.asarray(events.heel_strikes, int), np.asarray(other.heel_strikes, int)
    if hs.size < 2 or oh.size == 0:
        return np.zeros(0)
    at = np.searchsorted(oh, hs[:-1], side="left")
    ok = at < oh.size
    first = oh[np.minimum(at, oh.size - 1)]
    ok &= first < hs[1:]
    return ((first - hs[:-1]) / (hs[1:] - hs[:-1]))[ok]


def agreement_shares(events: GaitEvents, second: GaitEvents) -> np.ndarray:
    """Per cycle of ``events``, the offset of ``second``'s nearest initial contact from the cycle's, as a share
    of the cycle wrapped to [-0.5, 0.5] (a contact ``second`` missed, a whole cycle away, counts as 0)."""
    hs, sh = np.asarray(events.heel_strikes, int), np.asarray(second.heel_strikes, int)
    if hs.size < 2 or sh.size == 0:
        return np.zeros(0)
    at = np.searchsorted(sh, hs[:-1])
    before, after = sh[np.maximum(at - 1, 0)], sh[np.minimum(at, sh.size - 1)]
    nearest = np.where(np.abs(after - hs[:-1]) < np.abs(before - hs[:-1]), after, before)
    share = (nearest - hs[:-1]) / np.diff(hs)
    return share - np.round(share)


def stance_frames(events: GaitEvents, n: int) -> np.ndarray:
    """Boolean stance frames of the complete cycles: from each initial contact to its one toe-off."""
    hs, to = np.asarray(events.heel_strikes, int), np.asarray(events.toe_offs, int)
    stance = np.zeros(n, bool)
    for a, b in zip(hs[:-1], hs[1:]):
        inside = to[(to > a) & (to < b)]
        if inside.size == 1:
            stance[a:inside[0]] = True
    return stance


def check_events(leg: LegKinematics, events: GaitEvents, other: GaitEvents | None = None,
                 second: GaitEvents | None = None) -> EventCheck:
    """Check one leg's events (see the module docstring); ``other``: the other leg's events of the same source,
    ``second``: this leg's events of the source's second detector (:data:`SECOND_DETECTOR`)."""
    source = events.method
    if events.heel_strikes.size < 2:  # every source, contacts too: no cycle to use
        return EventCheck(source, (), "no initial contacts found" if events.heel_strikes.size == 0 else
                          "one initial contact found (a cycle needs two)")
    if unchecked(source):
        return EventCheck(source, ())
    checked: list[str] = []
    failed: list[str] = []

    def within(name: str, values: np.ndarray, bounds: tuple[float, float], text: str) -> None:
        """Check that the median of ``values`` lies within ``bounds``; ``text`` names it (``{median}`` in %)."""
        checked.append(name)
        median = float(np.median(values))
        if not bounds[0] <= median <= bounds[1]:
            failed.append(text.format(median=f"{100 * median:.0f}", lo=f"{100 * bounds[0]:.0f}",
                                      hi=f"{100 * bounds[1]:.0f}"))

    shares = stance_shares(events)
    if shares.size:
        within("stance share", shares, STANCE_SHARE, "stance share {median} % (walking {lo}-{hi} %)")
        stance = stance_frames(events, leg.n_frames)
        positions = has_lab_positions(leg)
        speed = foot_speed(leg) if positions else None
        if speed is not None and stance.any():
            checked.append("still foot")
            median = float(np.median(speed[stance]))
            if median > STILL_STANCE:
                failed.append(f"stance foot moves at {median:.2f} x walking speed (at rest: <= {STILL_STANCE:g})")
        elif positions:
            checked.append("still foot")
            failed.append("no walking speed over the ground (below 0.1 m/s: standing, stepping in place, or feet "
                          "that slide with the body)")
    contra = contralateral_shares(events, other) if other is not None else np.zeros(0)
    if contra.size:
        within("alternation", contra, ALTERNATION, "other leg's contact at {median} % of the cycle (alternating: "
               "{lo}-{hi} %)")
    agree = np.abs(agreement_shares(events, second)) if second is not None else np.zeros(0)
    if agree.size:
        within("agreement", agree, (0.0, AGREEMENT), f"{second.method}'s initial contacts {{median}} % of the cycle "
               "away (agreeing: at most {hi} %)")
    return EventCheck(source, tuple(checked), "; ".join(failed))


def forward_foot(leg: LegKinematics) -> np.ndarray:
    """The foot's forward position relative to the pelvis (n,): positions, else the two-link foot from the angles."""
    if leg.foot_rel is not None and np.isfinite(leg.foot_rel[:, 0]).all():
        return leg.foot_rel[:, 0]
    return foot_position(leg.x, leg.link_lengths_m or DEFAULT_LINKS_M)[:, 0]


def walking_excursion(forward: np.ndarray, pelvis: np.ndarray | None, start: int, end: int) -> str:
    """Why rows ``start:end`` are not a walking cycle, else "".

    Not walking: the foot's fore-aft excursion relative to the pelvis (``forward``)
    below :data:`MIN_EXCURSION_M` while the pelvis (``pelvis``, forward position;
    None without positions) progresses less than :data:`MIN_PROGRESS_M`.  A
    treadmill walk has the excursion, a patient's short steps overground the
    progression; stepping, shuffling or turning on the spot neither.
    """
    span = float(np.ptp(forward[start:end])) if end > start else 0.0
    progress = abs(float(pelvis[min(end, pelvis.size - 1)] - pelvis[start])) if pelvis is not None else 0.0
    return _not_walking(span, progress)


def walking_anywhere(forward: np.ndarray, pelvis: np.ndarray | None, window: int) -> str:
    """Why no stretch of ``window`` rows (the longest cycle) can be a walking cycle, else "".

    The leg-level form of :func:`walking_excursion`, for a leg without an
    accepted cycle (no detector found initial contacts, or only cycles
    rejected for other reasons): the largest fore-aft range of the
    foot and of the pelvis over any ``window`` consecutive rows.  Each bounds
    what :func:`walking_excursion` would measure on any cycle of at most
    ``window`` rows, so a leg this rejects has no walking cycle to find.
    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d  # lazy, as the detectors' scipy

    def widest(x: np.ndarray) -> float:
        w = max(1, min(int(window), x.size))
        return float(np.max(maximum_filter1d(x, w, mode="nearest") - minimum_filter1d(x, w, mode="nearest")))

    span = widest(forward) if forward.size else 0.0
    progress = widest(pelvis) if pelvis is not None and pelvis.size else 0.0
    return _not_walking(span, progress, f" at most over any {window} frames (the longest cycle)")


def _not_walking(span: float, progress: float, within: str = "") -> str:
    """The not-walking reason for a foot excursion ``span`` and a pelvis progress ``progress`` (m), "" if walking."""
    if span >= MIN_EXCURSION_M or progress >= MIN_PROGRESS_M:
        return ""
    return (f"not walking: the foot moves {span:.2f} m fore and aft relative to the pelvis and the pelvis "
            f"{progress:.2f} m{within} (walking: at least {MIN_EXCURSION_M:g} m or {MIN_PROGRESS_M:g} m; stepping, "
            "shuffling or turning on the spot)")


@dataclass(frozen=True)
class CheckedEvents:
    """A leg's events with their check, and the checks of the sources tried before them (``auto`` only).

    Attributes
    ----------
    events : GaitEvents
        The first events that passed, else the first failed source's events that found a cycle (whose
        cycles are then rejected).
    check : EventCheck
    failed : tuple of EventCheck
        The sources that failed before ``events`` were chosen (every one tried when none passed).
    named : bool
        The detector was named by the user (``--events NAME``): cycles of events
        that fail are kept, marked in their rows and on stderr, not rejected.
    """

    events: GaitEvents
    check: EventCheck
    failed: tuple[EventCheck, ...] = ()
    named: bool = False

    @property
    def rejects(self) -> bool:
        """True when the cycles of these events are rejected for them (they failed, and ``auto`` chose them)."""
        return not self.check.passed and not self.named

    def note(self) -> str | None:
        """What stderr says when a source failed: which, why, and what was used instead (None otherwise)."""
        if not self.failed:
            return None
        first, *rest = self.failed
        why = f"{first.source} failed ({first.reason})" + (
            f", then {', '.join(c.source for c in rest)}" if rest else "")
        if self.check.passed:
            return f"events: {why}; using {self.check.source} ({self.check.words()})"
        if self.named and self.events.heel_strikes.size < 2:
            return f"events: {why}; --events asked for it, so the leg has no cycle"
        if self.named:
            return f"events: {why}; its cycles are used as --events asked, marked in the rows"
        return f"events: {why}; no detector's events pass, every cycle is rejected"

    def words(self) -> str:
        """The ``events_check`` text of a cycle row: the check, and the sources that failed before it."""
        if not self.check.passed:
            rest = [c.source for c in self.failed if c is not self.check]
            return self.check.words() + (f"; {', '.join(rest)} failed too" if rest else "")
        tried = "; ".join(f"{c.source} failed: {c.reason}" for c in self.failed)
        return self.check.words() + (f" (after {tried})" if tried else "")


def choose_checked(legs: list[LegKinematics], attempts: list, *, named: bool = False,
                   second=None) -> dict[str, CheckedEvents]:
    """Per side, the events of the first attempt that passes :func:`check_events`.

    Parameters
    ----------
    legs : list of LegKinematics
        The legs of one recording (one or both sides).
    attempts : list of callable
        ``attempt(leg) -> GaitEvents or None`` (None: the source is not available on the leg), in order of
        preference; each is applied to every leg, and a leg's events are checked against the other leg's
        events of the same attempt.
    second : callable, optional
        ``second(leg, source) -> GaitEvents or None``: the leg's events of the
        source's second detector (:data:`SECOND_DETECTOR`) for ``agreement``.

    Returns
    -------
    dict
        Side to :class:`CheckedEvents`.  An attempt without two initial
        contacts on a leg fails (``no initial contacts found``).  A leg where
        every attempt fails keeps the events of the first attempt that found a
        cycle (else the first attempt's) with their failed check, all attempts
        in ``failed`` (``named``: the detector was named, see :attr:`CheckedEvents.named`).
    """
    chosen: dict[str, CheckedEvents] = {}
    failed: dict[str, list[EventCheck]] = {leg.side: [] for leg in legs}
    first: dict[str, tuple[GaitEvents, EventCheck]] = {}
    for attempt in attempts:
        found = {leg.side: attempt(leg) for leg in legs}  # every leg: the other one's alternation needs it
        for leg in legs:
            events = found[leg.side]
            if events is None or leg.side in chosen or events.method in {c.source for c in failed[leg.side]}:
                continue
            other = next((found[o.side] for o in legs if o.side != leg.side), None)
            check = check_events(leg, events, other, second(leg, events.method) if second else None)
            if check.passed:
                chosen[leg.side] = CheckedEvents(events, check, tuple(failed[leg.side]))
                continue
            failed[leg.side].append(check)
            if leg.side not in first or first[leg.side][0].heel_strikes.size < 2 <= events.heel_strikes.size:
                first[leg.side] = (events, check)
        if len(chosen) == len(legs):
            break
    for leg in legs:
        if leg.side not in chosen and leg.side in first:
            chosen[leg.side] = CheckedEvents(*first[leg.side], tuple(failed[leg.side]), named)
    return chosen
