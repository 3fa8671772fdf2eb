"""Scoring recordings against a saved reference model (the library side of ``gait score``)."""

from __future__ import annotations

from pathlib import Path

from gaitcli import __version__
from gaitcli.cycles import CycleBounds
from gaitcli.errors import GaitDataError
from gaitcli.gaitcycle import CycleOptions, LegCycles
from gaitcli.model import ReferenceModel
from gaitcli.parallel import Backend, parallel_map
from gaitcli.phases import phase_model
from gaitcli.samples import collect_samples
from gaitcli.scoring import SubjectScore, score_subject

#: Minimum accepted cycles per phase for a subject to be scored.
MIN_CYCLES = 3


def load_model(path: str | Path, side: str | None = None) -> ReferenceModel:
    """Load and verify a model; check that the requested side is one it was trained for.

    Raises
    ------
    GaitDataError
        Checksum, schema, DOF count, or a side the model was not trained for.
    """
    model = ReferenceModel.load(path)
    if model.meta_["dofs"] != 2:
        raise GaitDataError(
            f"model has {model.meta_['dofs']} degrees of freedom; this data has 2 (hip, knee)",
            file=str(path), where="meta.json: dofs",
        )
    trained = ("left", "right") if model.side == "both" else (model.side,)
    asked = ("left", "right") if side == "both" else (side,) if side else trained
    if not set(asked) <= set(trained):
        raise GaitDataError(
            f"model was trained for side {model.side!r}; cannot score side {side!r}",
            file=str(path), where="meta.json: params.side",
        )
    return model


def model_cycle_options(model: ReferenceModel) -> CycleOptions:
    """The event detector, offset, cycle bounds and phase model the reference was trained with."""
    return CycleOptions(
        events=model.events,
        offset_frames=model.event_offset,
        bounds=CycleBounds(model.min_cycle_s, model.max_cycle_s),
        phases=phase_model(model.phases),
    )


def _group_key(lc: LegCycles, by: str) -> str:
    if by == "file":
        return lc.item.path.name
    if by in ("session", "condition"):
        return getattr(lc.item, by) or "(none)"
    return ""


def score_legs(model: ReferenceModel, legs: list[LegCycles], *, by: str = "subject", seed: int = 0,
               min_cycles: int = MIN_CYCLES, backend: Backend | None = None) -> list[SubjectScore]:
    """One score per subject, side (and ``by`` group), in sorted order.

    The groups are scored as independent tasks on ``backend`` (default: in
    this process); the results do not depend on where they ran.

    Raises
    ------
    GaitDataError
        When a group has fewer than ``min_cycles`` accepted cycles in a phase.
    """
    groups: dict[tuple[str, str, str], list[LegCycles]] = {}
    for lc in legs:
        groups.setdefault((lc.item.subject, lc.leg.side, _group_key(lc, by)), []).append(lc)
    tasks = []
    for (subject, side, group), members in sorted(groups.items()):
        samples = collect_samples(members)
        files = tuple(sorted({str(lc.item.path.resolve()) for lc in members}))
        label = f"subject {subject!r} {side}" + (f" {by} {group!r}" if group else "")
        if samples.n == 0:
            raise GaitDataError(f"{label}: no accepted gait cycles to score", file=files[0] if files else None)
        for k in range(1, model.n_phases_ + 1):
            n = len(set(samples.cycle[samples.phase == k]))
            if n < min_cycles:
                raise GaitDataError(
                    f"{label}: phase {k} has {n} accepted cycles; scoring needs at least {min_cycles}",
                    file=files[0] if files else None,
                )
        tasks.append((model, samples, {"subject": subject, "side": side, "group": group, "files": files, "seed": seed}))
    return parallel_map(_score_task, tasks, backend)


def _score_task(args) -> SubjectScore:
    """Worker: Algorithm 2 for one subject, side and group."""
    model, samples, kwargs = args
    return score_subject(model, samples, **kwargs)


def scores_to_rows(results: list[SubjectScore], *, model_sha256: str) -> list[dict]:
    """The JSON lines of ``gait score`` (what ``gait report`` reads)."""
    return [r.to_json(model_sha256=model_sha256, version=__version__) for r in results]
