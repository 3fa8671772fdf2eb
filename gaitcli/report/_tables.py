"""The report's tables as rows of printed strings, shared by the HTML and Markdown renderers.

Each function returns a :class:`Table` (header and rows of text), so both
formats print exactly the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gaitcli.report import _words
from gaitcli.report._content import Assessment, ModelInfo, Report


@dataclass(frozen=True)
class Table:
    """A table of printed cells.

    Attributes
    ----------
    header : tuple of str
    rows : tuple of tuple of str
    fields : tuple of str
        A machine name per column (``data-field`` of the cells in HTML).
    keys : tuple of str
        A machine name per row (``data-key`` of the rows in HTML), for tables
        of one measure per row; empty otherwise.
    """

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    fields: tuple[str, ...]
    keys: tuple[str, ...] = ()


def _status(value: float, band) -> str:
    if not math.isfinite(band.sd_log):
        return "n/a"
    return "above" if value > band.high else "below" if value < band.low else "within"


def summary(report: Report) -> Table:
    """One row per assessment: who, APD, interval, z and the result."""
    rows = tuple(
        (a.score.subject, a.score.side, a.score.group or "\u2013", _words.num(a.score.apd), _words.ci(*a.score.apd_ci), _words.signed(a.score.z), a.score.label)
        for s in report.sections for a in s.assessments
    )
    return Table(("Subject", "Side", "Session", "APD", "95 % interval", "z", "Result"), rows,
                 ("subject", "side", "group", "apd", "apd_ci", "z", "label"))


def not_assessable(report: Report) -> Table:
    """The subjects and sides that could not be scored: why, and what to record instead."""
    rows = tuple((r.subject, r.side, r.group or "\u2013", str(r.n_cycles), _words.sentence(r.reason),
                  _words.sentence(r.advice),
                  _words.sentence(f"{r.kinematic_label}: {r.kinematic_reason}") if r.kinematic_label else "\u2013")
                 for r in report.not_assessable)
    return Table(("Subject", "Side", "Session", "Accepted cycles", "Why no score", "What to record instead",
                  "Joint curves at this cadence"), rows,
                 ("subject", "side", "group", "n_cycles", "reason", "advice", "kinematic_label"))


def scores(a: Assessment) -> Table:
    """The headline numbers and the template baselines of one assessment."""
    rows = [
        ("APD", _words.num(a.score.apd)),
        ("95 % interval (bootstrap)", _words.ci(*a.score.apd_ci)),
        ("z (healthy SDs, log scale)", _words.signed(a.score.z)),
        ("Healthy limit of this recording", _words.num(a.score.threshold)),
        ("False alarms of the limit", f"{100 * a.score.false_alarm_rate:g} % nominal; actual "
                                      f"{_words.ci(100 * a.score.false_alarm_interval[0], 100 * a.score.false_alarm_interval[1])}"
                                      f" % (90 % interval, {a.score.limit_subjects} healthy subjects)"),
        ("Cycles left out (outside the reference's speeds)",
         f"{a.score.cycles_outside_reference} of {a.score.n_cycles + a.score.cycles_outside_reference}"),
        ("Result", a.score.label),
        ("Cycles / samples scored", f"{a.score.n_cycles} / {a.score.n_samples}"),
    ]
    rows += [(f"Baseline: {_words.BASELINE_NAMES.get(k, k)}", _words.num(v)) for k, v in sorted(a.score.baselines.items())]
    keys = ["apd", "apd_ci", "z", "threshold", "false_alarms", "outside_speeds", "label", "counts"] + [f"baseline_{k}" for k in sorted(a.score.baselines)]
    return Table(("Measure", "Value"), tuple(rows), ("measure", "value"), tuple(keys))


def phases(a: Assessment) -> Table:
    """APD of each phase beside the healthy range."""
    rows = tuple(
        (str(p.phase), p.name, _words.num(p.apd), _words.ci(p.band.low, p.band.high), _words.signed(p.z),
         _status(p.apd, p.band), _identified(a, i))
        for i, p in enumerate(a.phases)
    )
    return Table(("Phase", "Name", "APD", "Healthy range", "z", "Status", "Constraint (cohort's; own data)"), rows,
                 ("phase", "name", "apd_phase", "healthy", "z_phase", "status", "constraint"))


def _identified(a: Assessment, i: int) -> str:
    """The cohort constraint angle used, and whether this person's own data would identify it."""
    s = a.score
    own = (f"identified (±{s.constraint_ci_deg[i]:.1f} deg)" if s.identifiable[i]
           else f"not identified (±{s.constraint_ci_deg[i]:.1f} deg)")
    return f"{s.constraint_theta_deg[i]:.1f} deg; {own}"


def spatiotemporal(a: Assessment) -> Table:
    """Mean \u00b1 SD over accepted cycles of the scored and the other leg, then the symmetry indices."""
    g = a.score.gait
    rows = [
        (f"{p.name} ({p.unit})", _words.mean_sd(p.mean, p.sd), str(p.n), _words.mean_sd(p.other_mean, p.other_sd), str(p.other_n))
        for p in g.parameters
    ]
    rows += [(f"{name} (%)", _words.num(v), "", "", "") for name, v in g.symmetry]
    return Table(("Parameter", f"{a.score.side} (scored)", "cycles", g.other_side, "cycles"), tuple(rows),
                 ("parameter", "scored", "n", "other", "other_n"))


def files(a: Assessment) -> Table:
    """The recordings behind an assessment and their SHA-256."""
    return Table(("Recording", "SHA-256"), tuple((f.path, f.sha256) for f in a.files), ("path", "sha256"))


def model(info: ModelInfo, report: Report) -> Table:
    """Provenance of the reference model and of the report itself."""
    rows = (
        ("Reference model file", info.file.path),
        ("Model SHA-256", info.file.sha256),
        ("Trained with gaitcli", info.version),
        ("Training cohort", f"{len(info.cohort_subjects)} healthy subjects ({', '.join(info.cohort_subjects)}), "
                            f"{info.cohort_cycles} cycles, {info.cohort_samples} samples"),
        ("Phase model", f"{info.phases_spec}: " + "; ".join(f"{k} {n}" for k, n in enumerate(info.phase_names, 1))),
        ("Legs / event detection", f"{info.side} / {info.events}"),
        ("Healthy limit, whole training recordings", f"{_words.num(info.overall.high)} (prediction limit at "
                                                     f"{100 * info.alpha:g} % false alarms from the leave-one-subject-out "
                                                     "APDs; each score's limit is matched to its own recording)"),
        ("Report made with gaitcli", report.software_version),
        ("Report date", report.date),
    )
    keys = ("model_path", "model_sha256", "model_version", "cohort", "phases", "legs", "threshold",
            "software_version", "date")
    return Table(("Item", "Value"), rows, ("item", "value"), keys)


def cycle_counts(a: Assessment) -> str:
    """``"7 of 8 candidate cycles accepted (1 too short ...)"``."""
    g = a.score.gait
    text = f"{g.n_accepted} of {g.n_candidate} candidate cycles of the {a.score.side} leg accepted"
    if g.rejections:
        text += " (rejected: " + "; ".join(f"{n} {reason}" for reason, n in g.rejections) + ")"
    fallbacks = [(rule, n) for rule, n in g.phase_rules if "fallback" in rule]
    if fallbacks:
        text += ("; phase boundaries set by a fallback rule where the paper's Table II condition was not reached: "
                 + "; ".join(f"{n} cycles {rule}" for rule, n in fallbacks))
    return text + "."


def personal(a: Assessment) -> Table:
    """Issue #22: per phase, the difference from the personal healthy reference and from the cohort template."""
    p = a.score.personal

    def deg(v: float) -> str:
        return f"{v:.1f}"

    rows = tuple(
        (str(k), deg(r[0]), deg(r[1]), f"{m[0]:+.1f}", f"{m[1]:+.1f}", f"{e[0]:+.1f}", f"{e[1]:+.1f}", deg(t[0]),
         deg(t[1]), "extrapolated" if k in p.extrapolated else "within")
        for k, r, m, e, t in zip(p.phases, p.rms_deg, p.mean_diff_deg, p.end_diff_deg, p.template_rms_deg)
    )
    return Table(("Phase", "Hip RMS (deg)", "Knee RMS (deg)", "Hip mean (deg)", "Knee mean (deg)",
                  "Hip at phase end (deg)", "Knee at phase end (deg)", "Hip RMS vs cohort mean (deg)",
                  "Knee RMS vs cohort mean (deg)", "Postures of the reference"), rows,
                 ("phase", "hip_rms", "knee_rms", "hip_mean", "knee_mean", "hip_end", "knee_end", "hip_template",
                  "knee_template", "coverage"))


PERSONAL_NOTE = ("Personal healthy reference: this person's own task (speed and step, the task-space part of their "
                 "motion) with the healthy reference policy in place of theirs (paper Sec. 7), integrated through "
                 "each phase from their state at its start. RMS and mean: this person minus the personal reference "
                 "(+ = more flexed); at phase end: on the phase's last frame (for the three Table II phases: end of "
                 "stance, peak knee flexion in swing, end of swing). The cohort columns compare with the healthy "
                 "cohort's average curve at the cohort's speed, for contrast.")
