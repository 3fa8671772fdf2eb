"""Kinematic detectors: events from foot positions or joint angles.

References
----------
Zeni JA, Richards JG, Higginson JS (2008). Two simple methods for determining
gait events during treadmill and overground walking using kinematic data.
Gait & Posture 27(4):710-714.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.events._base import DEFAULT_LINKS_M, GaitEvents, lowpass
from gaitcli.kinematics import LegKinematics, foot_position


@dataclass(frozen=True)
class ZeniEvents:
    """Zeni et al. (2008) coordinate method on foot/toe positions relative to the pelvis.

    Parameters
    ----------
    cutoff_hz : float, default=6.0
        Low-pass cut-off applied to the forward foot and toe positions.
    min_stride_s : float, default=0.5
        Minimum time between two heel strikes of the same foot.
    """

    cutoff_hz: float = 6.0
    min_stride_s: float = 0.5
    name = "zeni"

    def available(self, leg: LegKinematics) -> bool:
        return leg.foot_rel is not None and bool(np.isfinite(leg.foot_rel[:, 0]).all())

    def forward_signals(self, leg: LegKinematics) -> tuple[np.ndarray, np.ndarray]:
        foot = leg.foot_rel[:, 0]
        toe = leg.toe_rel[:, 0] if leg.toe_rel is not None else foot
        return foot, toe

    def detect(self, leg: LegKinematics) -> GaitEvents:
        from scipy.signal import find_peaks  # lazy: gait ingest does not need scipy.signal

        foot, toe = self.forward_signals(leg)
        foot = lowpass(foot, leg.rate_hz, self.cutoff_hz)
        toe = lowpass(toe, leg.rate_hz, self.cutoff_hz)
        distance = max(int(self.min_stride_s * leg.rate_hz), 1)
        prominence = 0.25 * np.ptp(foot) if foot.size else 0.0
        hs, _ = find_peaks(foot, distance=distance, prominence=prominence or None)
        to, _ = find_peaks(-toe, distance=distance, prominence=(0.25 * np.ptp(toe)) or None)
        return GaitEvents(hs, to, self.name)


@dataclass(frozen=True)
class HeightEvents(ZeniEvents):
    """Zeni's rule on the two-link foot position computed from the joint angles.

    Used when a recording has no segment positions; needs no walking direction.
    """

    name = "height"

    def available(self, leg: LegKinematics) -> bool:
        return True

    def forward_signals(self, leg: LegKinematics) -> tuple[np.ndarray, np.ndarray]:
        r = foot_position(leg.x, leg.link_lengths_m or DEFAULT_LINKS_M)
        return r[:, 0], r[:, 0]
