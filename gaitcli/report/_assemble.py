"""Score rows + reference model -> :class:`~gaitcli.report._content.Report`.

Checks that the rows were scored with this model, groups them by subject and
side (one assessment per session/group), places each per-phase APD in its
healthy band and writes the headline.  Everything about the recordings comes
from the rows (:class:`gaitcli.scoring.GaitSummary`): a report never opens a
recording, so it can be made on another machine from a ``scores.jsonl``.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np

from gaitcli import __version__
from gaitcli.dataset import sha256_file
from gaitcli.errors import GaitUsageError
from gaitcli.calibration import limit_factor
from gaitcli.phases import phase_names
from gaitcli.report import _words
from gaitcli.report._content import (
    Assessment, FileRecord, HealthyBand, ModelInfo, PhaseResult, Report, SubjectSection,
)
from gaitcli.scoring import NotAssessable, SubjectScore


def model_info(model, model_path: str | Path) -> ModelInfo:
    """The model's provenance, healthy bands and reference curves."""
    meta = model.meta_
    spec = model.pipeline.phase_spec
    names = phase_names(spec, model.n_phases_)
    cal = model.calibration_
    factor = limit_factor(cal.n, cal.alpha)
    bands = tuple(
        HealthyBand.from_values(k, names[k - 1], [r["apd_phase"][k - 1] for r in model.loso_], factor)
        for k in range(1, model.n_phases_ + 1)
    )
    overall = HealthyBand.from_values(0, "all phases", [r["apd"] for r in model.loso_], factor)
    return ModelInfo(
        file=FileRecord(str(model_path), sha256_file(model_path)),
        version=str(meta.get("gaitcli_version", "")),
        phases_spec=spec,
        side=model.side,
        events=f"{model.pipeline.describe()}. {model.pipeline.describe_events()}",
        phase_names=names,
        cohort_subjects=tuple(model.cohort_["subjects"]),
        cohort_cycles=int(model.cohort_["n_cycles"]),
        cohort_samples=int(model.cohort_["n_samples"]),
        overall=overall,
        alpha=cal.alpha,
        bands=bands,
        curve_mean=np.asarray(model.curves_["mean"]),
        curve_sd=np.asarray(model.curves_["sd"]),
        phase_start_pct=np.asarray(model.curves_["phase_start_pct"]),
        policy=model.policy_.predict,
        training_files=tuple(FileRecord(f["path"], f["sha256"]) for f in model.files_),
    )


def _assessment(row: SubjectScore, info: ModelInfo) -> Assessment:
    if len(row.phases) != len(info.bands) or list(row.phases) != list(range(1, len(info.bands) + 1)):
        raise GaitUsageError(
            f"subject {row.subject!r} {row.side}: the score has phases {list(row.phases)}, the model "
            f"{len(info.bands)} phases ({info.phases_spec}); score with this model first"
        )
    phases = tuple(
        PhaseResult(k, band.name, float(v), band.z(float(v)), band)
        for k, v, band in zip(row.phases, row.apd_phase, info.bands)
    )
    headline = _words.headline(label=row.apd_label or row.label, apd_ci=row.apd_ci, threshold=row.threshold,
                               phases=phases)
    if row.apd_label:
        headline = _words.verdict(row.label, row.label_reason) + " " + headline
    if row.cycles_outside_reference:
        headline += " " + _words.OUTSIDE_SPEEDS.format(
            n=row.cycles_outside_reference, total=row.n_cycles + row.cycles_outside_reference, scored=row.n_cycles)
    return Assessment(score=row, phases=phases, headline=headline,
                      files=tuple(FileRecord(f, h) for f, h in zip(row.files, row.file_sha256)),
                      notes=(row.events_check[:1].upper() + row.events_check[1:],) if row.events_check else ())


def _check_rows(rows: list[SubjectScore | NotAssessable], info: ModelInfo) -> None:
    seen = set()
    for row in rows:
        if row.model_sha256 != info.file.sha256:
            raise GaitUsageError(
                f"subject {row.subject!r} {row.side} was scored with model sha256 {row.model_sha256[:12]}, "
                f"not this model ({info.file.sha256[:12]}); pass the model the scores came from",
                file=info.file.path,
            )
        key = (row.subject, row.side, row.group)
        if key in seen:
            group = f" group {row.group!r}" if row.group else ""
            raise GaitUsageError(f"subject {row.subject!r} {row.side}{group} is scored twice in the input")
        seen.add(key)


def assemble(rows: list[SubjectScore | NotAssessable], model, *, model_path: str | Path, report_date: _dt.date | str | None = None) -> Report:
    """Build the format-independent report.

    Parameters
    ----------
    rows : list of SubjectScore
        Score rows (:func:`gaitcli.report.load_score_rows`).
    model : ReferenceModel
        The model the rows were scored with.
    model_path : str or Path
        Its file (for the SHA-256 and provenance).
    report_date : date or str, optional
        Printed as the report date (default: today); fix it for reproducible output.

    Raises
    ------
    GaitUsageError
        No rows, rows scored with another model (or another phase model), or a
        subject/side/group twice.
    """
    if not rows:
        raise GaitUsageError("no scores to report")
    info = model_info(model, model_path)
    _check_rows(rows, info)
    skipped = tuple(sorted((r for r in rows if isinstance(r, NotAssessable)), key=lambda r: (r.subject, r.side, r.group)))
    rows = [r for r in rows if not isinstance(r, NotAssessable)]
    by_key: dict[tuple[str, str], list[SubjectScore]] = {}
    for row in rows:
        by_key.setdefault((row.subject, row.side), []).append(row)
    sections = tuple(
        SubjectSection(subject, side, tuple(_assessment(r, info) for r in sorted(group, key=lambda r: r.group)))
        for (subject, side), group in sorted(by_key.items())
    )
    date = report_date or _dt.date.today()
    return Report(date=str(date), software_version=__version__, model=info, sections=sections,
                  not_assessable=skipped)
