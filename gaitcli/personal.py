"""A personal healthy reference: how this patient would walk if healthy, at their own task (issue #22).

The paper models each phase's action as ``u = A^+ b + N pi(x)`` (Eqs. 1-2):
a task-space part fixed by the constraint ``A`` and task ``b``, and a
nullspace part from the policy ``pi``.  Its Sec. 7 names as future work keeping
the patient's own task and replacing only the policy by the healthy reference
``pi_ref``.  This module does that, phase by phase:

1. Phase k has the constraint ``a_k`` (one unit row, d = 2,
   ``N_k = I - a_k^T a_k``): the healthy cohort's constraint of the phase,
   the same one scoring uses (:class:`gaitcli.identifiability.CohortConstraint`;
   a patient's own Step 1 and Eq. (10) cannot identify it from one walking
   speed, see docs/validation.md "Clinical validity").  The patient's
   task-space part is ``u_ts = A^+ b = a_k^T (a_k . u)`` (Eq. 1, unit row):
   ``b = a_k . u``.
2. ``b`` is carried along the phase as **each cycle's own** ``b(t)`` on the
   observed time grid, not as a mean over cycles against phase progress ``s``:
   a cycle's task (its speed and step length that cycle) is what the patient
   did, and a mean over cycles would blend strides of different length and
   stretch each cycle's phase to a common duration.  On the RK4 step from frame
   ``j`` to ``j + 1`` the task is held at ``b_j = a_k . (x_{j+1} - x_j) / dt``,
   the observed increment rather than the smoothed derivative (whose
   Savitzky-Golay attenuation would otherwise shrink the task).  Since
   ``a_k . N_k = 0``, ``a_k . x`` of the personal trajectory then equals the
   patient's exactly and only the nullspace coordinate differs.  The mean over
   cycles enters only the summary curves.
3. Each phase of each cycle is integrated, ``x' = a_k b(t) + N_k pi_ref(x)``,
   by classical RK4 on the observed time grid from the **patient's state at the
   start of that phase**.  Restarting every phase (rather than carrying the
   state from initial contact through the cycle) attributes a difference to the
   phase where it arises and keeps a stance difference from showing up again
   as a swing difference; the first phase starts at initial contact, so phase 1
   is the issue's "from initial contact".  The result is the personal healthy
   trajectory of hip and knee per cycle.

Outputs (:class:`PersonalReference`, the optional ``personal`` block of a
score row): per phase the RMS and the mean (sign: + = patient more flexed)
of patient minus personal healthy hip and knee flexion, deg; the mean
personal curve over the normalised cycle; for contrast, the per-phase RMS of
the patient's curves from the cohort's average template (the model's mean
curve, at the cohort's speed); the difference at the **end of each phase**
(the last frame before the next restart, mean over cycles), which for the
Table II phases is at the key events: phase 1 ends at the end of stance (hip
extension), phase 2 at the peak knee flexion of swing; and a plain-words
sentence of the largest difference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from gaitcli.kinematics import flexion_from_state
from gaitcli.samples import Samples, cycle_curves

if TYPE_CHECKING:
    import pandas as pd

Policy = Callable[[np.ndarray], np.ndarray]
#: Decimals of the degree values in a score row (the report's sentence prints exactly these).
DECIMALS = 1
#: Below this difference (deg) the sentence says the patient moves as a healthy walker would.
SAME_DEG = 1.0
#: A phase whose personal trajectory goes further than this many RBF widths of ``pi_ref`` from every
#: centre is *extrapolated* (the policy is used where no training state was): on the simulated runs of
#: ``benchmarks/personal_validation.py`` every trajectory within 2 deg of the truth stayed within 0.38
#: widths, and every one that ran away (13-770 deg RMS) went 1.6-98 widths out.
EXTRAPOLATED_WIDTHS = 1.0


def _runs(phase: np.ndarray, cycle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start index and length of every maximal run of one (cycle, phase) in sample order."""
    change = np.flatnonzero((np.diff(phase) != 0) | (np.diff(cycle) != 0)) + 1
    starts = np.concatenate([[0], change]) if phase.size else np.empty(0, int)
    ends = np.concatenate([change, [phase.size]]) if phase.size else np.empty(0, int)
    return starts.astype(int), (ends - starts).astype(int)


def personal_trajectory(samples: Samples, rows: dict[int, np.ndarray], policy: Policy, dt: float, *,
                        restart: bool = True) -> np.ndarray:
    """Integrate ``x' = a_k b(t) + N_k pi_ref(x)`` through the cycles (RK4).

    Parameters
    ----------
    samples : Samples
        One subject and side, the frames of a cycle in time order.
    rows : dict of int to ndarray (d,)
        Constraint row ``a_k`` per phase, normalised here.
    policy : callable
        ``pi_ref``, (n, d) to (n, d).
    dt : float
        Frame interval, s.
    restart : bool
        Start every phase from the patient's state (default); False: start
        only each cycle, at initial contact, carrying the state across phases.

    Returns
    -------
    ndarray (n, d)
        The personal healthy state at every sample, equal to ``samples.X`` at
        every start.  On the step from frame ``j`` to ``j + 1`` (phase k of
        frame j) the task is the constant ``b_j = a_k . (x_{j+1} - x_j) / dt``.
    """
    X = samples.X
    out = np.empty_like(X)
    starts, lengths = _runs(samples.phase if restart else np.zeros_like(samples.phase), samples.cycle)
    if starts.size == 0:
        return out
    d = X.shape[1]
    keys = sorted(rows)
    A = np.stack([np.asarray(rows[k], float) for k in keys])
    A = A / np.linalg.norm(A, axis=1, keepdims=True)  # (P, d)
    Nk = np.eye(d)[None] - A[:, :, None] * A[:, None, :]  # N_k = I - a_k^T a_k
    L = int(lengths.max())
    steps = np.arange(L)
    idx = starts[:, None] + np.minimum(steps[None, :], lengths[:, None] - 1)  # padded with the run's last frame
    which = np.searchsorted(keys, samples.phase[idx[:, :-1]])  # phase of the step's first frame, (S, L-1)
    a, N = A[which], Nk[which]  # (S, L-1, d), (S, L-1, d, d)
    Xr = X[idx]
    b = np.einsum("sld,sld->sl", a, Xr[:, 1:] - Xr[:, :-1]) / dt  # b_j = a_k . dx / dt

    x = Xr[:, 0].copy()
    traj = np.empty((starts.size, L, d))
    traj[:, 0] = x
    for j in range(L - 1):
        aj, Nj, bj = a[:, j], N[:, j], b[:, j, None]

        def f(y: np.ndarray) -> np.ndarray:
            return aj * bj + np.einsum("sij,sj->si", Nj, policy(y))

        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj[:, j + 1] = x
    valid = steps[None, :] < lengths[:, None]
    out[idx[valid]] = traj[valid]
    return out


def _per_phase_rms(diff: np.ndarray, phase: np.ndarray, phases: tuple[int, ...]) -> tuple[tuple[float, float], ...]:
    return tuple(tuple(float(v) for v in np.sqrt((diff[phase == k] ** 2).mean(axis=0))) for k in phases)


def template_rms(curves: np.ndarray, starts_pct: np.ndarray, template: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Per-phase RMS (deg) of cycle curves (c, P, 2) from an average template (P, 2).

    A point of a cycle's normalised curve belongs to phase k from that cycle's
    start of k (``starts_pct``, (c, K)) to the next start.
    """
    pct = np.linspace(0.0, 100.0, curves.shape[1])
    K = starts_pct.shape[1]
    label = np.ones(curves.shape[:2], int)
    for k in range(2, K + 1):
        label[pct[None, :] >= starts_pct[:, k - 1:k]] = k
    diff = curves - template[None]
    return tuple(tuple(float(v) for v in np.sqrt((diff[label == k] ** 2).mean(axis=0))) for k in range(1, K + 1))


@dataclass(frozen=True, eq=False)
class PersonalReference:
    """The personal healthy reference of one subject and side (the ``personal`` block of a score row).

    Attributes
    ----------
    phases : tuple of int
    rms_deg : tuple of (float, float)
        Per phase, RMS of patient minus personal healthy (hip, knee) flexion, deg.
    mean_diff_deg : tuple of (float, float)
        Per phase, mean of patient minus personal healthy (hip, knee) flexion,
        deg: its sign says whether the patient flexes more (+) or less (-).
    end_diff_deg : tuple of (float, float)
        Per phase, patient minus personal healthy (hip, knee) flexion at the
        phase's last frame, mean over cycles, deg (Table II: end of stance,
        peak knee flexion in swing, end of swing).
    template_rms_deg : tuple of (float, float)
        Per phase, RMS of the patient's curves from the cohort's average curve, deg (contrast).
    extrapolated : tuple of int
        Phases whose personal trajectory left the states ``pi_ref`` was learnt on
        (:data:`EXTRAPOLATED_WIDTHS`); their numbers stay in the row, the sentence leaves them out.
    curve_deg : ndarray (P, 2)
        Mean personal healthy hip and knee flexion over the normalised cycle.
    """

    phases: tuple[int, ...]
    rms_deg: tuple[tuple[float, float], ...]
    mean_diff_deg: tuple[tuple[float, float], ...]
    end_diff_deg: tuple[tuple[float, float], ...]
    template_rms_deg: tuple[tuple[float, float], ...]
    curve_deg: np.ndarray
    extrapolated: tuple[int, ...] = ()

    def largest(self) -> tuple[int, int] | None:
        """(phase index, joint index) of the largest rounded RMS difference outside the extrapolated phases."""
        rms = np.round(np.asarray(self.rms_deg, float), DECIMALS)
        rms[[k in self.extrapolated for k in self.phases]] = -1.0
        if rms.max() < 0:
            return None
        i, j = np.unravel_index(int(np.argmax(rms)), rms.shape)
        return int(i), int(j)

    def sentence(self) -> str:
        """The plain-words summary of the largest difference; its numbers are the rounded values of the row."""
        best = self.largest()
        if best is None:
            return ("In every phase the personal healthy trajectory leaves the postures the healthy reference was "
                    "learnt on, so no difference is given in words; record the healthy reference over a wider "
                    "range of walking.")
        i, j = best
        left_out = "".join(f"; phase {k} left out: outside the postures of the healthy reference"
                           for k in self.extrapolated)
        joint = ("hip", "knee")[j]
        rms = round(float(self.rms_deg[i][j]), DECIMALS)
        mean = round(float(self.mean_diff_deg[i][j]), DECIMALS)
        if rms < SAME_DEG:
            return ("In every phase hip and knee move within "
                    f"{SAME_DEG:.{DECIMALS}f} deg RMS of how a healthy walker would at this speed and step"
                    f"{left_out}.")
        how = (f"{abs(mean):.{DECIMALS}f} deg {'more' if mean > 0 else 'less'} flexed on average"
               if abs(mean) >= SAME_DEG else "as flexed on average but with a different shape")
        end = round(float(self.end_diff_deg[i][j]), DECIMALS)
        at_end = (f"{abs(end):.{DECIMALS}f} deg {'more' if end > 0 else 'less'} flexed at the end of the phase"
                  if abs(end) >= SAME_DEG else "about as flexed at the end of the phase")
        return (f"In phase {self.phases[i]} the {joint} is {how} than a healthy walker's would be at this speed "
                f"and step, and {at_end} ({rms:.{DECIMALS}f} deg RMS difference{left_out}).")

    def to_json(self) -> dict:
        def pairs(v):
            return [[round(float(h), DECIMALS), round(float(k), DECIMALS)] for h, k in v]

        return {
            "phases": list(self.phases),
            "rms_deg": pairs(self.rms_deg),
            "mean_diff_deg": pairs(self.mean_diff_deg),
            "end_diff_deg": pairs(self.end_diff_deg),
            "template_rms_deg": pairs(self.template_rms_deg),
            "curve_deg": [[round(float(v), 3) for v in self.curve_deg[:, j]] for j in range(2)],
            "extrapolated": list(self.extrapolated),
            "sentence": self.sentence(),
        }

    @classmethod
    def from_json(cls, d: dict) -> "PersonalReference":
        """Inverse of :meth:`to_json` (raises KeyError/TypeError/ValueError on a malformed block)."""
        k = len(d["phases"])

        def pairs(key):
            v = tuple((float(h), float(kn)) for h, kn in d[key])
            if len(v) != k:
                raise ValueError(f"{len(v)} {key} values for {k} phases")
            return v

        curve = np.asarray(d["curve_deg"], float).T
        if curve.ndim != 2 or curve.shape[1] != 2:
            raise ValueError("curve_deg must be [hip values, knee values]")
        out = cls(tuple(int(p) for p in d["phases"]), pairs("rms_deg"), pairs("mean_diff_deg"),
                  pairs("end_diff_deg"), pairs("template_rms_deg"), curve,
                  tuple(int(p) for p in d.get("extrapolated", [])))
        if d.get("sentence", out.sentence()) != out.sentence():
            raise ValueError("sentence does not match the numbers of the block")
        return out


def personal_reference(samples: Samples, constraints: dict, policy: Policy, template: np.ndarray, rate_hz: float,
                       n_points: int = 101, basis=None) -> tuple[PersonalReference, np.ndarray]:
    """The personal reference of one subject and side (module docstring).

    Parameters
    ----------
    samples : Samples
        The scored samples (one subject and side).
    constraints : dict of int to CohortConstraint
        The cohort constraint of every phase of ``samples`` (``ReferenceModel.constraint_``).
    policy : callable
        ``pi_ref``.
    template : ndarray (n_points, 2)
        The cohort's mean hip/knee curve (``ReferenceModel.curves_["mean"]``).
    rate_hz : float
        Frame rate of the recordings.
    basis : RBFBasis, optional
        ``pi_ref``'s basis (``model.policy_.basis_``): phases whose trajectory goes
        further than :data:`EXTRAPOLATED_WIDTHS` from its centres are flagged.

    Returns
    -------
    PersonalReference
    ndarray (n, 2)
        The personal healthy state at every sample.
    """
    phases = tuple(sorted(int(k) for k in np.unique(samples.phase)))
    rows = {k: constraints[k].A[0] for k in phases}
    Xp = personal_trajectory(samples, rows, policy, 1.0 / rate_hz)
    hip, knee = flexion_from_state(samples.X)
    hip_p, knee_p = flexion_from_state(Xp)
    diff = np.column_stack([hip - hip_p, knee - knee_p])
    own, starts = cycle_curves(samples, n_points)
    mine, _ = cycle_curves(Samples(Xp, samples.U, samples.subject, samples.side, samples.phase, samples.cycle,
                                   samples.subjects), n_points)
    last = np.r_[(np.diff(samples.phase) != 0) | (np.diff(samples.cycle) != 0), True]  # a phase's last frame
    ref = PersonalReference(
        phases, _per_phase_rms(diff, samples.phase, phases),
        tuple(tuple(float(v) for v in diff[samples.phase == k].mean(axis=0)) for k in phases),
        tuple(tuple(float(v) for v in diff[last & (samples.phase == k)].mean(axis=0)) for k in phases),
        template_rms(own, starts, np.asarray(template, float)), mine.mean(axis=0),
        () if basis is None else _extrapolated(Xp, samples.phase, phases, basis))
    return ref, Xp


def _extrapolated(Xp: np.ndarray, phase: np.ndarray, phases: tuple[int, ...], basis) -> tuple[int, ...]:
    """Phases whose states go further than :data:`EXTRAPOLATED_WIDTHS` RBF widths from every centre."""
    d2 = ((Xp[:, None, :] - np.asarray(basis.centres)[None]) ** 2).sum(axis=-1).min(axis=1)
    far = np.sqrt(d2 / basis.sigma2) > EXTRAPOLATED_WIDTHS
    return tuple(k for k in phases if far[phase == k].any())


#: Columns of ``gait personal``: one row per frame of an accepted cycle.
TRAJECTORY_COLUMNS = ("subject", "side", "file", "cycle", "frame", "phase", "hip_deg", "knee_deg",
                      "personal_hip_deg", "personal_knee_deg")


def trajectory_table(model, legs, min_cycles: int) -> tuple["pd.DataFrame", list[str]]:
    """The personal healthy trajectories of every subject and side in ``legs`` (``gait personal``).

    Parameters
    ----------
    model : gaitcli.model.ReferenceModel
    legs : list of gaitcli.pipeline.LegCycles
        Analysed with the model's pipeline; legs of sides the model was not
        trained for are ignored.
    min_cycles : int
        Accepted cycles each phase needs (as scoring).

    Returns
    -------
    DataFrame
        :data:`TRAJECTORY_COLUMNS`; ``frame`` is the frame number in the file.
    list of str
        Why a subject and side was left out, one line each.

    Raises
    ------
    GaitDataError
        Recordings of one subject and side at different frame rates.
    """
    import pandas as pd

    from gaitcli.errors import GaitDataError
    from gaitcli.samples import collect_samples

    sides = ("left", "right") if model.side == "both" else (model.side,)
    groups: dict[tuple[str, str], list] = {}
    for lc in legs:
        if lc.leg.side in sides:
            groups.setdefault((lc.item.subject, lc.leg.side), []).append(lc)
    parts, skipped = [], []
    for (subject, side), members in sorted(groups.items()):
        samples = collect_samples(members)
        counts = [len(set(samples.cycle[samples.phase == k])) for k in range(1, model.n_phases_ + 1)]
        if min(counts) < min_cycles:
            skipped.append(f"subject {subject!r} {side}: {min(counts)} accepted cycles in a phase; "
                           f"at least {min_cycles} needed")
            continue
        rates = {lc.leg.rate_hz for lc in members if lc.phased}
        if len(rates) != 1:
            raise GaitDataError(f"subject {subject!r} {side}: recordings at frame rates {sorted(rates)} Hz; "
                                "expected one rate per subject and side", file=str(members[0].item.path))
        _, Xp = personal_reference(samples, model.constraint_, model.policy_.predict, np.asarray(model.curves_["mean"]),
                                   rates.pop())
        files, frames = [], []
        for lc in members:  # the order and frames of collect_samples
            for pc in lc.phased:
                sl = pc.cycle.frames
                files.append(np.full(sl.stop - sl.start, str(lc.item.path), dtype=object))
                frames.append(np.arange(sl.start, sl.stop))
        hip, knee = flexion_from_state(samples.X)
        hip_p, knee_p = flexion_from_state(Xp)
        parts.append(pd.DataFrame({
            "subject": subject, "side": side, "file": np.concatenate(files), "cycle": samples.cycle,
            "frame": np.concatenate(frames), "phase": samples.phase, "hip_deg": hip, "knee_deg": knee,
            "personal_hip_deg": hip_p, "personal_knee_deg": knee_p,
        }))
    table = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(TRAJECTORY_COLUMNS))
    return table, skipped
