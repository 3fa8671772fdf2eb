"""Joint angles to the paper's planar two-link state, its derivative and the walking direction.

Convention (paper Fig. 3, used everywhere in gaitcli)
-----------------------------------------------------
The leg is a planar two-link chain hanging from the hip in the sagittal plane:

* ``q1 = hip_flexion - 90 deg``: thigh angle from the forward horizontal
  (-90 deg = thigh vertical);
* ``q2 = -knee_flexion``: shank angle relative to the thigh;
* state ``x = (q1, q2)`` in radians, action ``u = dx/dt`` in rad/s;
* foot relative to the hip: ``r1 = L1 cos q1 + L2 cos(q1 + q2)`` (forward) and
  ``r2 = L1 sin q1 + L2 sin(q1 + q2)`` (up, negative below the hip).

So the paper's comfort posture ``x* = (-90, -25) deg`` is hip 0 deg, knee 25 deg
flexion.  Hip and knee flexion are positive as in MVNX ``jointAngle`` (ZXY
decomposition, third component) and Plug-in Gait ``*HipAngles``/``*KneeAngles``
(X component).  Degrees appear only at the edges (tables, plots).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gaitcli.errors import GaitDataError
from gaitcli.recording import CONTACT_LABELS, SIDES, ForcePlate, Recording
from gaitcli.settings import SG_ORDER, SG_WINDOW_S, check, ranged

#: MVNX joint labels of the hip and knee per side.
JOINTS = {"left": ("jLeftHip", "jLeftKnee"), "right": ("jRightHip", "jRightKnee")}
#: MVNX segment labels per side: thigh, shank, foot, toe.
SEGMENTS = {
    "left": ("LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe"),
    "right": ("RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe"),
}
FLEXION = 2  # index of flexion/extension in an MVNX jointAngle triple

#: Plausible flexion ranges in degrees; values outside suggest radians or a broken export.
HIP_RANGE_DEG = (-60.0, 130.0)
KNEE_RANGE_DEG = (-30.0, 160.0)
#: The shortest walking cycle, seconds (:class:`gaitcli.cycles.CycleBounds` default).  A recording shorter
#: than this holds no cycle, and too little of one to tell degrees from radians by the angles' span.
SHORTEST_CYCLE_S = 0.6


@dataclass(frozen=True)
class DerivativeFilter:
    """Savitzky-Golay derivative used for ``u = dq/dt``.

    Parameters
    ----------
    window_s : float, default=0.075
        Window length in seconds (rounded to an odd number of frames, at least
        ``order + 2``); 9 frames at 120 Hz.  More than 0, at most 1 s.
    order : int, default=3
        Polynomial order, 1 to 6.
    """

    window_s: float = ranged(0.075, SG_WINDOW_S)
    order: int = ranged(3, SG_ORDER)

    def __post_init__(self):
        check(self)

    def window_frames(self, rate_hz: float) -> int:
        """The odd window length in frames for a sampling rate."""
        n = max(int(round(self.window_s * rate_hz)), self.order + 2)
        return n + 1 - n % 2

    def derivative(self, q: np.ndarray, rate_hz: float) -> np.ndarray:
        """``dq/dt`` along axis 0 (per second), edges by polynomial fit (:func:`savgol`)."""
        n = self.window_frames(rate_hz)
        if q.shape[0] < n:
            return np.gradient(q, 1.0 / rate_hz, axis=0)
        return savgol(q, n, self.order, deriv=1, rate_hz=rate_hz)


def savgol_weights(window: int, order: int, deriv: int = 0, positions=None) -> np.ndarray:
    """Savitzky-Golay weights at positions of one window, shape (len(positions), window).

    Row ``k`` dotted with ``window`` consecutive samples is the ``deriv``-th
    derivative (per sample) at sample ``positions[k]`` of the least-squares
    polynomial of degree ``order`` through them: with the Vandermonde matrix
    ``V[j, m] = t_j ** m`` of the centred positions ``t = -h .. h`` and
    ``P[k, m] = d^deriv/dt^deriv t ** m`` at ``t_k``, the weights are
    ``P @ pinv(V)`` (the fitted coefficients are ``pinv(V) @ y``).  The middle
    position (the default) gives the classical convolution filter; the others
    are the edge fits of :func:`savgol`.

    Parameters
    ----------
    window : int
        Odd window length, more than ``order``.
    order : int
        Polynomial degree, at least 0.
    deriv : int, default=0
        Derivative order (0 smooths; above ``order`` the weights are 0).
    positions : sequence of int, optional
        Positions in the window, 0 to ``window - 1``; default the middle one.
    """
    derived, pinv = _savgol_operators(window, order, deriv)
    rows = [window // 2] if positions is None else list(positions)
    return derived[rows] @ pinv


@lru_cache(maxsize=64)
def _savgol_operators(window: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray]:
    """``(P, pinv(V))`` of :func:`savgol_weights`, shapes (window, order + 1) and (order + 1, window).

    Computed on ``s = t / h`` in [-1, 1] (well conditioned) with
    ``pinv(V) = R^-1 Q^T`` from a QR factorisation; ``d/dt = d/ds / h``.
    Cached (a live session differentiates its history window five times a
    second); the arrays are read-only.
    """
    if window % 2 != 1 or not 0 <= order < window or deriv < 0:
        raise ValueError(f"Savitzky-Golay window {window}, order {order}, deriv {deriv}; "
                         "expected an odd window > order >= 0 and deriv >= 0")
    h = max(window // 2, 1)
    s = np.arange(-(window // 2), window // 2 + 1, dtype=float)[:, None] / h
    powers = np.arange(order + 1)
    # d^deriv/ds^deriv s^m = m! / (m - deriv)! s^(m - deriv), zero for m < deriv
    falling = np.array([np.prod(np.arange(m - deriv + 1, m + 1, dtype=float)) for m in powers])
    derived = np.where(powers >= deriv, falling * s ** np.maximum(powers - deriv, 0), 0.0) / float(h) ** deriv
    q, r = np.linalg.qr(s**powers)  # V = QR, full column rank
    pinv = np.linalg.solve(r, q.T)
    derived.setflags(write=False)
    pinv.setflags(write=False)
    return derived, pinv


def savgol(q: np.ndarray, window: int, order: int, *, deriv: int = 0, rate_hz: float = 1.0) -> np.ndarray:
    """Savitzky-Golay filter (or derivative) of ``q`` along axis 0, in units per second.

    Every sample at least ``window // 2`` from both ends gets the
    least-squares polynomial through the window centred on it; the first and
    last ``window // 2`` samples get the polynomial through the first or last
    ``window`` samples evaluated at their own position (no padding: scipy's
    ``savgol_filter(..., mode="interp")``).  The derivative is scaled by
    ``rate_hz ** deriv``.  Memory: the output plus O(window * order).

    Parameters
    ----------
    q : ndarray (n,) or (n, k)
        Samples; ``n >= window``.
    window, order, deriv : int
        See :func:`savgol_weights`.
    rate_hz : float, default=1.0
        Sampling rate (the derivative is per second).
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    if n < window:
        raise ValueError(f"{n} samples, expected at least the window of {window}")
    derived, pinv = _savgol_operators(window, order, deriv)
    scale = float(rate_hz) ** deriv
    h = window // 2
    x = q.reshape(n, -1)
    out = np.empty_like(x)
    # Interior: the middle row is symmetric (even deriv) or antisymmetric (odd), so it is applied to
    # the pairs q[i + j] +- q[i - j]; for a smooth signal the difference of two close samples is exact,
    # so the derivative carries the rounding of its own size, not of the angles' (a plain dot product
    # rounds at eps * |q| before the cancellation: up to 4e-14 rad/s at 120 Hz, against a few ulp of u).
    middle = savgol_weights(window, order, deriv)[0]
    sign = -1.0 if deriv % 2 else 1.0
    pair = (middle[h + 1:] + sign * middle[h - 1::-1]) / 2  # weight of q[i + j], j = 1..h
    acc = x[h:n - h] * middle[h] if sign > 0 else np.zeros((n - 2 * h, x.shape[1]))
    for j in range(h, 0, -1):
        acc += pair[j - 1] * (x[h + j:n - h + j] + sign * x[h - j:n - h - j])
    out[h:n - h] = acc * scale
    # Edges: the polynomial through the first (last) window, fitted to the samples minus the window's
    # middle one for the same reason (each position's weights sum to 1 when smoothing, 0 otherwise).
    total = 1.0 if deriv == 0 else 0.0
    for rows, at, block in ((slice(0, h), derived[:h], x[:window]), (slice(n - h, n), derived[h + 1:], x[n - window:])):
        ref = block[h]
        out[rows] = (at @ (pinv @ (block - ref)) + total * ref) * scale
    return out.reshape(q.shape)


@dataclass(frozen=True)
class LegKinematics:
    """One leg of one recording in the two-link representation.

    Attributes
    ----------
    path, side : str
    rate_hz : float
    frame_index : ndarray of int (n,)
    time_s : ndarray (n,)
    hip_flex_deg, knee_flex_deg : ndarray (n,)
        Flexion angles as in the file (positive = flexion).
    x : ndarray (n, 2)
        Two-link state (q1, q2) in radians.
    u : ndarray (n, 2)
        Action dx/dt in rad/s (Savitzky-Golay derivative).
    foot_rel, toe_rel : ndarray (n, 2) or None
        Foot (ankle) and toe position relative to the pelvis, projected on the
        walking direction (forward) and vertical (up), in metres.
    pelvis_fwd : ndarray (n,) or None
        Pelvis position along the walking direction (metres; zero-based).
    heel_contact, toe_contact : ndarray of bool (n,) or None
        Foot contacts when the file has them.
    link_lengths_m : tuple of float or None
        Thigh and shank lengths from the segment point offsets, when known.
    recorded_events : dict or None
        The recording's events by source (:attr:`Recording.events`, both sides).
    forceplates : tuple of ForcePlate
        The recording's force plates (time-based, not trimmed).
    feet : dict or None
        ``{side: (heel, toe)}`` horizontal marker positions (n, 2) of both feet
        on this leg's rows (:func:`foot_lines`), for assigning force plates;
        None without foot markers.
    notes : tuple of str
        What was done to the leg (frames trimmed at the ends).
    """

    path: str
    side: str
    rate_hz: float
    frame_index: np.ndarray
    time_s: np.ndarray
    hip_flex_deg: np.ndarray
    knee_flex_deg: np.ndarray
    x: np.ndarray
    u: np.ndarray
    foot_rel: np.ndarray | None = None
    toe_rel: np.ndarray | None = None
    pelvis_fwd: np.ndarray | None = None
    heel_contact: np.ndarray | None = None
    toe_contact: np.ndarray | None = None
    link_lengths_m: tuple[float, float] | None = None
    recorded_events: dict[str, dict[tuple[str, str], np.ndarray]] | None = None
    forceplates: tuple[ForcePlate, ...] = ()
    feet: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    notes: tuple[str, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.x.shape[0])


def two_link_state(hip_flex_deg: np.ndarray, knee_flex_deg: np.ndarray) -> np.ndarray:
    """Flexion angles (degrees) to the two-link state ``x = (q1, q2)`` in radians."""
    return np.deg2rad(np.column_stack([hip_flex_deg - 90.0, -knee_flex_deg]))


def flexion_from_state(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`two_link_state`: (hip, knee) flexion in degrees."""
    deg = np.rad2deg(x)
    return deg[..., 0] + 90.0, -deg[..., 1]


def foot_position(x: np.ndarray, lengths: tuple[float, float]) -> np.ndarray:
    """Foot relative to the hip, ``r = (r1, r2)`` (paper Sec. 2.2), shape (n, 2)."""
    L1, L2 = lengths
    q1, q12 = x[..., 0], x[..., 0] + x[..., 1]
    return np.stack([L1 * np.cos(q1) + L2 * np.cos(q12), L1 * np.sin(q1) + L2 * np.sin(q12)], axis=-1)


def heading_from_quaternion(q: np.ndarray) -> np.ndarray:
    """Unit forward vectors (n, 2) in the horizontal plane from segment quaternions (w, x, y, z).

    The segment X axis is forward (Xsens convention); its horizontal projection
    is returned, so the walking direction is found on a treadmill too, where the
    pelvis barely moves.
    """
    w, x, y, z = (q[:, i] for i in range(4))
    fx = 1.0 - 2.0 * (y * y + z * z)
    fy = 2.0 * (x * y + w * z)
    norm = np.hypot(fx, fy)
    norm[norm == 0] = 1.0
    return np.column_stack([fx / norm, fy / norm])


def walking_direction(rec: Recording) -> np.ndarray | None:
    """One horizontal unit vector: the mean pelvis heading, or None without orientation."""
    ori = rec.orientations.get("Pelvis")
    if ori is None or ori.shape[0] == 0:
        return None
    h = heading_from_quaternion(ori).mean(axis=0)
    n = np.hypot(*h)
    return h / n if n > 1e-9 else None


def foot_lines(positions: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{side: (heel, toe)}`` horizontal positions (n, 2) of the feet whose foot and toe positions are known."""
    out = {}
    for side in SIDES:
        _, _, foot, toe = SEGMENTS[side]
        if foot in positions and toe in positions:
            out[side] = (positions[foot][:, :2], positions[toe][:, :2])
    return out


def _link_lengths(rec: Recording, side: str) -> tuple[float, float] | None:
    cap = side.capitalize()
    pts = rec.meta.points
    try:
        knee = pts[f"{cap}UpperLeg"][f"j{cap}Knee"]
        ankle = pts[f"{cap}LowerLeg"][f"j{cap}Ankle"]
    except KeyError:
        return None
    L1, L2 = float(np.linalg.norm(knee)), float(np.linalg.norm(ankle))
    return (L1, L2) if L1 > 0 and L2 > 0 else None


def leg_kinematics(
    rec: Recording, side: str, *, derivative: DerivativeFilter = DerivativeFilter()
) -> LegKinematics:
    """Turn a :class:`Recording` into the two-link kinematics of one leg.

    Parameters
    ----------
    rec : Recording
    side : {"left", "right"}
    derivative : DerivativeFilter, optional
        How ``u = dx/dt`` is computed.

    Raises
    ------
    GaitDataError
        The hip or knee joint is missing, the legs are frozen (an ``UpperBody``
        configuration, all leg angles exactly 0), values are NaN/inf inside the
        recording or outside a plausible range in degrees (radians by mistake),
        or the frame rate is not positive.

    Notes
    -----
    Frames without a finite hip and knee flexion at the start and the end
    (model outputs are often missing at the first and last frames of a C3D
    trial) are trimmed: every array of the leg covers the span from the first
    to the last complete frame, and ``notes`` says how many frames went.
    Errors name the angles as the file does (``LHipAngles`` for C3D,
    ``jointAngle jLeftHip`` for MVNX).
    """
    hip_j, knee_j = JOINTS[side]
    if rec.joint_angles is None:
        raise GaitDataError("no joint angles in this recording, expected jointAngle", file=rec.path)
    missing = [j for j in (hip_j, knee_j) if j not in rec.meta.joints]
    if missing:
        raise GaitDataError(
            f"no joint {missing[0]!r} in the joint list; expected the hip and knee joints",
            file=rec.path,
            where="joints",
        )
    if rec.n_frames < 2:
        raise GaitDataError(
            f"{rec.n_frames} data frame(s); expected a recording of walking (at least 2 frames for dq/dt)",
            file=rec.path,
            where="frames",
        )
    hip = rec.joint_angle(hip_j)[:, FLEXION]
    knee = rec.joint_angle(knee_j)[:, FLEXION]
    span, notes = _usable_span(rec, hip, knee, side)
    hip, knee = hip[span], knee[span]
    frame_index, time_s = rec.frame_index[span], rec.time_s[span]
    _check_legs(rec, hip, knee, side, frame_index)
    x = two_link_state(hip, knee)
    rate = rec.meta.frame_rate_hz
    u = derivative.derivative(x, rate)
    positions = {name: p[span] for name, p in rec.positions.items()}
    foot_rel = toe_rel = pelvis_fwd = None
    direction = walking_direction(rec)
    thigh, _, foot, toe = SEGMENTS[side]
    if direction is not None and all(s in positions for s in ("Pelvis", foot)):
        pelvis = positions["Pelvis"]

        def project(p: np.ndarray) -> np.ndarray:
            rel = p - pelvis
            return np.column_stack([rel[:, :2] @ direction, rel[:, 2]])

        foot_rel = project(positions[foot])
        if toe in positions:
            toe_rel = project(positions[toe])
        pelvis_fwd = pelvis[:, :2] @ direction
        pelvis_fwd = pelvis_fwd - pelvis_fwd[0]
    heel = toe_c = None
    if rec.contacts is not None:
        heel = rec.contacts.get(CONTACT_LABELS[(side, "heel")])
        toe_c = rec.contacts.get(CONTACT_LABELS[(side, "toe")])
        heel = heel[span] if heel is not None else None
        toe_c = toe_c[span] if toe_c is not None else None
    return LegKinematics(
        path=rec.path,
        side=side,
        rate_hz=rate,
        frame_index=frame_index,
        time_s=time_s,
        hip_flex_deg=hip,
        knee_flex_deg=knee,
        x=x,
        u=u,
        foot_rel=foot_rel,
        toe_rel=toe_rel,
        pelvis_fwd=pelvis_fwd,
        heel_contact=heel,
        toe_contact=toe_c,
        link_lengths_m=_link_lengths(rec, side),
        recorded_events=rec.events,
        forceplates=rec.forceplates,
        feet=foot_lines(positions) or None,
        notes=notes,
    )


def _usable_span(rec: Recording, hip: np.ndarray, knee: np.ndarray, side: str) -> tuple[slice, tuple[str, ...]]:
    """Rows from the first to the last frame where both flexion angles are finite, and a note when trimmed."""
    finite = np.isfinite(hip) & np.isfinite(knee)
    names = " and ".join(rec.meta.joint_name(j) for j in JOINTS[side])
    if not finite.any():
        raise GaitDataError(
            f"no frame with finite {names}; expected flexion angles in degrees",
            file=rec.path,
            where=f"frames {rec.frame_index[0]}-{rec.frame_index[-1]}" if rec.n_frames else "frames",
        )
    first = int(np.argmax(finite))
    stop = int(finite.size - np.argmax(finite[::-1]))
    notes = ()
    if first or stop < finite.size:
        notes = (
            f"{side}: {first} leading and {finite.size - stop} trailing frames without {names} trimmed; "
            f"frames {rec.frame_index[first]}-{rec.frame_index[stop - 1]} analysed",
        )
    if stop - first < 2:
        raise GaitDataError(
            f"{stop - first} frame with finite {names}; expected a recording of walking (at least 2 frames)",
            file=rec.path,
            where=f"frame {rec.frame_index[first]}",
        )
    return slice(first, stop), notes


def _check_legs(rec: Recording, hip: np.ndarray, knee: np.ndarray, side: str, frame_index: np.ndarray) -> None:
    hip_j, knee_j = JOINTS[side]
    for label, values in ((hip_j, hip), (knee_j, knee)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise GaitDataError(
                f"flexion is {values[bad[0]]} inside the recording (gaps at the start and end are trimmed), "
                "expected a finite angle in degrees",
                file=rec.path,
                where=f"frame {frame_index[bad[0]]}: {rec.meta.joint_name(label)}",
            )
    if not np.any(hip) and not np.any(knee):
        config = rec.meta.configuration or "unknown"
        raise GaitDataError(
            f"every {side} hip and knee angle is exactly 0 (configuration {config!r}): the legs "
            "were not tracked; expected a full-body or lower-body recording",
            file=rec.path,
            where=f"{rec.meta.joint_name(hip_j)}/{rec.meta.joint_name(knee_j).split()[-1]}",
        )
    for label, values, (lo, hi) in ((hip_j, hip, HIP_RANGE_DEG), (knee_j, knee, KNEE_RANGE_DEG)):
        if np.max(np.abs(values)) <= np.pi and np.ptp(values) > 0.2:
            if values.size < SHORTEST_CYCLE_S * rec.meta.frame_rate_hz:
                raise GaitDataError(
                    f"{values.size} data frames ({values.size / rec.meta.frame_rate_hz:.3g} s): too few frames to "
                    f"tell degrees from radians or to hold a gait cycle; expected at least {SHORTEST_CYCLE_S:g} s "
                    "of walking", file=rec.path, where=rec.meta.joint_name(label))
            raise GaitDataError(
                f"flexion spans only {np.min(values):.3g}..{np.max(values):.3g}; the angles look "
                "like radians, expected degrees",
                file=rec.path,
                where=rec.meta.joint_name(label),
            )
        out = np.flatnonzero((values < lo) | (values > hi))
        if out.size:
            raise GaitDataError(
                f"flexion {values[out[0]]:.1f} deg is outside the plausible range {lo:g}..{hi:g} deg",
                file=rec.path,
                where=f"frame {frame_index[out[0]]}: {rec.meta.joint_name(label)}",
            )
