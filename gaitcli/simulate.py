"""Simulated walkers: the generative model of Lin, Howard & Vijayakumar (2014).

Each leg is the planar two-link system of Sec. 2.2 / Fig. 3 with state
``x = (q1, q2)`` in radians (``q1 = hip_flexion - 90 deg``, thigh angle from the
forward horizontal; ``q2 = -knee_flexion``) and action ``u = dx/dt`` (rad/s).  Per
phase ``k`` (1..3) the action is Eq. (2)::

    u = A_k^+ b_k + N_k pi(x),      N_k = I - A_k^+ A_k,

which satisfies the constraint of Eq. (1), ``A_k u = b_k``.  The task-space policy is
the point attractor of Sec. 3.2.4, ``b_k = omega_k (rho*_k - A_k x)`` with
``rho*_k = A_k x*_k`` for the joint constraints of Table II (``x*_k`` the task-space
target of the phase), or ``b_k = omega_k (n_k . r(x*_k) - n_k . r(x))`` with
``A_k = n_k J(x)`` for end-effector constraints (Sec. 3.2.2, case 3 of Sec. 4.5.1).
Phases end by the conditions of Table II:

=====  ================  ==================  ===========================
phase  A_k               x*_k (deg)          ends at the first frame with
=====  ================  ==================  ===========================
1      [-0.6, 0.8]       (-130, -10)         r1 < -0.8 r1^0
2      [-0.4, 0.9]       (-60, -120)         x2 < x2^min
3      [0.1, 0.99]       (-40, -5) [*]       r2 < r2^0 (next heel strike)
=====  ================  ==================  ===========================

where ``r1^0`` is the foot's forward position at the cycle's heel strike (the
step size), ``r2^0`` the foot's initial height (Sec. 3.3.3: the height at the
start of the leg's walk, i.e. the ground; taking each cycle's own heel-strike
height instead lowers the ground by up to one frame's descent per cycle, a
ratchet), and ``x2^min`` a per-cycle maximum knee flexion.  [*] Table II has
(-40, 0): the knee then hyperextends by 3-4 deg at every heel strike; with -5
it is 0-3 deg flexed, as in normal gait.  Per-cycle variation (Sec. 4.5.1): the
targets ``x*_k``, ``omega`` and ``x2^min`` are redrawn at every heel strike,
the trial's initial posture is drawn once; the trajectory is continuous across
cycles.  Every leg first walks ``WalkerDesign.warmup_cycles`` (3) cycles that
are not recorded, so a recording starts in steady gait: over S1-S7, the five
cadences, three policies and three seeds (20 cycles, both legs) every cycle lasts
within 12 % of ``120 / cadence``, the stride-time CV is 2-4 % and successive
cycles do not alternate long / short (lag-1 autocorrelation -0.35..0.26).  The
initial posture (-75, -5) deg (hip 15 deg flexed) sets the ground: with a ground
set by a posture with more hip flexion (-72 or higher) the swing foot passes below
the ground while the knee extends in phase 3 in every other cycle (a trip: a
short cycle with the knee 25-35 deg flexed at contact, then a long one).

Integration: at every frame the phase is updated first (a phase switches at the
first frame where its end condition holds), then ``u(x_t)`` and its exact
decomposition are recorded, then the state is advanced one frame with classical
RK4 on Eq. (2) with the phase held fixed within the frame.

Differences to the paper (each is a parameter of :class:`WalkerDesign` or of a
policy and is written to the ground truth):

* ``omega_k = c_k omega``: one speed gain ``omega`` per subject and cadence,
  calibrated by bisection so the nominal cycle lasts ``120 / cadence`` s, times a
  fixed per-phase factor ``c_k``.  With Table II's tasks the stance phase cannot
  end by the task alone (moving along ``A_1`` extends the knee by 1.33 deg per
  degree of hip extension), so stance is mostly carried by the nullspace policy
  and the factors were tuned (differential evolution on the nominal subject) for
  a realistic gait over the five cadences.
* The linear policy's gain is diagonal, ``beta = diag(beta_hip, beta_knee)``.
* Limit cycle (Sec. 3.2.1, 4.5.1): polar coordinates about the centre posture
  ``x_c`` (default the comfort posture (-90, -25) deg) with ``rho = 0.1`` rad^2
  and ``theta_dot = +2`` rad/s: in this package's angle convention the gait loop
  runs counter-clockwise in the ``(q1, q2)`` plane; the paper's ``-2`` opposes
  the gait and no stance phase ends.
* Sinusoid (Sec. 5.2.1): ``pi = a sin(x* - x)`` elementwise with
  ``a = diag(3, 7)`` rad/s.  The paper prints ``-sin(x* - x)``, which makes the
  "nullspace target" ``x*`` a repeller and stalls every stance phase; with unit
  amplitude the stance phase is too slow for the cadences of Sec. 6.1.1 (with
  ``diag(2, 7)`` the walker cannot go faster than about 93 spm).  The
  amplitudes differ from the linear policy's ``beta = diag(2.5, 4.0)`` on
  purpose (much stronger knee), so the abnormal walker differs from the healthy
  one in its policy and not only in the nonlinearity of ``sin``.
* End-effector constraints: in stance (phase 1) ``A_1 = n J(x)`` with
  ``n = [cos s, sin s]`` for the slope ``s`` -- the horizontal foot task of Sec. 3.2.2
  tilted by the slope -- and ``b_1 = omega_1 (n . r(x*_1) - n . r(x))``; phases 2
  and 3 keep their Table II joint rows (``WalkerDesign.end_effector_phases``).  With
  foot-space tasks in the swing phases no phase-2/3 end condition was reached for
  any gain tried (the knee never reaches ``x2^min``, or the swing foot never comes
  down to ``r2^0``).
* Targets: ``WalkerDesign.target_deg`` (default Table II's ``x*_k``) and
  ``relative_target_gain`` ``kappa_k`` (default 0): per cycle the targets are
  ``x*_k + kappa_k (x^0 - x_ref)`` plus noise, ``x^0`` the cycle's own start posture.
  They are recorded in the ground truth (``design``).  Known open problems of the
  default design: phases 2-3 carry almost no nullspace motion
  (``|u_ns|^2/|u|^2`` ~0.001-0.01; note ``u_ns = N_k u`` is the observed velocity's
  part orthogonal to ``A_k``, so this is a property of the gait's shape), and the
  sinusoid is close to the linear policy near ``x*``.

Both legs: the right leg is an independent simulation of the same subject and
cadence with its own random stream, shifted by half a nominal cycle: its
simulation starts with a heel strike at ``t = -T/2`` (``T = 120 / cadence``).
Frame ``t`` of the recording is frame ``t + round(T/2 * rate)`` of the right leg's
simulation.  The legs are not coupled: their warm-up transients and per-cycle
variation differ, so in a recording the right leg's heel strikes fall anywhere
in the left's cycle (seed 101, S6/S7, 93-140 spm: median 15-25 %, range 0-99 %
of the left cycle; walking alternates at 50 %), see docs/validation.md, "Event
detection".  Known limits for event detection there too: in phase 3 the knee
extends within about 60 ms, the ankle is furthest forward at about 72 % of the
cycle, and the foot then hovers 0.6-5 cm above ``r2^0`` for 120-380 ms before
the heel strike; the pelvis moves at a constant speed, so the stance foot slides.
Re-tuning phase 3 within Table II (``c_3``, the knee target, ``x2^min``) does not
move the contact to the foot's most forward point: with a fixed hip height the
ankle moves almost only forward and back near the contact posture (it descends
about 1 mm in the 2 frames after its most forward point), so a slower knee
extension makes the ankle cross ``r2^0`` during the extension instead (a trip, knee
up to 27 deg flexed at contact); ``benchmarks/events.py --swing-scan``.

Foot contacts (written to MVNX, see :func:`trial_contacts`): heel contact from
the heel strike frame (start of phase 1) to the last frame of phase 1 (heel
rise = start of phase 2); toe contact from ``FOOT_FLAT_S`` after the heel strike
to the frame before toe-off, toe-off being the first frame of phase 2 at which
the ankle is ``TOE_OFF_LIFT_M`` above its height (relative to the hip) at the
start of phase 2, or the last frame of phase 2.  So the rising edge of heel
contact is exactly the ground-truth heel strike frame.  With
``WalkerDesign.contact_order = "toe"`` (the ``equinus`` pattern) toe contact
starts at the initial contact and heel contact ``heel_delay_s`` later, so the
rising edge of toe contact is the cycle start (``initial_contact_frames`` of the
ground truth; ``heel_strike_frames`` keeps its name and holds the same frames).

Gait patterns (:mod:`gaitcli.sim_patterns`, ``gait simulate --pattern``)
change, per leg, the design (task targets, ``stance_end_fraction``, knee
flexion, contact order, calibration bracket) and the policy (comfort posture,
gains); legs with different settings are integrated in separate batches, and a
leg's trajectory does not depend on its batch, so the healthy walker's output
is byte-identical with or without this machinery and an unaffected leg of a
hemiparetic walker is the healthy walker's leg.  The ground truth of a pattern
trial has a ``pattern`` entry (name, severity, side, and per leg the policy,
design, contact order, ``omega`` and the measured cadence: a walker whose speed
gain hits its calibration bracket walks faster than asked, e.g. the severe
stiff-knee walker cannot walk slower than about 105 spm).

References
----------
.. [1] H.-C. Lin, M. Howard, S. Vijayakumar, "A novel approach for representing
   and generalising periodic gaits", Robotica 32(8), 2014.
"""

from __future__ import annotations

import gzip
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from gaitcli.errors import GaitUsageError
from gaitcli.io import mvnx_writer as mw
from gaitcli.io.atomic import atomic_path
from gaitcli.sim_patterns import Pattern

#: The healthy walker (no pattern).
HEALTHY = Pattern()

DEG = math.pi / 180.0

#: Table VI: leg lengths (upper leg, lower leg) in cm of subjects S1..S7.
TABLE_VI: dict[str, tuple[float, float]] = {
    "S1": (37.7, 38.9),
    "S2": (41.6, 41.1),
    "S3": (42.6, 40.5),
    "S4": (44.2, 43.3),
    "S5": (45.1, 44.2),
    "S6": (42.5, 41.5),
    "S7": (45.8, 44.8),
}

#: Cadences of Sec. 6.1.1 in steps per minute.
CADENCES_SPM: tuple[int, ...] = (93, 106, 119, 129, 140)

#: Table II: constraint rows A_k (joint space).
TABLE_II_A: np.ndarray = np.array([[-0.6, 0.8], [-0.4, 0.9], [0.1, 0.99]])
#: Table II: task-space targets x*_k in degrees (q1, q2).
TABLE_II_TARGET_DEG: np.ndarray = np.array([[-130.0, -10.0], [-60.0, -120.0], [-40.0, 0.0]])
#: Comfort posture x* of Sec. 4.5.1 in degrees (hip 0, knee 25 flexion).
COMFORT_DEG: tuple[float, float] = (-90.0, -25.0)
#: Phase-1 end: r1 < -STANCE_END_FRACTION r1^0.
STANCE_END_FRACTION = 0.8
#: Delay from heel strike to foot flat (start of toe contact), seconds.
FOOT_FLAT_S = 0.05
#: Ankle lift (relative to the hip) in phase 2 that marks toe-off, metres.
TOE_OFF_LIFT_M = 0.04
#: Lateral half-distance between the hip joints, metres.
HIP_HALF_WIDTH_M = 0.09
#: Ankle height above the ground when the foot is flat, metres.
ANKLE_HEIGHT_M = 0.08


class SimulationError(GaitUsageError):
    """The requested walker cannot walk (a phase never reaches its end condition)."""


# --------------------------------------------------------------------------- subjects


@dataclass(frozen=True)
class Subject:
    """A two-link leg (Fig. 3).

    Attributes
    ----------
    label : str
        Subject id, used as the directory name of its trials.
    upper_leg_m, lower_leg_m : float
        ``L1`` (femur) and ``L2`` (tibia) in metres.
    """

    label: str
    upper_leg_m: float
    lower_leg_m: float


def subject_cohort(labels: Sequence[str] | None = None) -> tuple[Subject, ...]:
    """Subjects of Table VI (all seven by default).

    Parameters
    ----------
    labels : sequence of str, optional
        Subset of ``"S1"``..``"S7"``, in the order wanted.

    Raises
    ------
    GaitUsageError
        For a label not in Table VI.
    """
    labels = tuple(TABLE_VI) if labels is None else tuple(labels)
    unknown = [s for s in labels if s not in TABLE_VI]
    if unknown:
        raise GaitUsageError(f"unknown subject(s) {unknown}; Table VI has {list(TABLE_VI)}")
    return tuple(Subject(s, TABLE_VI[s][0] / 100.0, TABLE_VI[s][1] / 100.0) for s in labels)


def foot_position(X: np.ndarray, L1: np.ndarray | float, L2: np.ndarray | float) -> np.ndarray:
    """Foot (ankle) position relative to the hip, Fig. 3.

    ``r1 = L1 cos q1 + L2 cos(q1 + q2)`` (forward), ``r2 = L1 sin q1 + L2 sin(q1 + q2)``
    (up).  ``X`` has shape (n, 2) in radians; returns (n, 2) in metres.
    """
    q1, q12 = X[..., 0], X[..., 0] + X[..., 1]
    return np.stack([L1 * np.cos(q1) + L2 * np.cos(q12), L1 * np.sin(q1) + L2 * np.sin(q12)], axis=-1)


def foot_jacobian(X: np.ndarray, L1: np.ndarray | float, L2: np.ndarray | float) -> np.ndarray:
    """``J = dr/dq`` of :func:`foot_position`, shape (n, 2, 2)."""
    q1, q12 = X[..., 0], X[..., 0] + X[..., 1]
    s1, s12, c1, c12 = np.sin(q1), np.sin(q12), np.cos(q1), np.cos(q12)
    J = np.empty(X.shape[:-1] + (2, 2))
    J[..., 0, 0] = -L1 * s1 - L2 * s12
    J[..., 0, 1] = -L2 * s12
    J[..., 1, 0] = L1 * c1 + L2 * c12
    J[..., 1, 1] = L2 * c12
    return J


# --------------------------------------------------------------------------- policies


@dataclass(frozen=True)
class LinearPolicy:
    """Linear nullspace policy of Sec. 4.5.1: ``pi(x) = beta (x* - x)``.

    Attributes
    ----------
    gain : (float, float)
        ``diag(beta_hip, beta_knee)`` in 1/s.
    target_deg : (float, float)
        Comfort posture ``x*`` in degrees.
    """

    gain: tuple[float, float] = (2.5039, 4.0012)
    target_deg: tuple[float, float] = COMFORT_DEG
    name: str = field(default="linear", init=False)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Policy at states ``X`` (n, 2) rad -> (n, 2) rad/s."""
        return np.asarray(self.gain) * (np.deg2rad(self.target_deg) - X)

    def params(self) -> dict:
        """Name and parameters for the ground truth."""
        return {"name": self.name, "gain_per_s": list(self.gain), "target_deg": list(self.target_deg)}


@dataclass(frozen=True)
class LimitCyclePolicy:
    """Limit-cycle policy of Sec. 3.2.1 / 4.5.1 in polar coordinates about ``centre_deg``.

    With ``x - x_c = (r cos theta, r sin theta)``: ``r_dot = r (rho - r^2)``,
    ``theta_dot`` constant, i.e. ``pi(x) = (x - x_c)(rho - r^2) + theta_dot R90 (x - x_c)``
    with ``R90 (z1, z2) = (-z2, z1)``.  The attractor has radius ``sqrt(rho)`` rad.

    Attributes
    ----------
    rho : float
        Squared attractor radius, rad^2.
    theta_dot : float
        Angular velocity, rad/s (positive = counter-clockwise in ``(q1, q2)``).
    centre_deg : (float, float)
        Centre posture ``x_c`` in degrees.
    """

    rho: float = 0.1
    theta_dot: float = 2.0
    centre_deg: tuple[float, float] = COMFORT_DEG
    name: str = field(default="limit-cycle", init=False)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Policy at states ``X`` (n, 2) rad -> (n, 2) rad/s."""
        Z = X - np.deg2rad(self.centre_deg)
        r2 = np.sum(Z * Z, axis=-1, keepdims=True)
        return Z * (self.rho - r2) + self.theta_dot * np.stack([-Z[..., 1], Z[..., 0]], axis=-1)

    def params(self) -> dict:
        """Name and parameters for the ground truth."""
        return {"name": self.name, "rho_rad2": self.rho, "theta_dot_rad_per_s": self.theta_dot,
                "centre_deg": list(self.centre_deg)}  # fmt: skip


@dataclass(frozen=True)
class SinusoidPolicy:
    """Sinusoidal ("abnormal") policy of Sec. 5.2.1: ``pi(x) = a sin(x* - x)`` (elementwise).

    Attributes
    ----------
    amplitude : (float, float)
        ``diag(a_hip, a_knee)`` in rad/s.
    target_deg : (float, float)
        Nullspace target ``x*`` in degrees.
    """

    amplitude: tuple[float, float] = (3.0, 7.0)
    target_deg: tuple[float, float] = COMFORT_DEG
    name: str = field(default="sinusoid", init=False)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Policy at states ``X`` (n, 2) rad -> (n, 2) rad/s."""
        return np.asarray(self.amplitude) * np.sin(np.deg2rad(self.target_deg) - X)

    def params(self) -> dict:
        """Name and parameters for the ground truth."""
        return {"name": self.name, "amplitude_rad_per_s": list(self.amplitude), "target_deg": list(self.target_deg)}


Policy = LinearPolicy | LimitCyclePolicy | SinusoidPolicy
POLICIES: dict[str, type] = {"linear": LinearPolicy, "limit-cycle": LimitCyclePolicy, "sinusoid": SinusoidPolicy}


def make_policy(policy: str | Policy) -> Policy:
    """A policy object from its name (default parameters), or the object itself."""
    if isinstance(policy, str):
        if policy not in POLICIES:
            raise GaitUsageError(f"unknown policy {policy!r}; choose one of {list(POLICIES)}")
        return POLICIES[policy]()
    return policy


# --------------------------------------------------------------------------- constraints


@dataclass(frozen=True)
class WalkerDesign:
    """Gains and per-cycle variation shared by every simulated walker.

    Attributes
    ----------
    phase_gain : (float, float, float)
        ``c_k`` in ``omega_k = c_k omega``.
    target_deg : 3 x (float, float)
        Nominal task-space targets ``x*_k`` (degrees); for the joint rows only
        ``rho*_k = A_k x*_k`` matters.
    relative_target_gain : (float, float, float)
        ``kappa_k``: at every heel strike the targets are
        ``x*_k + kappa_k (x^0 - x_ref)`` (plus noise), ``x^0`` the cycle's own start
        posture, so a longer or shorter step shifts the targets with it (a lever on
        the slope of the cycle-to-cycle return map; default 0 = fixed targets).
    target_ref_deg : (float, float)
        ``x_ref`` of ``relative_target_gain``.
    initial_deg : (float, float)
        Nominal state ``(q1, q2)`` at the trial's first heel strike.
    initial_sd_deg : float
        SD of the trial's initial posture.
    knee_max_flexion_deg : float
        Nominal maximum knee flexion, ``x2^min = -knee_max_flexion``.
    knee_max_sd_deg : float
        Per-cycle SD of the maximum knee flexion.
    target_sd_deg : float
        Per-cycle SD of every component of the targets ``x*_k`` (step size).
    omega_cv : float
        Per-cycle SD of ``log omega``.
    end_effector_base_deg : (float, float, float)
        Base angles ``g_k`` of the end-effector task directions.
    end_effector_phases : tuple of int
        Phases whose constraint is ``n_k J(x)`` under ``constraints="end-effector"``;
        the others keep their Table II joint row.
    warmup_cycles : int
        Cycles walked before the recording starts, so that it begins in the
        walker's steady gait rather than in the transient from ``initial_deg``.
    max_phase_s : float
        A phase lasting longer raises :class:`SimulationError`.
    stance_end_fraction : float
        Phase 1 ends at the first frame with ``r1 < -stance_end_fraction r1^0``
        (Table II: 0.8).
    contact_order : {"heel", "toe"}
        Which contact starts the cycle: ``"heel"`` (heel contact over phase 1,
        toe contact from ``FOOT_FLAT_S`` after it) or ``"toe"`` (equinus: toe
        contact from the initial contact, heel contact from ``heel_delay_s``
        after it to the end of phase 1).
    heel_delay_s : float
        Heel-contact delay of ``contact_order="toe"``.
    omega_bounds_per_s : (float, float)
        Bracket of the ``omega`` calibration.
    """

    phase_gain: tuple[float, float, float] = (0.10336, 0.59410, 5.69230)
    target_deg: tuple[tuple[float, float], ...] = ((-130.0, -10.0), (-60.0, -120.0), (-40.0, -5.0))
    relative_target_gain: tuple[float, float, float] = (0.0, 0.0, 0.0)
    target_ref_deg: tuple[float, float] = (-75.0, -5.0)
    initial_deg: tuple[float, float] = (-75.0, -5.0)
    initial_sd_deg: float = 0.5
    knee_max_flexion_deg: float = 65.0
    knee_max_sd_deg: float = 1.0
    target_sd_deg: float = 0.5
    omega_cv: float = 0.01
    end_effector_base_deg: tuple[float, float, float] = (0.0, 90.0, 0.0)
    end_effector_phases: tuple[int, ...] = (1,)
    warmup_cycles: int = 3
    max_phase_s: float = 3.0
    stance_end_fraction: float = STANCE_END_FRACTION
    contact_order: str = "heel"
    heel_delay_s: float = 0.0
    omega_bounds_per_s: tuple[float, float] = (1.0, 30.0)


DESIGN = WalkerDesign()


def design_params(design: WalkerDesign) -> dict:
    """Task targets and variation of ``design`` for the ground truth (deviations from Table II)."""
    tgt = np.asarray(design.target_deg, float)
    return {
        "task_target_x_deg": tgt.tolist(),
        "task_target_rho_deg": np.round(np.sum(TABLE_II_A * tgt, axis=1), 6).tolist(),
        "relative_target_gain": list(design.relative_target_gain),
        "target_ref_deg": list(design.target_ref_deg),
        "knee_max_flexion_deg": design.knee_max_flexion_deg,
        "knee_max_sd_deg": design.knee_max_sd_deg,
        "target_sd_deg": design.target_sd_deg,
        "omega_cv": design.omega_cv,
        "initial_deg": list(design.initial_deg),
        "warmup_cycles": design.warmup_cycles,
        "note": "per cycle x*_k = task_target_x + kappa_k (x^0 - target_ref) + noise; "
                "the default task_target_x is Table II's",
    }


@dataclass(frozen=True)
class Constraints:
    """Phase constraints: ``"joint"`` (Table II) or ``"end-effector"`` (``A_k = n_k J(x)``).

    Attributes
    ----------
    kind : str
        ``"joint"`` or ``"end-effector"``.
    slope_deg : float
        Slope ``s`` of the end-effector task directions (0 for joint constraints).
    """

    kind: str = "joint"
    slope_deg: float = 0.0

    def directions(self, design: WalkerDesign) -> np.ndarray:
        """Unit task directions ``n_k`` (3, 2); NaN rows for phases kept in joint space."""
        ang = np.deg2rad(self.slope_deg + np.asarray(design.end_effector_base_deg))
        n = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        joint = ~np.isin(np.arange(1, 4), design.end_effector_phases)
        n[joint] = np.nan
        return n

    def params(self, design: WalkerDesign) -> dict:
        """Constraint type, slope and the constant ``A_k`` (joint) or ``n_k`` for the ground truth."""
        out: dict = {"type": self.kind, "slope_deg": self.slope_deg}
        if self.kind == "joint":
            out["A"] = TABLE_II_A.tolist()
        else:
            n = self.directions(design)
            out["n"] = [None if np.isnan(row[0]) else np.round(row, 12).tolist() for row in n]
            out["A_joint_phases"] = {str(k + 1): TABLE_II_A[k].tolist() for k in range(3) if np.isnan(n[k, 0])}
        return out


def make_constraints(kind: str, slope_deg: float) -> Constraints:
    """Validated :class:`Constraints`."""
    if kind not in ("joint", "end-effector"):
        raise GaitUsageError(f"unknown constraints {kind!r}; choose 'joint' or 'end-effector'")
    if kind == "joint" and slope_deg != 0.0:
        raise GaitUsageError("--slope applies to end-effector constraints only")
    return Constraints(kind, float(slope_deg))


# --------------------------------------------------------------------------- integrator


@dataclass
class _Legs:
    """Mutable state of a batch of legs advanced together (one row per leg)."""

    L: np.ndarray  # (m, 2) link lengths
    omega: np.ndarray  # (m,) nominal omega
    rngs: list  # per-leg np.random.Generator (None = nominal, no variation)
    n_cycles: np.ndarray  # (m,) heel strikes after which the leg stops (-1 = frame limit)
    max_frames: np.ndarray  # (m,) frame limit (np.inf = cycle limit)
    x: np.ndarray  # (m, 2)
    phase: np.ndarray  # (m,) 1..3
    cycle: np.ndarray  # (m,)
    r0: np.ndarray  # (m, 2)
    target: np.ndarray  # (m, 3, 2) rad, per-cycle x*_k
    omega_c: np.ndarray  # (m,) per-cycle omega
    x2min: np.ndarray  # (m,)
    task_ref: np.ndarray  # (m, 3) end-effector task targets n_k . r(x*_k)
    phase_start: np.ndarray  # (m,) frame of the current phase's start


def _draw_cycle(legs: _Legs, i: int, design: WalkerDesign, nk: np.ndarray | None) -> None:
    """Per-cycle variation of Sec. 4.5.1 for leg ``i`` (targets, omega, x2^min)."""
    rng = legs.rngs[i]
    target = np.deg2rad(np.asarray(design.target_deg, float))
    kappa = np.asarray(design.relative_target_gain, float)[:, None]
    target = target + kappa * (legs.x[i] - np.deg2rad(design.target_ref_deg))
    omega, kmax = legs.omega[i], design.knee_max_flexion_deg
    if rng is not None:
        target = target + rng.normal(0.0, design.target_sd_deg * DEG, size=(3, 2))
        omega = omega * math.exp(rng.normal(0.0, design.omega_cv))
        kmax = kmax + rng.normal(0.0, design.knee_max_sd_deg)
    legs.target[i], legs.omega_c[i], legs.x2min[i] = target, omega, -kmax * DEG
    if nk is not None:
        legs.task_ref[i] = np.sum(nk * foot_position(target, legs.L[i, 0], legs.L[i, 1]), axis=-1)


def _decompose(X, k, legs: _Legs, idx, policy, nk, gains):
    """Eq. (2) at states ``X`` (m, 2) of legs ``idx`` in phases ``k``: (u, u_ts, u_ns, pi, A, b)."""
    L1, L2 = legs.L[idx, 0], legs.L[idx, 1]
    w = legs.omega_c[idx] * gains[k - 1]
    A = TABLE_II_A[k - 1]
    # b = omega_k A (x*_k - x)
    b = w * np.sum(A * (legs.target[idx, k - 1] - X), axis=-1)
    if nk is not None:
        n, ee = nk[k - 1], np.isfinite(nk[k - 1, 0])
        n = np.where(ee[:, None], n, 0.0)
        A_ee = np.einsum("mi,mij->mj", n, foot_jacobian(X, L1, L2))  # A = n J(x)
        # b = omega_k (n . r(x*_k) - n . r(x))
        b_ee = w * (legs.task_ref[idx, k - 1] - np.sum(n * foot_position(X, L1, L2), axis=-1))
        A, b = np.where(ee[:, None], A_ee, A), np.where(ee, b_ee, b)
    AAt = np.sum(A * A, axis=-1)
    pi = policy(X)
    u_ts = A * (b / AAt)[:, None]  # A^+ b
    u_ns = pi - A * (np.sum(A * pi, axis=-1) / AAt)[:, None]  # N pi = (I - A^+ A) pi
    return u_ts + u_ns, u_ts, u_ns, pi, A, b


def _ended(legs: _Legs, idx, R, design: WalkerDesign) -> np.ndarray:
    """Table II end condition of the current phase (``design.stance_end_fraction`` in phase 1), per leg of ``idx``."""
    k = legs.phase[idx]
    return np.where(
        k == 1,
        R[:, 0] < -design.stance_end_fraction * legs.r0[idx, 0],
        np.where(k == 2, legs.x[idx, 1] < legs.x2min[idx], R[:, 1] < legs.r0[idx, 1]),
    )


_COND = {1: "r1 < -0.8 r1^0", 2: "x2 < x2^min", 3: "r2 < r2^0"}


def _fail(errors: dict, i: int, message: str, strict: bool) -> bool:
    if strict:
        raise SimulationError(message)
    errors[i] = message
    return True


def _integrate(legs: _Legs, policy, constraints: Constraints, design: WalkerDesign, rate_hz: float,
               labels: Sequence[str], *, strict: bool = True) -> list[dict]:  # fmt: skip
    """Advance every leg frame by frame until its cycle or frame limit; per-leg arrays.

    A leg whose phase ends on its first frame or outlasts ``design.max_phase_s``
    raises :class:`SimulationError` (``strict``) or is stopped there, its run
    carrying ``"error"`` (the message).
    """
    errors: dict[int, str] = {}
    m = len(legs.omega)
    nk = None if constraints.kind == "joint" else constraints.directions(design)
    gains = np.asarray(design.phase_gain)
    for i in range(m):
        _draw_cycle(legs, i, design, nk)
    legs.r0[:] = foot_position(legs.x, legs.L[:, 0], legs.L[:, 1])
    h = 1.0 / rate_hz
    max_phase = int(round(design.max_phase_s * rate_hz))
    cap = 1024
    buf = {"x": np.empty((m, cap, 2)), "u": np.empty((m, cap, 2)), "u_ts": np.empty((m, cap, 2)),
           "u_ns": np.empty((m, cap, 2)), "pi": np.empty((m, cap, 2)), "A": np.empty((m, cap, 2)),
           "b": np.empty((m, cap)), "phase": np.empty((m, cap), np.int8), "cycle": np.empty((m, cap), np.int32)}  # fmt: skip
    n_frames = np.zeros(m, dtype=int)
    active = np.arange(m)
    t = 0
    while active.size:
        if t == cap:
            buf = {key: np.concatenate([v, np.empty_like(v)], axis=1) for key, v in buf.items()}
            cap *= 2
        idx = active
        R = foot_position(legs.x[idx], legs.L[idx, 0], legs.L[idx, 1])
        ended = _ended(legs, idx, R, design)
        finished = np.zeros(idx.size, dtype=bool)
        for j in np.flatnonzero(ended):
            i = idx[j]
            legs.phase[i] += 1
            legs.phase_start[i] = t
            if legs.phase[i] == 4:  # heel strike: a new cycle starts where the last ended
                legs.phase[i], legs.cycle[i] = 1, legs.cycle[i] + 1
                legs.r0[i, 0] = R[j, 0]  # step size; r2^0 stays the initial (ground) height
                _draw_cycle(legs, i, design, nk)
                finished[j] = legs.cycle[i] == legs.n_cycles[i]
        failed = np.zeros(idx.size, dtype=bool)
        if ended.any():
            again = _ended(legs, idx, R, design) & ended & ~finished
            for j in np.flatnonzero(again):
                i = idx[j]
                msg = (f"{labels[i]}: cycle {legs.cycle[i]} phase {legs.phase[i]} ends on its first frame "
                       f"({_COND[int(legs.phase[i])]} already holds); the walker cannot walk with these settings")  # fmt: skip
                failed[j] = _fail(errors, i, msg, strict)
        for j in np.flatnonzero((t - legs.phase_start[idx]) > max_phase):
            i = idx[j]
            msg = (f"{labels[i]}: cycle {legs.cycle[i]} phase {legs.phase[i]} did not reach its end condition "
                   f"{_COND[int(legs.phase[i])]} within {design.max_phase_s:g} s; the walker cannot walk with "
                   f"these settings (policy {policy.name}, constraints {constraints.kind})")  # fmt: skip
            failed[j] = _fail(errors, i, msg, strict)
        if failed.any():
            n_frames[idx[failed]] = t
            idx = idx[~failed]
            finished = finished[~failed]
            if not idx.size:
                break
        k = legs.phase[idx]
        X = legs.x[idx]
        u, u_ts, u_ns, pi, A, b = _decompose(X, k, legs, idx, policy, nk, gains)
        for key, val in (("x", X), ("u", u), ("u_ts", u_ts), ("u_ns", u_ns), ("pi", pi), ("A", A), ("b", b),
                         ("phase", k), ("cycle", legs.cycle[idx])):  # fmt: skip
            buf[key][idx, t] = val
        # RK4 with the phase held fixed within the frame
        k1 = u
        k2 = _decompose(X + 0.5 * h * k1, k, legs, idx, policy, nk, gains)[0]
        k3 = _decompose(X + 0.5 * h * k2, k, legs, idx, policy, nk, gains)[0]
        k4 = _decompose(X + h * k3, k, legs, idx, policy, nk, gains)[0]
        legs.x[idx] = X + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += 1
        n_frames[idx] = t
        done = finished | (t >= legs.max_frames[idx])
        active = idx[~done]
    runs = [{key: v[i, : n_frames[i]].copy() for key, v in buf.items()} for i in range(m)]
    for i in range(m):
        runs[i]["ground"] = float(legs.r0[i, 1])
    for i, msg in errors.items():
        runs[i]["error"] = msg
    return runs


def _new_legs(L, omega, x0, rngs, n_cycles, max_frames) -> _Legs:
    m = len(omega)
    return _Legs(
        L=np.asarray(L, float), omega=np.asarray(omega, float), rngs=list(rngs),
        n_cycles=np.asarray(n_cycles, int), max_frames=np.asarray(max_frames, float), x=np.array(x0, float),
        phase=np.ones(m, int), cycle=np.zeros(m, int), r0=np.zeros((m, 2)), target=np.zeros((m, 3, 2)),
        omega_c=np.zeros(m), x2min=np.zeros(m), task_ref=np.zeros((m, 3)), phase_start=np.zeros(m, int),
    )  # fmt: skip


# --------------------------------------------------------------------------- calibration

_CAL_CYCLES = 6
_CAL_SEED = 20140


def calibrate_omega(
    subjects: Sequence[Subject],
    cadences_spm: Sequence[float],
    *,
    policy: str | Policy = "linear",
    constraints: str = "joint",
    slope_deg: float = 0.0,
    rate_hz: float = 120.0,
    design: WalkerDesign = DESIGN,
) -> np.ndarray:
    """Speed gains ``omega`` (len(subjects), len(cadences)) giving cycles of ``120 / cadence`` s.

    A calibration walker (nominal initial posture, per-cycle variation from the
    fixed seed ``_CAL_SEED``) walks ``design.warmup_cycles`` cycles and then six more;
    the median duration of those six is matched to ``120 / cadence`` by bisection on ``log omega`` (all
    subject-cadence pairs at once, 12 halvings of ``design.omega_bounds_per_s``; a walker that
    cannot finish its cycles counts as too slow).
    Results are cached per process and per subject-cadence pair.
    """
    pol = make_policy(policy)
    cons = make_constraints(constraints, slope_deg)
    lengths = [(s.upper_leg_m, s.lower_leg_m) for s in subjects]
    keys = [(L, float(c), pol, cons, float(rate_hz), design) for L in lengths for c in cadences_spm]
    missing = list(dict.fromkeys(k for k in keys if k not in _OMEGA_CACHE))
    if missing:
        omega = _calibrate([(k[0], k[1]) for k in missing], pol, cons, float(rate_hz), design)
        _OMEGA_CACHE.update(zip(missing, omega))
    return np.array([_OMEGA_CACHE[k] for k in keys]).reshape(len(lengths), len(cadences_spm))


_OMEGA_CACHE: dict[tuple, float] = {}


def _calibrate(pairs: list[tuple[tuple[float, float], float]], policy, cons, rate_hz: float,
               design: WalkerDesign) -> np.ndarray:  # fmt: skip
    """Bisection of :func:`calibrate_omega` for subject-cadence ``pairs`` ((L1, L2), cadence)."""
    target = np.array([120.0 / c for _, c in pairs])
    lo, hi = (np.full(len(pairs), math.log(w)) for w in design.omega_bounds_per_s)
    labels = [f"calibration L={L} cadence={c:g}" for L, c in pairs]

    def run(log_omega: np.ndarray, strict: bool) -> list[dict]:
        # the calibration walker's variation depends on its pair only, not on the batch
        rngs = [np.random.default_rng([_CAL_SEED, round(L[0] * 1e4), round(L[1] * 1e4), round(c * 100)]) for L, c in pairs]
        legs = _new_legs([L for L, _ in pairs], np.exp(log_omega), [np.deg2rad(design.initial_deg)] * len(pairs),
                         rngs, [design.warmup_cycles + _CAL_CYCLES] * len(pairs), [np.inf] * len(pairs))  # fmt: skip
        return _integrate(legs, policy, cons, design, rate_hz, labels, strict=strict)

    for _ in range(12):
        mid = 0.5 * (lo + hi)
        runs = run(mid, strict=False)
        # a walker that cannot finish its cycles (the swing foot drops early) counts as too slow
        dur = np.array([np.inf if "error" in r else np.median(_cycle_durations(r["cycle"], rate_hz)[design.warmup_cycles:])
                        for r in runs])  # fmt: skip
        slow = dur > target
        lo, hi = np.where(slow, mid, lo), np.where(slow, hi, mid)
    omega = 0.5 * (lo + hi)
    try:
        run(omega, strict=True)
    except SimulationError as exc:
        raise SimulationError(f"omega calibration failed: {exc.message}") from exc
    return np.exp(omega)


def _cycle_durations(cycle: np.ndarray, rate_hz: float) -> np.ndarray:
    starts = np.flatnonzero(np.diff(cycle) > 0) + 1
    return np.diff(np.concatenate([[0], starts])) / rate_hz


# --------------------------------------------------------------------------- trials


@dataclass(frozen=True)
class SideTrajectory:
    """One leg of a simulated trial, on the recording's frames (axis 0 is the frame).

    Attributes
    ----------
    side : str
        ``"left"`` or ``"right"``.
    time_s : ndarray (n,)
        ``frame / rate``.
    x, u, u_ts, u_ns, pi : ndarray (n, 2)
        State (rad), action (rad/s), ``A^+ b``, ``N pi(x)`` and the true policy ``pi(x)``.
    A : ndarray (n, 1, 2)
        Constraint matrix per frame.
    b : ndarray (n, 1)
        Task-space policy per frame.
    phase : ndarray of int8 (n,)
        1..3.
    cycle : ndarray of int (n,)
        Cycle number: cycle ``c`` spans ``[heel_strike_frames[c], heel_strike_frames[c+1])``;
        frames before the first heel strike in the recording have ``-1``.
    heel_strike_frames, toe_off_frames : ndarray of int
        Frames of heel strikes (phase-1 starts) and toe-offs in the recording.
    phase2_frames, phase3_frames : ndarray of int
        First frames of phases 2 and 3 in the recording.
    heel_contact, toe_contact : ndarray of bool (n,)
        Foot contacts (module notes): heel in phase 1, toe from ``FOOT_FLAT_S``
        after heel strike to the frame before toe-off.
    ground_height_m : float
        ``r2^0`` of Table II's phase-3 end: the foot height (relative to the hip)
        at the start of the leg's simulation, i.e. the ground.
    """

    side: str
    time_s: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_ts: np.ndarray
    u_ns: np.ndarray
    pi: np.ndarray
    A: np.ndarray
    b: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    heel_strike_frames: np.ndarray
    toe_off_frames: np.ndarray
    phase2_frames: np.ndarray
    phase3_frames: np.ndarray
    heel_contact: np.ndarray
    toe_contact: np.ndarray
    ground_height_m: float

    @property
    def hip_flexion_deg(self) -> np.ndarray:
        """Hip flexion in degrees (Xsens convention, flexion positive)."""
        return np.rad2deg(self.x[:, 0]) + 90.0

    @property
    def knee_flexion_deg(self) -> np.ndarray:
        """Knee flexion in degrees (Xsens convention, flexion positive)."""
        return -np.rad2deg(self.x[:, 1])

    @property
    def cycle_durations_s(self) -> np.ndarray:
        """Durations of the complete cycles (between consecutive heel strikes)."""
        return np.diff(self.heel_strike_frames) * (self.time_s[1] - self.time_s[0])


@dataclass(frozen=True)
class SimulatedTrial:
    """A simulated trial: both legs plus everything needed to write and to check it.

    Attributes
    ----------
    name : str
        ``<subject>_c<cadence>``.
    subject : Subject
    cadence_spm : float
    rate_hz : float
    n_cycles : int
        Complete cycles of the left leg (the recording spans them, both heel strikes included).
    policy : dict
        Policy name and parameters.
    constraints : dict
        Constraint type, slope and ``A_k`` / ``n_k``.
    omega : float
        Calibrated nominal speed gain, 1/s.
    phase_gain : tuple of float
        ``c_k``.
    walking_speed_m_s : float
        Forward speed of the pelvis (see :func:`walking_speed`).
    seed : int
    right_shift_frames : int
        The right leg's simulation frame of recording frame 0.
    left, right : SideTrajectory
    design : dict
        Task targets and per-cycle variation of the walker (:func:`design_params`).
    pattern : dict or None
        The gait pattern and each leg's changed policy and design
        (:func:`pattern_params`); None for the healthy walker.
    """

    name: str
    subject: Subject
    cadence_spm: float
    rate_hz: float
    n_cycles: int
    policy: dict
    constraints: dict
    omega: float
    phase_gain: tuple[float, float, float]
    walking_speed_m_s: float
    seed: int
    right_shift_frames: int
    left: SideTrajectory
    right: SideTrajectory
    design: dict = field(default_factory=dict)
    pattern: dict | None = None

    @property
    def n_frames(self) -> int:
        """Frames in the recording."""
        return int(self.left.time_s.shape[0])

    def side(self, side: str) -> SideTrajectory:
        """The :class:`SideTrajectory` of ``"left"`` or ``"right"``."""
        return {"left": self.left, "right": self.right}[side]


def _side(side: str, run: dict, start: int, n: int, L: np.ndarray, rate_hz: float,
          design: WalkerDesign) -> SideTrajectory:  # fmt: skip
    """Events and contacts on a leg's whole run, then the recording's frames ``[start, start + n)``."""
    phase = run["phase"]
    prev = np.concatenate([[0], phase[:-1]])
    hs, p2, p3 = (np.flatnonzero((phase == k) & (prev != k)) for k in (1, 2, 3))
    r2 = foot_position(run["x"], L[0], L[1])[:, 1]
    toe_off = []
    for f2 in p2:
        after = p3[p3 > f2]
        stop = int(after[0]) if after.size else phase.size
        lift = np.flatnonzero(r2[f2:stop] > r2[f2] + TOE_OFF_LIFT_M)
        toe_off.append(f2 + int(lift[0]) if lift.size else stop - 1)
    toe_off = np.asarray(toe_off, int)
    toe_first = design.contact_order == "toe"
    flat = 0 if toe_first else int(round(FOOT_FLAT_S * rate_hz))
    toe = np.zeros(phase.size, dtype=bool)
    for f in hs:
        later = toe_off[toe_off > f]
        toe[f + flat : int(later[0]) if later.size else phase.size] = True
    heel = phase == 1
    if toe_first:  # equinus: the heel comes down heel_delay_s after the toe, if at all in phase 1
        delay = int(round(design.heel_delay_s * rate_hz))
        since = np.arange(phase.size) - hs[np.maximum(np.searchsorted(hs, np.arange(phase.size), side="right") - 1, 0)]
        heel &= since >= delay
    sl = slice(start, start + n)

    def window(events: np.ndarray) -> np.ndarray:
        return events[(events >= start) & (events < start + n)] - start

    hs_w = window(hs)
    return SideTrajectory(
        side=side, time_s=np.arange(n) / rate_hz, x=run["x"][sl], u=run["u"][sl], u_ts=run["u_ts"][sl],
        u_ns=run["u_ns"][sl], pi=run["pi"][sl], A=run["A"][sl][:, None, :], b=run["b"][sl][:, None],
        phase=phase[sl], cycle=np.searchsorted(hs_w, np.arange(n), side="right") - 1,
        heel_strike_frames=hs_w, toe_off_frames=window(toe_off), phase2_frames=window(p2), phase3_frames=window(p3),
        heel_contact=heel[sl], toe_contact=toe[sl], ground_height_m=run["ground"],
    )  # fmt: skip


def _simulate_batch(specs: list[tuple[Subject, float, int]], *, n_cycles: int, policy: Policy,
                    constraints: Constraints, rate_hz: float, design: WalkerDesign,
                    pattern: Pattern = HEALTHY) -> list[SimulatedTrial]:  # fmt: skip
    """Simulate trials ``(subject, cadence, seed)`` together.

    Legs that share a design and policy (after ``pattern``) are advanced in one
    vectorised batch; a leg's result does not depend on the batch it is in.
    """
    if n_cycles < 1:
        raise GaitUsageError(f"n_cycles must be at least 1, got {n_cycles}")
    specs = [(s, pattern.cadence(c), seed) for s, c, seed in specs]
    sides = ("left", "right")
    leg_of = [pattern.leg(side, design, policy) for _ in specs for side in sides]  # (design, policy) per leg
    shifts = [int(round(60.0 / c * rate_hz)) for _, c, _ in specs]  # half a nominal cycle
    L = [(s.upper_leg_m, s.lower_leg_m) for s, _, _ in specs]
    rngs, x0 = [], []
    for j, (_, _, seed) in enumerate(specs):
        for stream in (0, 1):  # left, right: independent streams of the trial's seed
            rng = np.random.default_rng([seed, stream])
            rngs.append(rng)
            d = leg_of[2 * j + stream][0]
            x0.append(np.deg2rad(np.asarray(d.initial_deg) + rng.normal(0.0, d.initial_sd_deg, 2)))
    labels = [f"{s.label} {c:g} spm {side}" for s, c, _ in specs for side in sides]
    warm = design.warmup_cycles
    runs: list = [None] * len(leg_of)
    omegas = np.zeros(len(leg_of))
    for d, pol in dict.fromkeys(leg_of):
        members = [i for i, key in enumerate(leg_of) if key == (d, pol)]
        group = [specs[i // 2] for i in members]
        subjects = list(dict.fromkeys(s for s, _, _ in group))
        cadences = list(dict.fromkeys(c for _, c, _ in group))
        omega_tab = calibrate_omega(subjects, cadences, policy=pol, constraints=constraints.kind,
                                    slope_deg=constraints.slope_deg, rate_hz=rate_hz, design=d)  # fmt: skip
        omegas[members] = [omega_tab[subjects.index(s), cadences.index(c)] for s, c, _ in group]
        # Left legs stop after n_cycles; right legs run long enough, then are cut to the left's frames.
        right = [i % 2 == 1 for i in members]
        est = [int((warm + n_cycles + 2) * 120.0 / specs[i // 2][1] * rate_hz * 1.5) + shifts[i // 2] for i in members]
        legs = _new_legs([L[i // 2] for i in members], omegas[members], [x0[i] for i in members],
                         [rngs[i] for i in members], [-1 if r else warm + n_cycles for r in right],
                         [e if r else np.inf for r, e in zip(right, est)])  # fmt: skip
        for i, run in zip(members, _integrate(legs, pol, constraints, d, rate_hz, [labels[i] for i in members])):
            runs[i] = run
    out = []
    for j, ((subject, cadence, seed), shift) in enumerate(zip(specs, shifts)):
        left_run, right_run = runs[2 * j], runs[2 * j + 1]
        start = int(np.searchsorted(left_run["cycle"], warm))  # the first recorded heel strike
        n = left_run["phase"].shape[0] - start  # the last frame is the final heel strike
        if right_run["phase"].shape[0] < start + shift + n:
            raise SimulationError(f"{labels[2 * j + 1]}: right leg too short; raise max_phase_s")
        Lj = np.asarray(L[j])
        left = _side("left", left_run, start, n, Lj, rate_hz, leg_of[2 * j][0])
        right = _side("right", right_run, start + shift, n, Lj, rate_hz, leg_of[2 * j + 1][0])
        trial = SimulatedTrial(
            name=f"{subject.label}_c{cadence:g}", subject=subject, cadence_spm=float(cadence), rate_hz=rate_hz,
            n_cycles=n_cycles, policy=policy.params(), constraints=constraints.params(design),
            omega=float(omegas[2 * j]), phase_gain=design.phase_gain, walking_speed_m_s=0.0, seed=seed,
            right_shift_frames=shift, left=left, right=right, design=design_params(design),
            pattern=None if pattern.healthy else pattern_params(pattern, leg_of[2 * j : 2 * j + 2], omegas[2 * j : 2 * j + 2]),
        )  # fmt: skip
        trial = replace(trial, walking_speed_m_s=walking_speed(trial))
        if trial.pattern is not None:
            trial = replace(trial, pattern={**trial.pattern, "measured_cadence_spm": _measured_cadences(trial)})
        out.append(trial)
    return out


def pattern_params(pattern: Pattern, legs: Sequence[tuple[WalkerDesign, Policy]], omegas: Sequence[float]) -> dict:
    """The pattern and, per leg, its policy, design, contact order and omega for the ground truth."""
    out = pattern.params()
    for side, (d, pol), w in zip(("left", "right"), legs, omegas):
        out[side] = {"affected": pattern.affects(side), "policy": pol.params(), "design": design_params(d),
                     "stance_end_fraction": d.stance_end_fraction, "contact_order": d.contact_order,
                     "heel_delay_s": d.heel_delay_s, "omega_per_s": float(w)}  # fmt: skip
    return out


def _measured_cadences(trial: SimulatedTrial) -> dict:
    """``120 / median stride time`` per leg: a pattern's walker can miss the asked cadence (calibration bracket)."""
    return {s.side: round(120.0 / float(np.median(s.cycle_durations_s)), 2) for s in (trial.left, trial.right)}


def simulate_trial(
    subject: Subject | str,
    cadence_spm: float,
    *,
    n_cycles: int = 20,
    policy: str | Policy = "linear",
    constraints: str = "joint",
    slope_deg: float = 0.0,
    seed: int = 0,
    rate_hz: float = 120.0,
    design: WalkerDesign = DESIGN,
    pattern: Pattern = HEALTHY,
) -> SimulatedTrial:
    """Simulate one trial (both legs) in memory.

    Parameters
    ----------
    subject : Subject or str
        A :class:`Subject` or a Table VI label (``"S1"``..``"S7"``).
    cadence_spm : float
        Steps per minute; the nominal cycle lasts ``120 / cadence`` s.
    n_cycles : int
        Complete left-leg cycles; the recording runs from the first to the
        ``n_cycles + 1``-th left heel strike inclusive.
    policy : {"linear", "limit-cycle", "sinusoid"} or policy object
    constraints : {"joint", "end-effector"}
    slope_deg : float
        Slope of the end-effector task directions.
    seed : int
        Seed of the per-trial and per-cycle variation.
    rate_hz : float
        Frame rate.
    design : WalkerDesign
        Gains and variation.
    pattern : Pattern
        Gait pattern (:mod:`gaitcli.sim_patterns`); the healthy walker by default.

    Returns
    -------
    SimulatedTrial

    Raises
    ------
    SimulationError
        If a phase does not end within ``design.max_phase_s``.
    """
    return simulate_trials([(subject, cadence_spm, seed)], n_cycles=n_cycles, policy=policy, constraints=constraints,
                           slope_deg=slope_deg, rate_hz=rate_hz, design=design, pattern=pattern)[0]


def simulate_trials(
    trials: Sequence[tuple[Subject | str, float, int]],
    *,
    n_cycles: int = 20,
    policy: str | Policy = "linear",
    constraints: str = "joint",
    slope_deg: float = 0.0,
    rate_hz: float = 120.0,
    design: WalkerDesign = DESIGN,
    pattern: Pattern = HEALTHY,
) -> list[SimulatedTrial]:
    """Simulate several trials ``(subject, cadence_spm, seed)`` with the same settings, in one vectorised batch.

    Each trial is the one :func:`simulate_trial` gives for its subject, cadence
    and seed (a leg's result does not depend on the batch it is in), in a
    fraction of the time: the frame-by-frame integration advances every leg of
    the batch at once.  Parameters as :func:`simulate_trial`.

    Raises
    ------
    SimulationError
        If a phase of any trial does not end within ``design.max_phase_s``.
    """
    specs = [(subject_cohort([s])[0] if isinstance(s, str) else s, float(c), int(seed)) for s, c, seed in trials]
    return _simulate_batch(specs, n_cycles=n_cycles, policy=make_policy(policy),
                           constraints=make_constraints(constraints, slope_deg), rate_hz=rate_hz, design=design,
                           pattern=pattern)  # fmt: skip


def stepping_in_place(trial: SimulatedTrial) -> SimulatedTrial:
    """A simulated trial turned into stepping in place: the pelvis stays, the thigh lifts with the knee.

    Per leg, hip flexion = knee flexion / 2 + 3 deg: the ankle, ``L1 sin(hip) - L2 sin(knee - hip)`` ahead of
    the hip, stays under it as the foot rises (real stepping in place: 0.06-0.13 m fore and aft); the
    walker's own timing and contacts; the pelvis does not travel (walking speed 0).
    """
    legs = {}
    for side in ("left", "right"):
        s = getattr(trial, side)
        knee = s.knee_flexion_deg
        x = np.deg2rad(np.column_stack([0.5 * knee + 3.0 - 90.0, -knee]))
        legs[side] = replace(s, x=x)
    return replace(trial, walking_speed_m_s=0.0, **legs)


def walking_speed(trial: SimulatedTrial) -> float:
    """Pelvis speed that keeps the stance foot roughly planted, m/s.

    The mean backward speed of the foot relative to the hip over all phase-1
    (stance) frames of both legs: ``-mean(dr1/dt)`` with ``dr/dt = J(x) u``.
    """
    L = np.array([trial.subject.upper_leg_m, trial.subject.lower_leg_m])
    rates = []
    for s in (trial.left, trial.right):
        st = s.phase == 1
        rates.append(np.einsum("nj,nj->n", foot_jacobian(s.x[st], *L)[:, 0, :], s.u[st]))
    return float(-np.mean(np.concatenate(rates)))


# --------------------------------------------------------------------------- body model and MVNX


def trial_contacts(trial: SimulatedTrial) -> np.ndarray:
    """Foot contacts (n, 4) of 0/1 in :data:`gaitcli.io.mvnx_writer.CONTACTS` order."""
    sides = (trial.left.heel_contact, trial.left.toe_contact, trial.right.heel_contact, trial.right.toe_contact)
    return np.stack(sides, axis=-1).astype(int)


def _quat_yaw_pitch(yaw: float, pitch: np.ndarray) -> np.ndarray:
    """``q_yaw(Z) * q_pitch(Y)`` as (n, 4) (w, x, y, z)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    return np.stack([cy * cp, -sy * sp, cy * sp, sy * cp], axis=-1)


def _quat_yaw_roll(yaw: float, roll: float) -> np.ndarray:
    """``q_yaw(Z) * q_roll(X)`` (4,)."""
    cy, sy, cr, sr = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    return np.array([cy * cr, cy * sr, sy * sr, sy * cr])


def _body_points(subject: Subject) -> dict[str, dict[str, np.ndarray]]:
    """``pos_b`` offsets: the leg from the link lengths, the rest a scaled generic body."""
    L1, L2 = subject.upper_leg_m, subject.lower_leg_m
    k = (L1 + L2) / 0.83
    w = HIP_HALF_WIDTH_M
    p = {s: {} for s in mw.SEGMENTS}
    p["Pelvis"] = {"pHipOrigin": (0, 0, 0), "jL5S1": (0, 0, 0.11 * k), "jRightHip": (0, -w, 0), "jLeftHip": (0, w, 0)}
    spine = (("L5", "jL5S1", "jL4L3", 0.09), ("L3", "jL4L3", "jL1T12", 0.085), ("T12", "jL1T12", "jT9T8", 0.085),
             ("T8", "jT9T8", "jT1C7", 0.12), ("Neck", "jT1C7", "jC1Head", 0.087))  # fmt: skip
    for seg, base, top, length in spine:
        p[seg] = {base: (0, 0, 0), top: (0, 0, length * k)}
    p["T8"].update({"jRightT4Shoulder": (0, -0.03 * k, 0.07 * k), "jLeftT4Shoulder": (0, 0.03 * k, 0.07 * k)})
    p["Head"] = {"jC1Head": (0, 0, 0), "pTopOfHead": (0, 0, 0.17 * k)}
    for side, sgn in (("Right", -1.0), ("Left", 1.0)):
        arm = ((f"{side}Shoulder", f"j{side}T4Shoulder", f"j{side}Shoulder", 0.14),
               (f"{side}UpperArm", f"j{side}Shoulder", f"j{side}Elbow", 0.27),
               (f"{side}ForeArm", f"j{side}Elbow", f"j{side}Wrist", 0.22))  # fmt: skip
        for seg, base, top, length in arm:
            p[seg] = {base: (0, 0, 0), top: (0, sgn * length * k, 0)}
        p[f"{side}Hand"] = {f"j{side}Wrist": (0, 0, 0), f"p{side}TopOfHand": (0, sgn * 0.08 * k, 0)}
        p[f"{side}UpperLeg"] = {f"j{side}Hip": (0, 0, 0), f"j{side}Knee": (0, 0, -L1)}
        p[f"{side}LowerLeg"] = {f"j{side}Knee": (0, 0, 0), f"j{side}Ankle": (0, 0, -L2)}
        p[f"{side}Foot"] = {f"j{side}Ankle": (0, 0, 0), f"j{side}BallFoot": (0.15 * k, 0, -0.07 * k),
                            f"p{side}HeelFoot": (-0.036 * k, 0, -ANKLE_HEIGHT_M)}  # fmt: skip
        p[f"{side}Toe"] = {f"j{side}BallFoot": (0, 0, 0), f"p{side}Toe": (0.05 * k, 0, -0.01 * k)}
    return {s: {lab: np.asarray(v, float) for lab, v in pts.items()} for s, pts in p.items()}


def _rotate_z(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    out = v.copy()
    out[..., 0], out[..., 1] = c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]
    return out


def mvnx_frames(trial: SimulatedTrial, *, heading_deg: float = 0.0, contacts: bool = True,
                noise_sd: float = 0.0, seed: int = 0) -> tuple[mw.MvnxHeader, mw.MvnxFrames]:  # fmt: skip
    """Segment kinematics of a trial for :func:`gaitcli.io.mvnx_writer.write_mvnx`.

    Sagittal forward kinematics of both legs (ankle and toe joints fixed at 0, so
    the feet turn with the shanks), pelvis moving at :func:`walking_speed` along
    the heading (yaw about Z; segment X forward, Y left, Z up) and up the slope
    of end-effector constraints; pelvis height keeps the ankle of a leg in heel
    contact ``ANKLE_HEIGHT_M`` above the ground (the higher requirement of the
    legs in contact, interpolated through frames without contact, smoothed over
    0.1 s; toe contact for a leg with no heel contact).  Joint angles: hip and knee flexion of both legs, zeros elsewhere.
    ``noise_sd`` adds Gaussian noise of that SD in degrees to every joint angle
    and of ``noise_sd`` mm to every position.
    """
    n, rate = trial.n_frames, trial.rate_hz
    L1, L2 = trial.subject.upper_leg_m, trial.subject.lower_leg_m
    yaw = math.radians(heading_deg)
    seg = {s: i for i, s in enumerate(mw.SEGMENTS)}
    points = _body_points(trial.subject)
    contact = trial_contacts(trial)
    # pelvis trajectory
    t = trial.left.time_s
    forward = trial.walking_speed_m_s * t
    need = []
    for s, col in ((trial.left, 0), (trial.right, 2)):
        r2 = foot_position(s.x, L1, L2)[:, 1]
        col += 0 if contact[:, col].any() else 1  # a leg that never sets its heel down stands on its toes
        need.append(np.where(contact[:, col] == 1, ANKLE_HEIGHT_M - r2, np.nan))
    z = np.fmax(need[0], need[1])
    ok = np.isfinite(z)
    z = np.interp(np.arange(n), np.flatnonzero(ok), z[ok])
    win = max(1, int(round(0.1 * rate)))
    z = np.convolve(np.pad(z, (win // 2, win - 1 - win // 2), mode="edge"), np.ones(win) / win, mode="valid")
    z = z + forward * math.tan(math.radians(trial.constraints["slope_deg"]))
    pelvis = np.stack([forward, np.zeros(n), z], axis=-1)
    pelvis = _rotate_z(pelvis, yaw)
    pos = np.zeros((n, len(mw.SEGMENTS), 3))
    ori = np.zeros((n, len(mw.SEGMENTS), 4))
    # upper body rigid on the pelvis, arms hanging
    up_ori = _quat_yaw_pitch(yaw, np.zeros(1))[0]
    chain_z = 0.0
    for s in ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head"):
        pos[:, seg[s]] = pelvis + _rotate_z(np.array([0.0, 0.0, chain_z]), yaw)
        ori[:, seg[s]] = up_ori
        tops = [v for lab, v in points[s].items() if lab.startswith("j") and v[2] > 0 and v[1] == 0]
        chain_z += tops[0][2] if tops else 0.0
    t8 = pos[0, seg["T8"]] - pelvis[0]
    for side, sgn in (("Right", 1.0), ("Left", -1.0)):
        base = t8 + _rotate_z(points["T8"][f"j{side}T4Shoulder"], yaw)
        sh = base + _rotate_z(points[f"{side}Shoulder"][f"j{side}Shoulder"], yaw)
        pos[:, seg[f"{side}Shoulder"]] = pelvis + base
        ori[:, seg[f"{side}Shoulder"]] = up_ori
        arm_q = _quat_yaw_roll(yaw, sgn * math.pi / 2)  # lateral arm segments turned to hang down
        z_acc = sh.copy()
        for part, top in (("UpperArm", "Elbow"), ("ForeArm", "Wrist"), ("Hand", None)):
            pos[:, seg[f"{side}{part}"]] = pelvis + z_acc
            ori[:, seg[f"{side}{part}"]] = arm_q
            if top:
                z_acc = z_acc + np.array([0.0, 0.0, -abs(points[f"{side}{part}"][f"j{side}{top}"][1])])
    # legs
    angles = np.zeros((n, len(mw.JOINTS), 3))
    joints = list(mw.JOINTS)
    for s, side in ((trial.left, "Left"), (trial.right, "Right")):
        hip = pelvis + _rotate_z(points["Pelvis"][f"j{side}Hip"], yaw)
        q1, q12 = s.x[:, 0], s.x[:, 0] + s.x[:, 1]
        knee = hip + _rotate_z(np.stack([L1 * np.cos(q1), np.zeros(n), L1 * np.sin(q1)], axis=-1), yaw)
        ankle = knee + _rotate_z(np.stack([L2 * np.cos(q12), np.zeros(n), L2 * np.sin(q12)], axis=-1), yaw)
        # pitch about Y: thigh -hip_flexion, shank/foot/toe (knee - hip) flexion
        thigh_pitch, shank_pitch = -(q1 + math.pi / 2), -(q12 + math.pi / 2)
        ball = points[f"{side}Foot"][f"j{side}BallFoot"]
        cp, sp = np.cos(shank_pitch), np.sin(shank_pitch)
        ball_w = np.stack([cp * ball[0] + sp * ball[2], np.zeros(n), -sp * ball[0] + cp * ball[2]], axis=-1)
        for part, p_, pitch in (("UpperLeg", hip, thigh_pitch), ("LowerLeg", knee, shank_pitch),
                                ("Foot", ankle, shank_pitch), ("Toe", ankle + _rotate_z(ball_w, yaw), shank_pitch)):  # fmt: skip
            pos[:, seg[f"{side}{part}"]] = p_
            ori[:, seg[f"{side}{part}"]] = _quat_yaw_pitch(yaw, pitch)
        angles[:, joints.index(f"j{side}Hip"), 2] = s.hip_flexion_deg
        angles[:, joints.index(f"j{side}Knee"), 2] = s.knee_flexion_deg
    com = pelvis + _rotate_z(np.array([0.0, 0.0, 0.1 * (L1 + L2) / 0.83]), yaw)
    if noise_sd > 0.0:
        rng = np.random.default_rng([seed, 2])
        angles = angles + rng.normal(0.0, noise_sd, angles.shape)
        pos = pos + rng.normal(0.0, noise_sd * 1e-3, pos.shape)
    tpose_pos = pos[0].copy() - pelvis[0] + np.array([0.0, 0.0, L1 + L2 + ANKLE_HEIGHT_M])
    tpose_ori = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (len(mw.SEGMENTS), 1))
    header = mw.MvnxHeader(
        subject_label=trial.subject.label, frame_rate_hz=rate, points=points,
        original_filename=f"{trial.name}.mvn",
        comment=f"gaitcli simulated walker: policy {trial.policy['name']}, constraints {trial.constraints['type']}",
    )  # fmt: skip
    frames = mw.MvnxFrames(
        orientation=ori, position=pos, joint_angle=angles, center_of_mass=com,
        foot_contacts=contact if contacts else None, tpose_orientation=tpose_ori, tpose_position=tpose_pos,
    )  # fmt: skip
    return header, frames


# --------------------------------------------------------------------------- files


def truth_dict(trial: SimulatedTrial) -> dict:
    """The ground truth of a trial as plain JSON types (see :func:`write_trial`)."""

    def side(s: SideTrajectory) -> dict:
        out = {
            "heel_strike_frames": s.heel_strike_frames.tolist(),
            "heel_strike_times_s": np.round(s.heel_strike_frames / trial.rate_hz, 6).tolist(),
            "toe_off_frames": s.toe_off_frames.tolist(),
            "phase2_frames": s.phase2_frames.tolist(),
            "phase3_frames": s.phase3_frames.tolist(),
            "ground_height_m": s.ground_height_m,
            "phase": s.phase.astype(int).tolist(),
            "u_ns": np.round(s.u_ns, 9).tolist(),
        }
        if trial.constraints["type"] == "end-effector":
            out["A"] = np.round(s.A[:, 0, :], 9).tolist()
        return out

    out = {
        "format": "gaitcli-simulation-truth/1",
        "trial": trial.name,
        "subject": trial.subject.label,
        "link_lengths_m": [trial.subject.upper_leg_m, trial.subject.lower_leg_m],
        "cadence_spm": trial.cadence_spm,
        "rate_hz": trial.rate_hz,
        "n_frames": trial.n_frames,
        "n_cycles": trial.n_cycles,
        "policy": trial.policy,
        "constraints": trial.constraints,
        "omega_per_s": trial.omega,
        "phase_gain": list(trial.phase_gain),
        "design": trial.design,
        "walking_speed_m_s": trial.walking_speed_m_s,
        "seed": trial.seed,
        "right_shift_frames": trial.right_shift_frames,
        "units": {"x": "rad", "u_ns": "rad/s", "A": "rows of the constraint matrix (1, 2) per frame"},
        "left": side(trial.left),
        "right": side(trial.right),
    }
    if trial.pattern is not None:
        out["pattern"] = trial.pattern
        for key in ("left", "right"):  # the cycle starts at the first contact, heel or toe
            out[key]["initial_contact_frames"] = out[key]["heel_strike_frames"]
    return out


def write_trial(
    trial: SimulatedTrial,
    path: str | Path,
    *,
    contacts: bool = True,
    noise_sd: float = 0.0,
    heading_deg: float = 0.0,
) -> tuple[Path, Path]:
    """Write ``<trial>.mvnx[.gz]`` and its ground truth ``<trial>.truth.json[.gz]``.

    The truth is gzip-compressed exactly when the MVNX file is.  Its keys:
    ``policy`` (name and parameters), ``constraints`` (type, slope, ``A_k`` or
    ``n_k``), per side ``phase`` (per frame, 1..3), ``u_ns`` (per frame ``N pi(x)``,
    rad/s), ``A`` (per frame, end-effector constraints only), ``heel_strike_frames``
    and ``_times_s``, ``toe_off_frames``, ``phase2_frames``, ``phase3_frames``;
    ``link_lengths_m``, ``cadence_spm``, ``omega_per_s``, ``walking_speed_m_s``,
    ``seed``.  Same trial and options -> same bytes.
    """
    path = Path(path)
    header, frames = mvnx_frames(trial, heading_deg=heading_deg, contacts=contacts, noise_sd=noise_sd,
                                 seed=trial.seed)  # fmt: skip
    mw.write_mvnx(path, header, frames)
    gz = path.name.endswith(".gz")
    stem = path.name[: -len(".mvnx.gz")] if gz else path.name.removesuffix(".mvnx")
    truth_path = path.with_name(stem + (".truth.json.gz" if gz else ".truth.json"))
    truth = truth_dict(trial)
    truth.update({"contacts_written": contacts, "noise_sd_deg": noise_sd, "heading_deg": heading_deg})
    data = json.dumps(truth, separators=(",", ":")).encode()
    with atomic_path(truth_path) as tmp:
        tmp.write_bytes(gzip.compress(data, mtime=0) if gz else data)
    return path, truth_path


def simulate_dataset(
    outdir: str | Path,
    *,
    subjects: Sequence[str | Subject] | None = None,
    cadences: Sequence[float] = CADENCES_SPM,
    n_cycles: int = 20,
    policy: str = "linear",
    constraints: str = "joint",
    slope_deg: float = 0.0,
    contacts: bool = True,
    noise_sd: float = 0.0,
    seed: int = 0,
    gz: bool = False,
    progress: Callable[[int, int], None] | None = None,
    pattern: Pattern = HEALTHY,
) -> list[Path]:
    """Simulate and write ``OUTDIR/<subject>/<subject>_c<cadence>.mvnx`` for every pair.

    Parameters
    ----------
    outdir : str or Path
        Created if missing; the subject of a trial is its parent directory name.
    subjects : sequence of str or Subject, optional
        Table VI labels or :class:`Subject` objects (default all seven of Table VI).
    cadences : sequence of float
        Steps per minute.
    n_cycles : int
        Complete left cycles per trial (``--cycles``).
    policy : {"linear", "limit-cycle", "sinusoid"}
    constraints : {"joint", "end-effector"}
    slope_deg : float
        Slope of end-effector constraints (``--slope``).
    contacts : bool
        Write ``footContacts`` (``--no-contacts`` omits them, as MVNX 3 exports).
    noise_sd : float
        Measurement noise SD in degrees (positions: the same number in mm).
    seed : int
        Trial ``j`` (subject-major order) uses seed ``seed * 1000 + j``.
    gz : bool
        Write ``.mvnx.gz`` and ``.truth.json.gz``.
    progress : callable(done, total), optional
        Called after each trial is written.
    pattern : Pattern
        Gait pattern (:mod:`gaitcli.sim_patterns`, ``--pattern``/``--severity``);
        the healthy walker by default.  ``slow`` changes the cadences (and so the
        trial names).

    Returns
    -------
    list of Path
        The MVNX files written, in subject-major order.
    """
    if subjects is None:
        cohort = subject_cohort()
    else:
        cohort = tuple(s if isinstance(s, Subject) else subject_cohort([s])[0] for s in subjects)
    if noise_sd < 0:
        raise GaitUsageError(f"--noise must be >= 0, got {noise_sd}")
    specs = [(s, float(c), seed * 1000 + j) for j, (s, c) in enumerate((s, c) for s in cohort for c in cadences)]
    trials = _simulate_batch(specs, n_cycles=n_cycles, policy=make_policy(policy),
                             constraints=make_constraints(constraints, slope_deg), rate_hz=120.0, design=DESIGN,
                             pattern=pattern)  # fmt: skip
    outdir = Path(outdir)
    paths = []
    for done, trial in enumerate(trials, start=1):
        target = outdir / trial.subject.label / (trial.name + (".mvnx.gz" if gz else ".mvnx"))
        paths.append(write_trial(trial, target, contacts=contacts, noise_sd=noise_sd)[0])
        if progress is not None:
            progress(done, len(trials))
    return paths
