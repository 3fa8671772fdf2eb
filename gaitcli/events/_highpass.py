"""High-pass detector: extrema of the high-pass filtered forward heel and toe positions.

References
----------
Desailly E, Daniel Y, Sardain P, Lacouture P (2009). Foot contact event
detection using kinematic data in cerebral palsy children and normal adults
gait. Gait & Posture 29(1):76-80.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcli.events._base import GaitEvents, lowpass
from gaitcli.events._signals import first_of, foot_points, has_lab_positions
from gaitcli.kinematics import LegKinematics


def stride_frequency(signal: np.ndarray, rate_hz: float, band_hz: tuple[float, float] = (0.3, 2.5)) -> float | None:
    """Frequency (Hz) of the largest spectral peak of ``signal`` within ``band_hz``; None when the band is empty."""
    centred = signal - signal.mean()
    power = np.abs(np.fft.rfft(centred * np.hanning(centred.size))) ** 2
    freq = np.fft.rfftfreq(centred.size, 1.0 / rate_hz)
    band = (freq >= band_hz[0]) & (freq <= band_hz[1])
    if not band.any() or not power[band].any():
        return None
    return float(freq[band][np.argmax(power[band])])


def highpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth high-pass along axis 0."""
    from scipy.signal import butter, sosfiltfilt  # lazy: gait ingest does not need scipy.signal

    sos = butter(order, cutoff_hz, btype="highpass", fs=rate_hz, output="sos")
    return sosfiltfilt(sos, signal, axis=0)


@dataclass(frozen=True)
class HighPassEvents:
    """Desailly et al. (2009) high-pass algorithm on forward laboratory positions.

    The forward positions of the heel (Foot origin in MVNX) and toe along the
    walking direction in the laboratory, ``pelvis_fwd + p_rel``, are low-pass
    filtered (``lowpass_hz``) and high-pass filtered (4th-order zero-phase
    Butterworth) at ``cutoff_strides`` times the stride frequency, found as the
    spectral peak of the heel's position relative to the pelvis (Desailly et
    al. derive the cut-off from the gait frequency).  The high-pass removes the
    progression, so no pelvis reference enters the extrema, unlike Zeni's
    method.  Heel strike = the earlier of the heel and toe maxima of one contact
    (a toe-first contact gives the toe's), toe-off = toe minimum.

    Parameters
    ----------
    lowpass_hz : float, default=6.0
    cutoff_strides : float, default=0.5
        High-pass cut-off as a multiple of the stride frequency.
    min_stride_s : float, default=0.5
        Minimum time between two events of the same kind.
    contact_window_s : float, default=0.15
        Heel and toe maxima closer than this belong to one contact.
    """

    lowpass_hz: float = 6.0
    cutoff_strides: float = 0.5
    min_stride_s: float = 0.5
    contact_window_s: float = 0.15
    name = "highpass"

    def available(self, leg: LegKinematics) -> bool:
        return has_lab_positions(leg) and leg.n_frames > 3 * self.min_stride_s * leg.rate_hz

    def detect(self, leg: LegKinematics) -> GaitEvents:
        from scipy.signal import find_peaks  # lazy: gait ingest does not need scipy.signal

        rate = leg.rate_hz
        stride_hz = stride_frequency(leg.foot_rel[:, 0], rate)
        points = foot_points(leg)
        if stride_hz is None:
            return GaitEvents(np.zeros(0, int), np.zeros(0, int), self.name)
        filtered = [
            highpass(lowpass(leg.pelvis_fwd + p, rate, self.lowpass_hz), rate, self.cutoff_strides * stride_hz)
            for p in points
        ]
        distance = max(int(self.min_stride_s * rate), 1)

        def extrema(s: np.ndarray) -> np.ndarray:
            return find_peaks(s, distance=distance, prominence=(0.25 * np.ptp(s)) or None)[0]

        hs = first_of([extrema(s) for s in filtered], max(int(round(self.contact_window_s * rate)), 1))
        to = extrema(-filtered[-1])
        return GaitEvents(hs, to, self.name)
