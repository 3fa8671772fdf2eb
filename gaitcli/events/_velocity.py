"""Foot-velocity detector: contact while the heel or the toe moves with the ground.

References
----------
O'Connor CM, Thorpe SK, O'Malley MJ, Vaughan CL (2007). Automatic detection of
gait events using kinematic data. Gait & Posture 25(3):469-474.
Ghoussayni S, Stevens C, Durham S, Ewins D (2004). Assessment and validation of
a simple automated method for the detection of gait events and intervals.
Gait & Posture 20(3):266-272.
Bruening DA, Ridge ST (2014). Automated event detection algorithms in
pathological gait. Gait & Posture 39(1):472-477.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from gaitcli.events._base import GaitEvents, debounce, lowpass, runs
from gaitcli.events._signals import foot_points, has_lab_positions, hysteresis
from gaitcli.kinematics import LegKinematics


def ground_velocity(velocities: np.ndarray, bin_m_s: float = 0.05) -> float:
    """The velocity a foot at rest holds: the mode of all samples (histogram of ``bin_m_s`` bins).

    The median is not used: in fast or short overground trials the feet are in
    stance for less than half of the samples.  The histogram spans the 1st to
    99th percentile; the mode bin is refined to the median of the samples
    within one bin of its centre.
    """
    v = np.asarray(velocities, dtype=float).ravel()
    lo, hi = (float(x) for x in np.percentile(v, [1.0, 99.0]))  # marker glitches do not widen the histogram
    if hi - lo < bin_m_s:
        return float(np.median(v))
    counts, edges = np.histogram(v, bins=np.arange(lo, hi + bin_m_s, bin_m_s))
    centre = edges[np.argmax(counts)] + 0.5 * bin_m_s
    return float(np.median(v[np.abs(v - centre) <= bin_m_s]))


def foot_speed(leg: LegKinematics, *, cutoff_hz: float = 10.0, min_speed_m_s: float = 0.1,
               ground_bin_m_s: float = 0.05) -> np.ndarray | None:
    """Speed of the slower of heel and toe relative to the ground per frame, as a share of the walking speed.

    Steps 1-2 of :class:`FootVelocityEvents`: forward laboratory positions
    low-pass filtered at ``cutoff_hz`` and differentiated, the ground velocity
    (:func:`ground_velocity`) subtracted, divided by the walking speed (median
    pelvis velocity minus the ground's).  None when the walking speed is below
    ``min_speed_m_s`` (standing).

    The last :data:`_RECENT_LEGS` results are kept by the leg's identity (read-only
    arrays): the velocity detector and the still-foot check of
    :mod:`gaitcli.events._plausibility` ask for the same leg's speed in turn.
    """
    key = (id(leg), cutoff_hz, min_speed_m_s, ground_bin_m_s)
    with _recent_lock:
        hit = _recent.get(key)
    if hit is not None and hit[0] is leg:
        return hit[1]
    speed = _foot_speed(leg, cutoff_hz, min_speed_m_s, ground_bin_m_s)
    if speed is not None:
        speed.flags.writeable = False
    with _recent_lock:  # tasks of a threaded worker (dask) share the module
        _recent[key] = (leg, speed)
        while len(_recent) > _RECENT_LEGS:
            del _recent[next(iter(_recent))]
    return speed


#: Legs whose :func:`foot_speed` is kept (both legs of one recording).
_RECENT_LEGS = 2
_recent: dict[tuple, tuple[LegKinematics, np.ndarray | None]] = {}
_recent_lock = threading.Lock()


def _foot_speed(leg: LegKinematics, cutoff_hz: float, min_speed_m_s: float, ground_bin_m_s: float) -> np.ndarray | None:
    dt = 1.0 / leg.rate_hz
    velocities = np.stack([
        np.gradient(lowpass(leg.pelvis_fwd + p, leg.rate_hz, cutoff_hz), dt) for p in foot_points(leg)
    ])
    ground = ground_velocity(velocities, ground_bin_m_s)
    walking = float(np.median(np.gradient(lowpass(leg.pelvis_fwd, leg.rate_hz, cutoff_hz), dt))) - ground
    if abs(walking) < min_speed_m_s:
        return None
    return np.abs(velocities - ground).min(axis=0) / abs(walking)


@dataclass(frozen=True)
class FootVelocityEvents:
    """Heel strike when the first of heel and toe comes to rest on the ground, toe-off when the last leaves.

    The foot-velocity family of O'Connor et al. (2007) with the velocity
    thresholds of Ghoussayni et al. (2004) scaled to the walking speed as in
    Bruening & Ridge (2014): O'Connor's foot-centre *vertical* velocity needs
    the foot height in the laboratory, which :class:`LegKinematics` does not
    carry (only height relative to the pelvis, whose own vertical motion of
    about 0.1-0.2 m/s would dominate), so the *forward* velocity is used:

    1. forward laboratory position of each point ``p`` (heel/Foot origin, toe)
       ``pelvis_fwd + p_rel``, low-pass filtered (zero-phase Butterworth,
       ``cutoff_hz``), differentiated (central differences);
    2. ground velocity ``v_g`` = the most frequent velocity of the points
       (:func:`ground_velocity`: a foot at rest holds the ground's velocity, 0
       overground, minus the belt speed on a treadmill, while a swinging foot
       sweeps through a wide range); walking speed ``v_w`` = median pelvis
       velocity minus ``v_g``;
    3. a point is at rest when ``|v - v_g| < strike_fraction * v_w`` and moving
       when ``|v - v_g| > off_fraction * v_w``; the foot is in contact from the
       first frame either point is at rest (toe-first contact included) until
       both are moving (hysteresis between the two thresholds);
    4. contacts and swings shorter than ``min_phase_s`` are removed; heel strike
       = first frame of a contact, toe-off = first frame after it.

    Parameters
    ----------
    cutoff_hz : float, default=10.0
        Low-pass cut-off applied to the positions before differentiation.
    strike_fraction : float, default=0.5
        Speed relative to the ground, as a fraction of the walking speed, below
        which a point is at rest.  Bruening & Ridge use 0.78 for the heel's
        sagittal speed; 0.5 and 0.8 were chosen among 7 pairs on the first half
        of the real treadmill trial only (docs/validation.md, "Event detection").
    off_fraction : float, default=0.8
        Speed relative to the ground above which a point is moving (Bruening &
        Ridge: 0.66 for the toe).
    min_phase_s : float, default=0.15
        Shortest stance or swing kept.
    min_speed_m_s : float, default=0.1
        Walking speeds below this give no events (standing).
    ground_bin_m_s : float, default=0.05
        Histogram bin width of the ground-velocity estimate.
    """

    cutoff_hz: float = 10.0
    strike_fraction: float = 0.5
    off_fraction: float = 0.8
    min_phase_s: float = 0.15
    min_speed_m_s: float = 0.1
    ground_bin_m_s: float = 0.05
    name = "velocity"

    def available(self, leg: LegKinematics) -> bool:
        return has_lab_positions(leg)

    def contact(self, leg: LegKinematics) -> np.ndarray:
        """Boolean foot contact per frame (step 3 and 4 above)."""
        speed = foot_speed(leg, cutoff_hz=self.cutoff_hz, min_speed_m_s=self.min_speed_m_s,
                           ground_bin_m_s=self.ground_bin_m_s)
        if speed is None:
            return np.zeros(leg.n_frames, dtype=bool)
        contact = hysteresis(speed < self.strike_fraction, speed > self.off_fraction)
        return debounce(contact, max(int(round(self.min_phase_s * leg.rate_hz)), 1))

    def detect(self, leg: LegKinematics) -> GaitEvents:
        hs, to = runs(self.contact(leg))
        return GaitEvents(hs[hs > 0], to[to < leg.n_frames], self.name)
