"""Angle-only detector: the shank's angular velocity from hip and knee flexion.

References
----------
Aminian K, Najafi B, Bula C, Leyvraz PF, Robert P (2002). Spatio-temporal
parameters of gait measured by an ambulatory system using miniature gyroscopes.
Journal of Biomechanics 35(5):689-699.
Desailly E et al. (2009), Gait & Posture 29(1):76-80 (events from kinematics
without force plates in children with cerebral palsy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.events._base import GaitEvents, lowpass
from gaitcli.kinematics import LegKinematics


@dataclass(frozen=True)
class ShankEvents:
    """Events from the shank's sagittal angular velocity, computed from joint angles only.

    The shank's inclination relative to the pelvis is ``hip flexion - knee
    flexion`` (positive = foot forward); it is low-pass filtered (zero-phase
    Butterworth, ``cutoff_hz``) and differentiated to ``omega``.  As in the
    shank-gyroscope rules of Aminian et al. (2002): the large positive peaks
    of ``omega`` are mid-swing; toe-off = the last local minimum of ``omega``
    before a mid-swing peak; heel strike = the first frame after the peak at
    which ``omega`` falls to zero (the shank's most forward inclination; the
    impact minimum a gyroscope sees is not in joint angles).  Needs no
    segment positions, so it serves angle-only exports; its bias against force
    plates is larger than the position detectors' and should be calibrated.

    Parameters
    ----------
    cutoff_hz : float, default=6.0
    min_stride_s : float, default=0.5
        Minimum time between two mid-swing peaks.
    peak_fraction : float, default=0.3
        Mid-swing peaks must be at least this fraction of the range of ``omega``
        prominent.
    """

    cutoff_hz: float = 6.0
    min_stride_s: float = 0.5
    peak_fraction: float = 0.3
    name = "shank"

    def available(self, leg: LegKinematics) -> bool:
        return leg.n_frames > 3 * self.min_stride_s * leg.rate_hz

    def angular_velocity(self, leg: LegKinematics) -> np.ndarray:
        """Shank angular velocity relative to the pelvis, rad/s (positive = swinging forward)."""
        phi = lowpass(np.deg2rad(leg.hip_flex_deg - leg.knee_flex_deg), leg.rate_hz, self.cutoff_hz)
        return np.gradient(phi, 1.0 / leg.rate_hz)

    def detect(self, leg: LegKinematics) -> GaitEvents:
        from scipy.signal import find_peaks  # lazy: gait ingest does not need scipy.signal

        omega = self.angular_velocity(leg)
        distance = max(int(self.min_stride_s * leg.rate_hz), 1)
        swing, _ = find_peaks(omega, distance=distance, prominence=(self.peak_fraction * np.ptp(omega)) or None)
        minima, _ = find_peaks(-omega)
        falls = np.flatnonzero((omega[:-1] > 0) & (omega[1:] <= 0)) + 1
        # heel strike: first zero crossing after the peak, before the next peak
        nxt = np.searchsorted(falls, swing, side="right")
        limit = np.r_[swing[1:], leg.n_frames]
        ok = nxt < falls.size
        hs = falls[nxt[ok]]
        hs = hs[hs < limit[ok]]
        # toe-off: last local minimum before the peak, after the previous peak
        prev = np.searchsorted(minima, swing, side="left") - 1
        start = np.r_[-1, swing[:-1]]
        ok = prev >= 0
        to = minima[prev[ok]]
        to = to[to > start[ok]]
        return GaitEvents(np.unique(hs), np.unique(to), self.name)
