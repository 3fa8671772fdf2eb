"""The one place where ``gait live`` calls the analysis pipeline of ``gait score``.

Everything the live session needs from the library (model loading, the
model's event/cycle/phase options, per-leg analysis, samples and scoring)
goes through these functions, so the live session runs exactly the pipeline
``gait score`` runs on a file and follows it when that pipeline changes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gaitcli import __version__
from gaitcli.apd import cohort_policy_difference
from gaitcli.cycles import cycle_parameters
from gaitcli.dataset import InputFile, sha256_file
from gaitcli.errors import GaitError, GaitUsageError
from gaitcli.kinematics import leg_kinematics
from gaitcli.pipeline import LegCycles, Pipeline
from gaitcli.recording import Recording
from gaitcli.samples import Samples, collect_samples
from gaitcli.scoring import SubjectScore, assessment_problem, load_model, score_subject

#: Event detectors that need data an MVN stream does not carry.
NOT_STREAMED = {"contacts": "foot contacts", "file": "stored events", "forceplate": "force plates"}


@dataclass(frozen=True)
class LivePipeline:
    """A loaded model with the analysis pipeline its training used.

    Attributes
    ----------
    model : ReferenceModel
    pipeline : Pipeline
        ``model.pipeline``: events, cycles and phases exactly as ``gait score`` finds them.
    model_sha256, version : str
    """

    model: object
    pipeline: Pipeline
    model_sha256: str
    version: str = __version__

    @property
    def max_cycle_s(self) -> float:
        return float(self.pipeline.bounds.max_s)

    @property
    def sides(self) -> tuple[str, ...]:
        return ("left", "right") if self.model.side == "both" else (self.model.side,)


def load_pipeline(path: str | Path) -> LivePipeline:
    """Load a model for live scoring.

    Raises
    ------
    GaitDataError
        The model file is unusable.
    GaitUsageError
        The model's event detector needs data a stream does not carry.
    """
    model = load_model(path)
    events = model.pipeline.to_dict()["events"]["name"]
    if events in NOT_STREAMED:
        raise GaitUsageError(
            f"the model detects events from {NOT_STREAMED[events]} (--events {events}), which an MVN "
            "stream does not carry; train the reference with --events zeni (or auto on files without footContacts)",
            file=str(path),
        )
    import scipy.signal  # noqa: F401  the event detectors' (lazy) import, done before the stream starts
    return LivePipeline(model, model.pipeline, sha256_file(path))


def analyse(pipeline: LivePipeline, rec: Recording, sides: tuple[str, ...], subject: str) -> dict:
    """Events, cycles and phases of the legs ``sides`` of a (window of a) recording, as ``gait score`` finds
    them: both legs' events checked together, once (:meth:`gaitcli.pipeline.Pipeline.analyse_legs`; ``auto``
    moves to the next detector, cycles that are not walking or whose events fail are rejected).

    Returns
    -------
    dict
        Side to its :class:`LegCycles`, or to the :class:`GaitError` that leg raised (e.g. frozen in
        this window); a leg that cannot be read is left out of the other's check.
    """
    out: dict = {}
    legs = []
    for side in ("left", "right"):
        try:
            legs.append(leg_kinematics(rec, side, derivative=pipeline.pipeline.derivative))
        except GaitError as exc:
            out[side] = exc
    wanted = tuple(s for s in sides if s not in out)
    try:
        out.update((lc.leg.side, lc) for lc in pipeline.pipeline.analyse_legs(InputFile(Path(rec.path), subject),
                                                                           legs, wanted))
    except GaitError as exc:
        out.update(dict.fromkeys(wanted, exc))
    return {side: out[side] for side in sides}


def cycle_summary(lc: LegCycles, cycle) -> dict:
    """Stride time, cadence, stance %, stride length and speed of one cycle."""
    p = cycle_parameters(lc.leg, cycle)
    return {"duration_s": p.stride_time_s, "cadence_spm": p.cadence_spm, "stance_pct": p.stance_pct,
            "stride_length_m": p.stride_length_m, "speed_mps": p.speed_mps}


def cycle_samples(lc: LegCycles, cycle) -> Samples | None:
    """The (x, u) samples of one accepted, phase-labelled cycle (None when it has no phases)."""
    phased = [pc for pc in lc.phased if pc.cycle.start == cycle.start and pc.cycle.end == cycle.end]
    if not phased:
        return None
    return collect_samples([replace(lc, phased=phased)])


def cycle_apd(pipeline: LivePipeline, samples: Samples) -> float:
    """Eq. (11) of one cycle's samples alone, as :func:`gaitcli.scoring.score_subject` computes the APD
    (interior samples, the model's cohort constraints and moving average)."""
    m = pipeline.model
    return cohort_policy_difference(samples.interior_samples(), m.policy_.predict, m.constraint_, m.sigma2_ref_,
                                    m.scoring_window(samples)).value


def join_samples(parts: list[Samples], subject: str) -> Samples:
    """Cycles of one leg in session order as one sample set (cycle ids 0, 1, ... in that order)."""
    return Samples(
        np.concatenate([p.X for p in parts]), np.concatenate([p.U for p in parts]),
        np.concatenate([np.zeros(p.n, int) for p in parts]), np.concatenate([p.side for p in parts]),
        np.concatenate([p.phase for p in parts]), np.concatenate([np.full(p.n, i) for i, p in enumerate(parts)]),
        (subject,), np.concatenate([p.interior_mask() for p in parts]), parts[0].rate_hz if parts else None,
    )


def not_assessable(pipeline: LivePipeline, samples: Samples) -> str | None:
    """Why the samples cannot be scored yet, as ``gait score`` decides (:func:`gaitcli.scoring.assessment_problem`:
    too few cycles per phase, or too few at the reference's speeds), or None."""
    problem = assessment_problem(pipeline.model, samples)
    return None if problem is None else problem[0]


def score(pipeline: LivePipeline, samples: Samples, *, subject: str, side: str, files: tuple[str, ...],
          seed: int = 0) -> SubjectScore:
    """``gait score``'s score of one leg's cycles: Eq. (11) against the model's cohort constraint per
    phase, its bootstrap interval, the healthy limit matched to the cycles, identifiability."""
    return score_subject(pipeline.model, samples, subject=subject, side=side, files=files, seed=seed)
