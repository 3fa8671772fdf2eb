"""What every event detector shares: the :class:`GaitEvents` result and signal helpers.

Event positions are row indices into the leg's arrays (not file frame numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: Link lengths assumed when a file gives none (only their ratio matters here).
DEFAULT_LINKS_M = (0.45, 0.45)


@dataclass(frozen=True)
class GaitEvents:
    """Heel strikes and toe-offs of one leg.

    Attributes
    ----------
    heel_strikes, toe_offs : ndarray of int
        Sorted row indices.
    method : str
        Detector that produced them (``file``, ``forceplate``, ``contacts``,
        ``velocity``, ...), or the sources joined by ``+`` when events of
        several detectors were merged (``file+velocity``).
    offset_frames : int
        Constant offset that was added to every event.
    heel_strike_sources : tuple of str
        With merged events: the detector of each heel strike (empty otherwise).
    """

    heel_strikes: np.ndarray
    toe_offs: np.ndarray
    method: str
    offset_frames: int = 0
    heel_strike_sources: tuple[str, ...] = ()

    def cycle_source(self, start: int, end: int) -> str:
        """The detector(s) of the heel strikes at rows ``start`` and ``end``: ``file``, or ``file+velocity``."""
        if not self.heel_strike_sources:
            return self.method
        found = []
        for row in (start, end):
            hit = np.flatnonzero(self.heel_strikes == row)
            if hit.size and self.heel_strike_sources[hit[0]] not in found:
                found.append(self.heel_strike_sources[hit[0]])
        order = self.method.split("+")
        return "+".join(sorted(found, key=lambda m: order.index(m) if m in order else len(order)))


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of the runs of True in a boolean array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def debounce(mask: np.ndarray, min_frames: int) -> np.ndarray:
    """Remove runs of True, then runs of False, shorter than ``min_frames``."""
    out = mask.astype(bool).copy()
    for value in (True, False):
        starts, ends = runs(out == value)
        for s, e in zip(starts, ends):
            if e - s < min_frames and s > 0 and e < out.size:
                out[s:e] = not value
    return out


def lowpass(signal: np.ndarray, rate_hz: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (unchanged if too short)."""
    if cutoff_hz <= 0 or cutoff_hz >= rate_hz / 2 or signal.shape[0] < 20:
        return signal
    from scipy.signal import sosfiltfilt  # lazy: gait ingest does not need scipy.signal

    return sosfiltfilt(_butter_sos(order, float(cutoff_hz), float(rate_hz)), signal, axis=0)


@lru_cache(maxsize=64)
def _butter_sos(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """The Butterworth design of :func:`lowpass`, made once per (order, cut-off, rate): the same
    filter is applied to every leg, file and live window.  Only :func:`lowpass` reads it (scipy's
    filter needs a writable array, so it is not frozen)."""
    from scipy.signal import butter

    return butter(order, cutoff_hz, fs=rate_hz, output="sos")


def shift(index: np.ndarray, offset: int, n: int) -> np.ndarray:
    moved = index + offset
    return moved[(moved >= 0) & (moved < n)]
