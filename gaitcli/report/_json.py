"""The report as a machine-readable JSON document: every number of the HTML report, unrounded.

Layout::

    {"format": "gaitcli-report", "schema_version": 1, "date", "software_version",
     "model": {path, sha256, version, phases, phase_names, side, events, cohort, threshold,
               healthy: {overall, phases: [{phase, name, low, high, typical, values}]}, training_files},
     "subjects": [{subject, side, trend, assessments: [{group, headline, apd, apd_ci, z, label, threshold,
                   false_alarm_rate, false_alarm_interval, limit_subjects, baselines, n_cycles, n_samples,
                   phases: [{phase, name, apd, z, healthy_low, healthy_high, constraint_deg,
                             constraint_ci_deg, identifiable}],
                   spatiotemporal: {parameters: [...], symmetry: {...}, cycles: {...}},
                   curves: {mean, sd, phase_start_pct}, files: [{path, sha256}], version, notes}]}]}

Non-finite numbers are written as ``null``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from gaitcli.report._content import Assessment, HealthyBand, Report

SCHEMA_VERSION = 1


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _band(b: HealthyBand) -> dict:
    return {"phase": b.phase, "name": b.name, "low": _f(b.low), "high": _f(b.high), "typical": _f(b.typical),
            "values": [_f(v) for v in b.values]}


def _array(a: np.ndarray) -> list:
    return [[_f(v) for v in row] for row in np.atleast_2d(a)] if a.ndim > 1 else [_f(v) for v in a]


def _assessment(a: Assessment) -> dict:
    g = a.score.gait
    mean = g.curves.mean(axis=0) if g.curves.shape[0] else np.full((101, 2), np.nan)
    sd = g.curves.std(axis=0, ddof=1) if g.curves.shape[0] > 1 else np.full((101, 2), np.nan)
    return {
        "group": a.score.group,
        "headline": a.headline,
        "apd": a.score.apd,
        "apd_ci": list(a.score.apd_ci),
        "z": _f(a.score.z),
        "label": a.score.label,
        "threshold": a.score.threshold,
        "false_alarm_rate": a.score.false_alarm_rate,
        "false_alarm_interval": list(a.score.false_alarm_interval),
        "limit_subjects": a.score.limit_subjects,
        "cycles_outside_reference": a.score.cycles_outside_reference,
        "baselines": dict(a.score.baselines),
        "n_cycles": a.score.n_cycles,
        "n_samples": a.score.n_samples,
        "phases": [{"phase": p.phase, "name": p.name, "apd": p.apd, "z": _f(p.z), "healthy_low": _f(p.band.low),
                    "healthy_high": _f(p.band.high), "constraint_deg": a.score.constraint_theta_deg[i],
                    "constraint_ci_deg": a.score.constraint_ci_deg[i], "identifiable": a.score.identifiable[i]}
                   for i, p in enumerate(a.phases)],
        "spatiotemporal": {
            "parameters": [{"name": p.name, "unit": p.unit, "side": a.score.side, "mean": _f(p.mean), "sd": _f(p.sd),
                            "n": p.n, "other_side": g.other_side, "other_mean": _f(p.other_mean),
                            "other_sd": _f(p.other_sd), "other_n": p.other_n} for p in g.parameters],
            "symmetry_pct": {name: _f(v) for name, v in g.symmetry},
            "cycles": {"candidate": g.n_candidate, "accepted": g.n_accepted,
                       "rejected": {reason: n for reason, n in g.rejections},
                       "phase_rules": {rule: n for rule, n in g.phase_rules}},
        },
        "curves": {"hip_knee_flexion_mean_deg": _array(mean), "hip_knee_flexion_sd_deg": _array(sd),
                   "phase_start_pct": _array(g.mean_phase_starts()) if g.curves.shape[0] else []},
        "files": [{"path": f.path, "sha256": f.sha256} for f in a.files],
        "version": a.score.version,
        "notes": list(a.notes),
    }


def report_dict(report: Report) -> dict:
    """The report as plain JSON types."""
    m = report.model
    return {
        "format": "gaitcli-report",
        "schema_version": SCHEMA_VERSION,
        "date": report.date,
        "software_version": report.software_version,
        "model": {
            "path": m.file.path, "sha256": m.file.sha256, "version": m.version, "phases": m.phases_spec,
            "phase_names": list(m.phase_names), "side": m.side, "events": m.events,
            "cohort": {"subjects": list(m.cohort_subjects), "n_cycles": m.cohort_cycles, "n_samples": m.cohort_samples},
            "threshold": _f(m.overall.high),
            "healthy": {"overall": _band(m.overall), "phases": [_band(b) for b in m.bands]},
            "training_files": [{"path": f.path, "sha256": f.sha256} for f in m.training_files],
        },
        "subjects": [
            {"subject": s.subject, "side": s.side, "trend": s.has_trend,
             "assessments": [_assessment(a) for a in s.assessments]}
            for s in report.sections
        ],
        "not_assessable": [{"subject": r.subject, "side": r.side, "group": r.group, "n_cycles": r.n_cycles,
                            "reason": r.reason, "advice": r.advice, "files": list(r.files),
                            "kinematic_label": r.kinematic_label or None, "kinematic_reason": r.kinematic_reason or None}
                           for r in report.not_assessable],
    }


def render_json(report: Report) -> str:
    """The report as indented JSON text."""
    return json.dumps(report_dict(report), indent=2, allow_nan=False) + "\n"
