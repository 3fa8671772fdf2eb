"""One leg from kinematics to labelled cycles: events -> cycles -> phases -> parameters.

This is the ``file -> recording -> cycles and phases`` part of the data flow,
shared by ``gait cycles``, ``gait train`` and ``gait score``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from gaitcli.cycles import Cycle, CycleBounds, cycle_parameters, segment_cycles, symmetry_index
from gaitcli.dataset import InputFile
from gaitcli.events import GaitEvents, detect_events
from gaitcli.kinematics import LegKinematics
from gaitcli.phases import PhasedCycle, PhaseModel, TableIIPhases, assign_phases


#: Columns every cycles table has (phase start columns depend on the phase model).
CYCLE_COLUMNS = (
    "file", "subject", "side", "cycle", "start_s", "end_s", "duration_s", "toe_off_s", "stance_pct",
    "cadence_spm", "stride_length_m", "speed_mps", "events", "accepted", "reason",
    "stride_time_si_pct", "stance_si_pct",
)


@dataclass(frozen=True)
class CycleOptions:
    """How events, cycles and phases are found (shared by every command).

    Parameters
    ----------
    events : {"auto", "contacts", "zeni", "height"}, default="auto"
    offset_frames : int, default=0
        Constant shift of every event.
    bounds : CycleBounds
    phases : PhaseModel, default=TableIIPhases()
    """

    events: str = "auto"
    offset_frames: int = 0
    bounds: CycleBounds = CycleBounds()
    phases: PhaseModel = TableIIPhases()


@dataclass(frozen=True)
class LegCycles:
    """A leg with its events, all candidate cycles, and the phase label of every frame."""

    item: InputFile
    leg: LegKinematics
    events: GaitEvents
    cycles: list[Cycle]
    labels: np.ndarray
    phased: list[PhasedCycle]

    @property
    def accepted(self) -> list[Cycle]:
        return [c for c in self.cycles if c.accepted]


def analyse_leg(item: InputFile, leg: LegKinematics, options: CycleOptions = CycleOptions()) -> LegCycles:
    """Detect events, segment cycles and assign phases for one leg."""
    events = detect_events(leg, options.events, offset_frames=options.offset_frames)
    cycles = segment_cycles(leg, events, options.bounds)
    labels, cycles, phased = assign_phases(leg, cycles, options.phases)
    return LegCycles(item, leg, events, cycles, labels, phased)


def cycles_table(legs: list[LegCycles]) -> pd.DataFrame:
    """One row per candidate cycle: timing, phase starts, spatiotemporal parameters, acceptance.

    Columns: ``file, subject, side, cycle, start_s, end_s, duration_s,
    phase2_s..phaseK_s`` (phase start times), ``toe_off_s, stance_pct,
    cadence_spm, stride_length_m, speed_mps, events, accepted, reason``, and the
    file's left/right symmetry indices ``stride_time_si_pct, stance_si_pct``
    (blank with one side).
    """
    rows = []
    for lc in legs:
        t = lc.leg.time_s
        dt = 1.0 / lc.leg.rate_hz
        starts = {p.cycle.number: p.starts for p in lc.phased}
        for c in lc.cycles:
            params = cycle_parameters(lc.leg, c)
            row = {
                "file": str(lc.item.path),
                "subject": lc.item.subject,
                "side": lc.leg.side,
                "cycle": c.number,
                "start_s": t[c.start],
                "end_s": t[c.start] + (c.end - c.start) * dt,
                "duration_s": params.stride_time_s,
            }
            for k, s in enumerate(starts.get(c.number, ())[1:], start=2):
                row[f"phase{k}_s"] = t[s]
            row.update(
                toe_off_s=t[c.toe_off] if c.toe_off is not None else np.nan,
                stance_pct=params.stance_pct,
                cadence_spm=params.cadence_spm,
                stride_length_m=params.stride_length_m,
                speed_mps=params.speed_mps,
                events=lc.events.method,
                accepted=c.accepted,
                reason=c.reason,
            )
            rows.append(row)
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(CYCLE_COLUMNS))
    df["stride_time_si_pct"] = np.nan
    df["stance_si_pct"] = np.nan
    for _, group in df[df.accepted].groupby("file"):
        means = group.groupby("side")[["duration_s", "stance_pct"]].mean()
        if {"left", "right"} <= set(means.index):
            mask = df.file == group.file.iloc[0]
            df.loc[mask, "stride_time_si_pct"] = symmetry_index(means.loc["left", "duration_s"], means.loc["right", "duration_s"])
            df.loc[mask, "stance_si_pct"] = symmetry_index(means.loc["left", "stance_pct"], means.loc["right", "stance_pct"])
    return df
