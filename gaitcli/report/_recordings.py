"""Re-read the recordings named in a score to get the subject's cycles, curves and parameters.

The recordings are analysed exactly as ``gait score`` did (the model's event
detector and phase model, :func:`gaitcli.assess.model_cycle_options`).  Both
legs of each file are read when present, for the other-side column and the
symmetry indices of the spatiotemporal table.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gaitcli.assess import model_cycle_options
from gaitcli.dataset import InputFile
from gaitcli.errors import GaitDataError
from gaitcli.gaitcycle import CycleOptions, LegCycles, analyse_leg, cycles_table
from gaitcli.ingest import load_legs
from gaitcli.report._content import GaitData, ParameterStat
from gaitcli.samples import collect_samples, cycle_curves

#: (cycles_table column, name, unit) of the spatiotemporal table.
PARAMETERS = (
    ("duration_s", "Stride time", "s"),
    ("cadence_spm", "Cadence", "steps/min"),
    ("stance_pct", "Stance", "% of cycle"),
    ("stride_length_m", "Stride length", "m"),
    ("speed_mps", "Walking speed", "m/s"),
)
SYMMETRY = (("stride_time_si_pct", "Stride time symmetry index"), ("stance_si_pct", "Stance symmetry index"))


@dataclass
class Recordings:
    """Reads and analyses each recording once (both legs), for all the assessments that name it.

    Parameters
    ----------
    options : CycleOptions
        The model's event detector and phase model.
    """

    options: CycleOptions
    _cache: dict[tuple[str, str], list[LegCycles]] = field(default_factory=dict, init=False, repr=False)

    @classmethod
    def for_model(cls, model) -> "Recordings":
        return cls(model_cycle_options(model))

    def legs(self, path: str, subject: str, side: str) -> list[LegCycles]:
        """Both legs of a file (or only ``side`` when the other leg cannot be read).

        Raises
        ------
        GaitDataError
            The file is missing or the scored leg cannot be read.
        """
        key = (path, subject)
        if key not in self._cache:
            if not Path(path).is_file():
                raise GaitDataError(
                    "recording named in the scores not found; the report re-reads it for the curves and "
                    "the spatiotemporal table (run gait report where the recordings are)", file=path,
                )
            item = InputFile(Path(path), subject)
            try:
                legs = load_legs(item, "both")
            except GaitDataError:
                legs = load_legs(item, side)
            self._cache[key] = [analyse_leg(item, leg, self.options) for leg in legs]
        return self._cache[key]


def _stat(df: pd.DataFrame, column: str) -> tuple[float, float, int]:
    values = df[column].to_numpy(dtype=float) if column in df else np.empty(0)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan"), 0
    sd = float(values.std(ddof=1)) if values.size > 1 else float("nan")
    return float(values.mean()), sd, int(values.size)


def gait_data(recordings: Recordings, files: list[str], subject: str, side: str) -> GaitData:
    """The accepted cycles of ``side`` in ``files`` with curves and spatiotemporal parameters."""
    all_legs = [lc for f in files for lc in recordings.legs(f, subject, side)]
    scored = [lc for lc in all_legs if lc.leg.side == side]
    other_side = "right" if side == "left" else "left"
    samples = collect_samples(scored)
    if samples.n:
        curves, starts = cycle_curves(samples)
    else:
        curves, starts = np.empty((0, 101, 2)), np.empty((0, recordings.options.phases.n_phases))
    table = cycles_table(all_legs)
    accepted = table[table.accepted.astype(bool)] if not table.empty else table
    this = accepted[accepted.side == side] if not accepted.empty else accepted
    other = accepted[accepted.side == other_side] if not accepted.empty else accepted
    parameters = []
    for column, name, unit in PARAMETERS:
        mean, sd, n = _stat(this, column)
        o_mean, o_sd, o_n = _stat(other, column)
        parameters.append(ParameterStat(name, unit, mean, sd, o_mean, o_sd, n, o_n))
    symmetry = []
    for column, name in SYMMETRY:
        per_file = accepted.groupby("file")[column].first() if not accepted.empty else pd.Series(dtype=float)
        values = per_file.to_numpy(dtype=float)
        values = values[np.isfinite(values)]
        symmetry.append((name, float(values.mean()) if values.size else float("nan")))
    candidates = [c for lc in scored for c in lc.cycles]
    reasons = Counter(c.reason for c in candidates if not c.accepted)
    return GaitData(
        curves=curves,
        phase_starts_pct=starts,
        states=samples.X,
        phase=samples.phase,
        cycle=samples.cycle,
        parameters=tuple(parameters),
        symmetry=tuple(symmetry),
        other_side=other_side,
        n_candidate=len(candidates),
        n_accepted=sum(c.accepted for c in candidates),
        rejections=tuple(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
    )
