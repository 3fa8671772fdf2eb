"""The online session of ``gait live``: datagrams in, one scored row per completed gait cycle out.

Data flow: datagram -> :func:`~gaitcli.stream._protocol.parse_datagram` ->
:class:`~gaitcli.stream._assemble.FrameAssembler` (avatar, reassembly,
reordering, lost frames) -> :class:`~gaitcli.stream._buffer.FrameBuffer` (lost
joint angles' flexion from the pose, short gaps filled, bounded history, spool
for ``--record``) -> every ``step_s`` of
stream time the pipeline of ``gait score`` (:mod:`gaitcli.stream._pipeline`) on
the history window: events, cycles, phases.  A cycle is complete once the
stream has run ``lookahead_s`` past its closing heel strike (Zeni's peak and
its low-pass filter are then settled); its samples join the leg's last
``window`` cycles, which are scored as ``gait score`` scores, unless what its lost
frames may have taken is too much to score it: a frame lost at a sharp turn of the hip
or knee (``max_turn_deg``), or events that move when the lost segment positions are
read another way (``max_event_effect``); then it is not assessable and its row says why.
At the end of the stream
the last window is analysed up to the final frame, as ``gait score`` analyses a
file up to its end, so with ``window = 0`` (all cycles) the final score of each
leg is the score ``gait score`` gives the recorded frames.

Everything is driven by frame counts, never by the wall clock, so the rows are
the same whatever the replay speed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from gaitcli.errors import GaitError
from gaitcli.io.mvnx_writer import SEGMENTS
from gaitcli.kinematics import FLEXION
from gaitcli.kinematics import JOINTS as LEG_JOINTS
from gaitcli.recording import LEG_SEGMENTS, Recording, RecordingMeta
from gaitcli.stream import _pipeline as pipe
from gaitcli.stream._assemble import FrameAssembler, StreamFrame
from gaitcli.stream._buffer import (
    FILLED_FLEXION, FILLED_POSE, FLEXION_FROM_POSE, FLEXION_ROWS, LEG_SEGMENT_ROWS, FrameBuffer, one_sided_refill,
    turn_distance,
)
from gaitcli.stream._frames import FLEXION_JOINTS, joint_angle_array, pose_arrays
from gaitcli.stream._protocol import parse_datagram

#: Frames held while the rate is estimated (the time codes must span 1 s before that).
MAX_EARLY = 4800
#: Frame rates MVN records at; an estimate within 1 % of one is snapped to it.
MVN_RATES = (24.0, 25.0, 30.0, 50.0, 60.0, 100.0, 120.0, 200.0, 240.0)
#: Score fields of a cycle row, as in ``gait score``'s rows (None until the leg is assessable).
SCORE_FIELDS = ("apd", "apd_ci", "apd_phase", "z", "label", "threshold", "false_alarm_rate", "baselines",
                "constraint_ci_deg", "identifiable")


@dataclass(frozen=True)
class LiveOptions:
    """How a live session reads the stream and when it scores.

    Parameters
    ----------
    avatar : int, default=0
        Character ID to follow.
    window : int, default=0
        Cycles per leg scored after each completed cycle (0 = all so far).
    rate_hz : float or None, default=None
        Stream rate; None estimates it from the header time codes.
    reorder_frames : int, default=8
        Reorder window of the assembler.
    max_gap_s : float, default=0.05
        Longest gap of a channel that is interpolated (longer gaps break cycles).
    max_angles_gap_s : float, default=0.5
        Longest run of frames whose joint angles (type 20) were lost that is
        kept when their hip and knee flexion is known (from the pose): the
        other joints' angles, which the analysis does not use, are bridged with
        straight lines for ``--record``.  At 30 % loss, 7 or more lost type-20
        datagrams in a row otherwise dropped two thirds of the frames lost from
        the analysis (and the cycles across them).
    max_filled : float, default=0.5
        A cycle with a larger share of frames with interpolated hip and knee
        flexion is not assessable.
    max_turn_deg : float, default=3.0
        A cycle is not assessable when, in it or within half a derivative
        window of it, a frame's interpolated hip or knee flexion is further
        than this from where the motion on either side of the gap leads
        (:func:`~gaitcli.stream._buffer.turn_distance`, degrees): a frame lost
        at a sharp turn, which no interpolation restores.
    max_event_effect : float, default=0.1
        A cycle is not assessable when its events, and with them its phases,
        depend on what was lost: the window's interpolated segment positions
        are read from one side of each gap instead
        (:func:`~gaitcli.stream._buffer.one_sided_refill`), the events found
        again, and when that moves a heel strike or the toe-off of the cycle
        and changes the cycle's own APD by more than this share (or leaves no
        such cycle), it is marked.  On the simulated sample data a toe-off in
        a flat trough jumps some 20 frames to the trough's other end, and a
        toe-off 3 frames earlier raised a cycle's APD by 75 %.  ``max_turn_deg`` was
        chosen on the sample data with loss seeds 0-14, this limit on seeds
        0-74 (README "gait live").
    gap_clearance_s : float, default=0.1
        A cycle is not assessable when one of its heel strikes or its toe-off
        lies closer than this to frames lost too long to bridge: the event
        detectors' low-pass filter runs across the jump in frame numbers (a
        step's effect through Zeni's 6 Hz filter falls below 3 % of its peak
        0.1 s away; found on held-out loss seed 20 of the sample data, where a
        heel strike 6 frames after such a gap moved 2 frames).
    lookahead_s : float, default=0.6
        Stream time after a cycle's closing heel strike before it is final.
    step_s : float, default=0.2
        Stream time between two analyses of the history window (each analysis
        runs events, cycles and phases on the whole window: at 0.1 s that was
        half of the stream handling's CPU at 240 Hz; a cycle waits for the next analysis
        after its look-ahead, on average ``step_s / 2``).
    min_stride_share : float, default=0.8
        After a leg's cycle, that leg is not analysed again until its next
        cycle could be final: this share of the shortest of its last three
        cycles after the closing heel strike, plus the look-ahead (a stride
        rarely shortens by a fifth from one to the next; when one does, its
        row waits for the first analysis after that point, and the rows are
        the same either way).  Saves a third to a half of the analyses
        (stream handling at 240 Hz: 3.2 -> 2.6 % of a core in process).
        0 analyses every leg every ``step_s``.
    subject : str, default="live"
    seed : int, default=0
        Seed of the bootstrap and the identifiability measure (as ``gait score --seed``).
    source : str, default="stream"
        Name written as the recording's path and in the rows' ``files``.
    defer_scoring : bool, default=False
        Rows are not scored in :meth:`LiveSession.feed`; they wait for
        :meth:`LiveSession.take_job` / :meth:`~LiveSession.run_job` (a worker
        thread of ``gait live``).  When scoring is slower than walking, the
        cycles that completed meanwhile are scored together: the last row
        carries the window's score, the others point to it.  False scores every
        cycle at once (deterministic rows, whatever the speed).
    """

    avatar: int = 0
    window: int = 0
    rate_hz: float | None = None
    reorder_frames: int = 8
    max_gap_s: float = 0.05
    max_angles_gap_s: float = 0.5
    max_filled: float = 0.5
    max_turn_deg: float = 3.0
    max_event_effect: float = 0.1
    gap_clearance_s: float = 0.1
    lookahead_s: float = 0.6
    step_s: float = 0.2
    min_stride_share: float = 0.8
    subject: str = "live"
    seed: int = 0
    source: str = "stream"
    defer_scoring: bool = False


@dataclass(frozen=True, eq=False)
class ScoreJob:
    """Rows of one leg waiting for the score of the window they end in (``defer_scoring``).

    ``samples`` is the scoring window as the last row left it; ``changed``:
    an accepted cycle joined it with one of the rows.
    """

    side: str
    rows: list
    samples: list
    changed: bool


class _Leg:
    """Per-leg session state: emitted cycles and the scoring window."""

    def __init__(self, window: int):
        self.last_start = -1
        self.strides: deque = deque(maxlen=3)  # frames from heel strike to heel strike of the last cycles
        self.resume_at = -1  # stream frame index before which no new cycle can be final (LiveOptions.min_stride_share)
        self.samples: deque = deque(maxlen=window or None)
        self.starts: deque = deque(maxlen=window or None)  # frame index where each of ``samples`` starts
        self.cycles = 0
        self.accepted = 0
        self.apd_trend: deque = deque(maxlen=60)
        self.last: dict | None = None
        self.pending: list[ScoreJob] = []  # each row waiting for a score, with its window (defer_scoring)
        self.busy = False


class LiveSession:
    """Receive datagrams, rebuild the recording and score each completed cycle.

    Parameters
    ----------
    pipeline : LivePipeline
        From :func:`gaitcli.stream._pipeline.load_pipeline`.
    options : LiveOptions
    spool : binary file, optional
        Receives every final frame (for :func:`gaitcli.stream.write_record`).
    """

    def __init__(self, pipeline: pipe.LivePipeline, options: LiveOptions = LiveOptions(), spool: BinaryIO | None = None):
        self.pipeline = pipeline
        self.options = options
        self.spool = spool
        self.assembler = FrameAssembler(options.avatar, options.reorder_frames)
        self.buffer: FrameBuffer | None = None
        self.rate_hz = options.rate_hz
        self.legs = {side: _Leg(options.window) for side in pipeline.sides}
        self.notes: deque = deque(maxlen=5)
        if pipeline.pipeline.to_dict()["events"]["name"] == "auto":
            self.notes.append("the model detects events with --events auto; a stream has no foot contacts or "
                              "force plates, so initial contacts come from the best kinematic detector the "
                              "stream allows (train with the same detector to match)")
        self.lengths: dict | None = None
        self._early: list[StreamFrame] = []
        self._next_analysis = 0
        self._refilled: dict = {}

    # -- input ------------------------------------------------------------------------------------------
    def feed(self, data: bytes) -> list[dict]:
        """One datagram; returns the rows of the cycles it completed (usually none)."""
        rows = []
        for frame in self.assembler.add(parse_datagram(data)):
            rows += self._frame(frame)
        return rows

    def finish(self) -> list[dict]:
        """End of stream: release and analyse everything left; returns the last rows."""
        rows = []
        for frame in self.assembler.flush():
            rows += self._frame(frame)
        if self.buffer is None and self._early:
            rows += self._start(final=True)
        if self.buffer is not None:
            self.buffer.flush()
            rows += self._analyse(final=True)
        return rows

    # -- frames -----------------------------------------------------------------------------------------
    def _frame(self, frame: StreamFrame) -> list[dict]:
        if self.buffer is None:
            self._early.append(frame)
            return self._start(final=False)
        pos, quat = pose_arrays(frame.pose)
        self.buffer.push(frame.sample, joint_angle_array(frame.angles), pos, quat)
        if self.buffer.total >= self._next_analysis:
            self._next_analysis = self.buffer.total + self._step_frames()
            return self._analyse(final=False)
        return []

    def _start(self, final: bool) -> list[dict]:
        """Fix the rate (given, or estimated from the first second of time codes) and create the buffer."""
        if self.rate_hz is None:
            sample = np.array([f.sample for f in self._early], dtype=np.float64)
            time_ms = np.array([f.time_ms for f in self._early], dtype=np.float64)
            if np.ptp(time_ms) < 1000 and not final and len(self._early) < MAX_EARLY:
                return []
            self.rate_hz = estimate_rate(sample, time_ms)
            if self.rate_hz is None:
                self.notes.append("cannot estimate the frame rate from the time codes; use --rate")
                self._early.clear()
                return []
        for attr, what in (("pose", "segment pose (type 02, Position + Orientation (Quaternion))"),
                           ("angles", "joint angles (type 20, Joint Angles)")):
            if all(getattr(f, attr) is None for f in self._early):
                self.notes.append(f"the stream carries no {what}; enable it in MVN's Network Streamer")
        history_s = 2 * self.pipeline.max_cycle_s + self.options.lookahead_s + 2.0
        self.buffer = FrameBuffer(max(0, int(round(self.options.max_gap_s * self.rate_hz))),
                                  int(math.ceil(history_s * self.rate_hz)), self.spool,
                                  angles_gap_frames=int(round(self.options.max_angles_gap_s * self.rate_hz)))
        early, self._early = self._early, []
        rows = []
        for frame in early:
            rows += self._frame(frame)
        return rows

    # -- analysis ---------------------------------------------------------------------------------------
    def recording(self, win: np.ndarray, pos: np.ndarray | None = None) -> Recording:
        """A :class:`Recording` of buffered frames (the leg segments' pose, the hip and knee angles); ``pos``
        replaces the frames' segment positions (``win["pos"]``)."""
        if self.lengths is None and win.size >= self.rate_hz:
            self.lengths = link_points(win)
        meta = RecordingMeta("mvnx", "4", float(self.rate_hz), subject_label=self.options.subject,
                             configuration="FullBody", segments=SEGMENTS, joints=FLEXION_JOINTS,
                             points=self.lengths or {}, app_build="gaitcli stream")
        index = win["index"].astype(np.int64)
        return Recording(
            path=self.options.source, meta=meta, frame_index=index, time_s=index / self.rate_hz,
            joint_angles=as_recorded(win["angles"][:, FLEXION_ROWS]),
            positions={s: as_recorded((win["pos"] if pos is None else pos)[:, i])
                       for s, i in zip(LEG_SEGMENTS, LEG_SEGMENT_ROWS)},
            orientations={s: as_recorded(win["quat"][:, i]) for s, i in zip(LEG_SEGMENTS, LEG_SEGMENT_ROWS)},
        )

    def _step_frames(self) -> int:
        return max(1, int(round(self.options.step_s * self.rate_hz)))

    def seconds_to_analysis(self) -> float | None:
        """Stream time until the next analysis that can find a cycle (``min_stride_share``); None before the
        stream's rate is known.  ``gait live`` stops gathering datagrams for it."""
        if self.buffer is None or self.buffer.newest_index is None:
            return None
        wait, step = self._next_analysis - self.buffer.total, self._step_frames()
        need = min(st.resume_at for st in self.legs.values()) - self.buffer.newest_index
        if need > wait:
            wait += -(-(need - wait) // step) * step
        return wait / self.rate_hz

    def _analyse(self, final: bool) -> list[dict]:
        newest = self.buffer.newest_index
        if newest is None or not (final or any(newest >= st.resume_at for st in self.legs.values())):
            return []  # no leg's next cycle can be final yet
        win = self.buffer.window()
        if win.size < 2:
            return []
        rec = self.recording(win)
        lookahead = int(round(self.options.lookahead_s * self.rate_hz))
        horizon = win.size if final else win.size - lookahead
        rows = []
        self._refilled = {}  # per analysis and leg: the window analysed with its lost positions refilled
        due = tuple(side for side, state in self.legs.items() if final or newest >= state.resume_at)
        for side, lc in pipe.analyse(self.pipeline, rec, due, self.options.subject).items():
            state = self.legs[side]  # only legs whose next cycle can be final are analysed
            if isinstance(lc, GaitError):  # e.g. legs frozen in this window; the next window may do
                self.notes.append(f"{side}: {lc.message}")
                continue
            for cycle in lc.cycles:
                start = int(win["index"][cycle.start])
                if start <= state.last_start or cycle.end > horizon:
                    continue
                state.last_start = start
                end = int(win["index"][min(cycle.end, win.size - 1)])  # the closing heel strike
                state.strides.append(end - start)
                if self.options.min_stride_share > 0:
                    state.resume_at = end + int(self.options.min_stride_share * min(state.strides)) + lookahead
                row = self._cycle_row(side, state, lc, cycle, win, rec)
                if row is not None:
                    rows.append(row)
        rows.sort(key=lambda r: (r["end_s"], r["side"]))
        return rows

    def _cycle_row(self, side: str, state: _Leg, lc, cycle, win: np.ndarray, rec: Recording) -> dict | None:
        o = self.options
        state.cycles += 1
        end_index = int(win["index"][cycle.end - 1]) + 1
        flags = win["filled"][cycle.start:cycle.end]
        filled = int(np.count_nonzero(flags & FILLED_FLEXION))
        accepted, reason = cycle.accepted, cycle.reason
        if accepted and filled > o.max_filled * (cycle.end - cycle.start):
            accepted, reason = False, f"{filled} of {cycle.end - cycle.start} frames interpolated (lost in the stream)"
        samples = pipe.cycle_samples(lc, cycle) if accepted else None
        near = _gap_distance(lc, cycle, win["index"]) if samples is not None else None
        if near is not None and near < o.gap_clearance_s * self.rate_hz:
            accepted, reason, samples = False, (
                f"an event {near} frames from frames lost too long to bridge (closer than {o.gap_clearance_s:g} s, "
                "its detection filter runs across the gap)"), None
        turn = self._turn(side, rec, win, cycle) if samples is not None else None
        if turn is not None and turn > o.max_turn_deg:
            accepted, reason, samples = False, (
                f"a frame lost at a sharp turn: its interpolated hip or knee flexion is {turn:.1f} deg from where "
                f"the motion on either side leads (limit {o.max_turn_deg:g} deg)"), None
        shift, effect = self._event_effect(side, win, lc, cycle, samples) if samples is not None else (None, None)
        if effect is not None and effect > o.max_event_effect:
            accepted, reason, samples = False, (
                f"its events depend on the lost frames: with the lost segment positions read from one side, a "
                f"heel strike or toe-off moves {shift} frames and the cycle's APD by {100 * effect:.0f} % "
                f"(limit {100 * o.max_event_effect:.0f} %)"), None
        row = {"type": "cycle", "subject": o.subject, "side": side, "cycle": state.cycles,
               "start_s": int(win["index"][cycle.start]) / self.rate_hz, "end_s": end_index / self.rate_hz}
        row.update(pipe.cycle_summary(lc, cycle))
        row.update(accepted=accepted, reason=reason, events_check=lc.events_check(), filled_frames=filled,
                   pose_flexion_frames=int(np.count_nonzero(flags & FLEXION_FROM_POSE)), turn_deg=turn,
                   event_shift_frames=shift, event_effect=effect)
        if samples is not None:
            state.samples.append(samples)
            state.starts.append(int(win["index"][cycle.start]))
            state.accepted += 1
        row.update(lost_frames=self.assembler.stats.lost_frames, model_sha256=self.pipeline.model_sha256,
                   version=self.pipeline.version)
        if o.defer_scoring:
            state.pending.append(ScoreJob(side, [row], list(state.samples), samples is not None))
            return None
        return self._scored(side, [row], list(state.samples), samples is not None)[0]

    def _turn(self, side: str, rec: Recording, win: np.ndarray, cycle) -> float:
        """Largest :func:`~gaitcli.stream._buffer.turn_distance` of the leg's interpolated hip and knee flexion
        in the cycle and half a derivative window around it (degrees; 0 without interpolated frames there)."""
        half = self.pipeline.pipeline.derivative.window_frames(self.rate_hz) // 2
        a, b = max(0, cycle.start - half), min(win.size, cycle.end + half)
        filled = (win["filled"] & FILLED_FLEXION) > 0
        if not filled[a:b].any():
            return 0.0
        pad = 3 * (self.buffer.max_gap_frames + 1)  # three received frames on either side of a gap
        lo, hi = max(0, a - pad), min(win.size, b + pad)
        flex = np.column_stack([rec.joint_angle(j)[lo:hi, FLEXION] for j in LEG_JOINTS[side]])
        return float(turn_distance(flex, filled[lo:hi], win["index"][lo:hi])[a - lo:b - lo].max())

    def _event_effect(self, side: str, win: np.ndarray, lc, cycle, samples) -> tuple[int, float]:
        """How far the cycle's heel strikes and toe-off move (frames) when the window's interpolated segment
        positions are refilled from one side (:func:`~gaitcli.stream._buffer.one_sided_refill`; the window is
        analysed once per analysis and leg), and the relative change of the cycle's own APD with the events
        and phases found then (0 when nothing moved; infinite when that reading has no such cycle)."""
        filled = (win["filled"] & FILLED_POSE) > 0
        if not filled.any():
            return 0, 0.0
        if side not in self._refilled:
            pos = win["pos"].copy()
            legs = pos[:, LEG_SEGMENT_ROWS].reshape(win.size, -1).astype(np.float64)
            pos[:, LEG_SEGMENT_ROWS] = one_sided_refill(legs, filled, win["index"]).reshape(win.size, len(LEG_SEGMENT_ROWS), 3)
            refilled = pipe.analyse(self.pipeline, self.recording(win, pos), (side,), self.options.subject)[side]
            self._refilled[side] = None if isinstance(refilled, GaitError) else refilled
        other, length = self._refilled[side], cycle.end - cycle.start
        if other is None:
            return length, math.inf
        shift = 0
        for mine, theirs in ((lc.events.heel_strikes, other.events.heel_strikes),
                             (lc.events.toe_offs, other.events.toe_offs)):
            for e in mine[(mine >= cycle.start) & (mine <= cycle.end)]:
                shift = max(shift, int(np.abs(theirs - e).min()) if theirs.size else length)
        if shift == 0:
            return 0, 0.0
        near = [c for c in other.cycles if c.accepted and abs(c.start - cycle.start) <= length // 4]
        alt = pipe.cycle_samples(other, min(near, key=lambda c: abs(c.start - cycle.start))) if near else None
        if alt is None:
            return shift, math.inf
        base = pipe.cycle_apd(self.pipeline, samples)
        return shift, abs(pipe.cycle_apd(self.pipeline, alt) - base) / max(base, 1e-300)

    # -- scoring ------------------------------------------------------------------------------------------
    def take_job(self, single: bool = False) -> ScoreJob | None:
        """With ``defer_scoring``: the next leg whose new cycles wait for a score (None if none or busy).

        The job holds every waiting row of the leg (scored together: the window
        of the last), or with ``single`` only the first (scored with its own
        window, as without ``defer_scoring``).
        """
        for side in sorted(self.legs, key=lambda k: self.legs[k].pending[0].rows[0]["end_s"] if self.legs[k].pending
                           else 1e300):
            st = self.legs[side]
            if st.pending and not st.busy:
                st.busy = True
                take = st.pending[:1] if single else st.pending
                st.pending = st.pending[len(take):]
                return ScoreJob(side, [r for job in take for r in job.rows], take[-1].samples,
                                any(job.changed for job in take))
        return None

    @property
    def waiting(self) -> bool:
        """Rows wait for a score or are being scored (``defer_scoring``)."""
        return any(st.pending or st.busy for st in self.legs.values())

    def run_job(self, job: ScoreJob) -> list[dict]:
        """Score a job (the heavy part; touches no session state) and return its rows, completed."""
        return self._scored(job.side, job.rows, job.samples, job.changed, apply=False)

    def finish_job(self, job: ScoreJob, rows: list[dict]) -> list[dict]:
        """Record a finished job's result; returns its rows for output."""
        st = self.legs[job.side]
        st.busy = False
        st.last = rows[-1]
        if rows[-1].get("assessable") and job.changed:
            st.apd_trend.append(rows[-1]["apd"])
        return rows

    def _scored(self, side: str, rows: list[dict], samples: list, changed: bool, apply: bool = True) -> list[dict]:
        """Fill the score fields: the window's score on the last row, the earlier rows point to it."""
        state = self.legs[side]
        last = state.last
        fields = self._score(side, samples, last, changed)
        for r in rows[:-1]:
            r.update({k: None for k in fields if k not in ("window_cycles", "assessable", "note")})
            r.update(window_cycles=fields["window_cycles"], assessable=False,
                     note=f"scored together with cycle {rows[-1]['cycle']} (scoring was busy)")
        rows[-1].update(fields)
        if apply:
            state.last = rows[-1]
            if fields.get("assessable") and changed:
                state.apd_trend.append(fields["apd"])
        return rows

    def _score(self, side: str, windows: list, last: dict | None, changed: bool) -> dict:
        out = {"window_cycles": len(windows), **dict.fromkeys(SCORE_FIELDS), "assessable": False, "note": ""}
        if not windows:
            out["note"] = "no accepted cycles yet"
            return out
        if not changed:
            out["note"] = "cycle not accepted; window unchanged"
            if last is not None and last.get("assessable"):
                out.update({k: last[k] for k in SCORE_FIELDS})
            return out
        samples = pipe.join_samples(windows, self.options.subject)
        why = pipe.not_assessable(self.pipeline, samples)
        if why is not None:
            out["note"] = why
            return out
        s = pipe.score(self.pipeline, samples, subject=self.options.subject, side=side,
                       files=(self.options.source,), seed=self.options.seed)
        out.update(apd=s.apd, apd_ci=list(s.apd_ci), apd_phase=list(s.apd_phase), z=s.z, label=s.label,
                   threshold=s.threshold, false_alarm_rate=s.false_alarm_rate, baselines=dict(s.baselines),
                   constraint_ci_deg=list(s.constraint_ci_deg), identifiable=list(s.identifiable), assessable=True,
                   n_samples=s.n_samples)
        return out

    def summary(self) -> dict:
        """Session counters and the last result per leg."""
        out = {"type": "summary", "subject": self.options.subject, "rate_hz": self.rate_hz,
               "stream": self.assembler.stats.to_json(),
               "buffer": self.buffer.stats.to_json() if self.buffer else None, "legs": {}}
        for side, st in self.legs.items():
            last = st.last or {}
            out["legs"][side] = {"cycles": st.cycles, "accepted": st.accepted, "apd": last.get("apd"),
                                 "label": last.get("label"), "window_cycles": len(st.samples)}
        return out


def _gap_distance(lc, cycle, index: np.ndarray) -> int | None:
    """Frames from the cycle's heel strikes and toe-off to the nearest frame next to a jump in ``index``
    (frames lost too long to bridge); None without jumps."""
    jump = np.flatnonzero(np.diff(index) > 1)
    if not jump.size:
        return None
    edges = np.concatenate([index[jump], index[jump + 1]]).astype(np.int64)
    events = np.concatenate([lc.events.heel_strikes, lc.events.toe_offs])
    events = index[events[(events >= cycle.start) & (events <= min(cycle.end, index.size - 1))]].astype(np.int64)
    return int(np.abs(events[:, None] - edges[None, :]).min()) if events.size else None


def as_recorded(values: np.ndarray) -> np.ndarray:
    """Received float32 values as the ``--record`` file gives them back: rounded to its 6 decimals.

    :func:`gaitcli.io.mvnx_writer.write_mvnx` prints ``round(v, 6)`` with 6
    decimals and the reader parses that text; ``round(v, 6)`` in float64 is
    the double nearest to that decimal (an integer divided by 1e6, correctly
    rounded), so live analysis and ``gait score`` of the record see the same
    numbers bit for bit.
    """
    return np.round(values.astype(np.float64), 6) + 0.0


def estimate_rate(sample: np.ndarray, time_ms: np.ndarray) -> float | None:
    """Frames per second from header time codes (ms, rounded) and sample counters.

    The median over pairs of frames half the span apart, so millisecond
    rounding and a few corrupted time codes do not matter; snapped to an MVN
    rate (:func:`snap_rate`).  None when the time codes do not advance.
    """
    k = sample.size // 2
    if k < 1:
        return None
    ds, dt = sample[k:] - sample[:-k], time_ms[k:] - time_ms[:-k]
    ok = (ds > 0) & (dt > 0)
    if not ok.any():
        return None
    rate = float(np.median(1000.0 * ds[ok] / dt[ok]))
    return snap_rate(rate) if 1.0 <= rate <= 10_000.0 else None


def snap_rate(estimate: float) -> float:
    """The MVN rate within 1 % of ``estimate``, else the estimate rounded to 0.1 Hz."""
    for r in MVN_RATES:
        if abs(estimate - r) <= 0.01 * r:
            return r
    return round(estimate, 1)


def link_points(win: np.ndarray) -> dict:
    """Thigh and shank lengths from the streamed segment origins, as MVNX joint points.

    An MVN stream carries no body dimensions unless type 13 is enabled; the
    upper-leg origin is the hip, the lower-leg origin the knee and the foot
    origin the ankle, so the median distances between them give the link
    lengths that the Table II phase model needs.
    """
    points = {}
    for side in ("Right", "Left"):
        hip, knee, ankle = (SEGMENTS.index(f"{side}{s}") for s in ("UpperLeg", "LowerLeg", "Foot"))
        thigh = float(np.median(np.linalg.norm(win["pos"][:, knee] - win["pos"][:, hip], axis=1)))
        shank = float(np.median(np.linalg.norm(win["pos"][:, ankle] - win["pos"][:, knee], axis=1)))
        if thigh > 0 and shank > 0:
            points[f"{side}UpperLeg"] = {f"j{side}Knee": np.array([0.0, 0.0, -round(thigh, 6)])}
            points[f"{side}LowerLeg"] = {f"j{side}Ankle": np.array([0.0, 0.0, -round(shank, 6)])}
    return points
