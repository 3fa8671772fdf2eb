"""Plain-language pieces of the report: number formats and the headline sentences.

Every output format (HTML, Markdown, JSON summaries) takes its wording and its
printed numbers from here, so they always agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

APD_EXPLANATION = (
    "The approximate policy difference (APD, Lin, Howard & Vijayakumar 2014, Eq. 11) compares how this "
    "person's leg moves in the parts of the movement that the walking task itself does not dictate with "
    "how healthy people move there. For each phase of the gait cycle the task part (e.g. how long the step is "
    "and how fast it is taken) is separated out first, so walking faster or slower, or with longer or shorter "
    "steps, does not by itself raise the APD. 0 means identical to the healthy reference; larger values mean "
    "a larger difference (a ratio to the variance of the healthy pattern, so it has no unit). Each phase is "
    "compared with healthy people in the same phase (the healthy range of the per-phase table, the grey band of "
    "the APD-per-phase figure): some phases have larger APDs than others even in healthy people, so the headline "
    "names the phases above their own healthy range, most above first (the largest ratio to the upper limit), "
    "rather than the phase with the largest APD."
)

Z_EXPLANATION = (
    "The healthy limit of a recording comes from the healthy training subjects, each scored without their own data "
    "on recordings cut like this one (the same number of gait cycles at the same walking speed or speeds): it is "
    "the value a new healthy person exceeds with probability {alpha:g} % (a prediction limit on the logarithmic "
    "scale); above it the gait is labelled abnormal. Because it rests on a few healthy people, the actual rate of "
    "false alarms is uncertain; the table gives its 90 % interval. z tells how many healthy standard deviations "
    "the APD lies above (positive) or below (negative) the healthy average of those recordings."
)

OUTSIDE_SPEEDS = (
    "{n} of the {total} cycles were slower or faster than every healthy training walk and were left out: the "
    "healthy APD at those speeds is not known, so only the {scored} cycles at the reference's speeds were scored."
)

BASELINE_EXPLANATION = (
    "For comparison, the average-template differences (the joint-velocity difference from a template "
    "fitted to the healthy cohort: a linear and a radial-basis-function template, normalised like the APD). "
    "Unlike the APD they also grow when a healthy person simply walks faster or slower."
)

BASELINE_NAMES = {"linear": "linear template", "rbf": "RBF-network template"}


def num(x: float | None) -> str:
    """A number as printed everywhere in the report: 3 significant digits, ``n/a`` when missing."""
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.3g}"


def signed(x: float | None) -> str:
    """A z value: two decimals with its sign, ``n/a`` when missing."""
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:+.2f}"


def mean_sd(mean: float, sd: float) -> str:
    """``mean \u00b1 SD``, both to the decimals that give the mean 3 significant digits."""
    if not math.isfinite(mean):
        return "n/a"
    decimals = max(0, 2 - int(math.floor(math.log10(abs(mean))))) if mean else 2
    text = f"{mean:.{decimals}f}"
    return text + (f" \u00b1 {sd:.{decimals}f}" if math.isfinite(sd) else "")


def ci(low: float, high: float) -> str:
    """A confidence interval as printed: ``low-high``."""
    return f"{num(low)}\u2013{num(high)}"


NOT_ASSESSABLE_EXPLANATION = (
    "These recordings could not be scored, so no APD and no normal/abnormal label is given for them. "
    "This says nothing about the gait itself: the recordings did not hold enough usable gait cycles."
)


def sentence(text: str) -> str:
    """A phrase as a sentence: capital first letter, final full stop."""
    text = text.strip()
    if not text:
        return text
    text = text[0].upper() + text[1:]
    return text if text.endswith((".", "!", "?")) else text + "."


def _above_limit(p) -> bool:
    """True when the phase's APD lies above the upper end of its healthy band (printed in bold red in the bars)."""
    return math.isfinite(p.band.sd_log) and p.apd > p.band.high


def times(ratio: float) -> str:
    """How many times its limit a value is, as the headline says it: 3 significant digits, whole numbers from 100,
    and "1000 or more" from 1000 (a ratio that large says only that the value is far outside; its digits would
    read as precision)."""
    if math.isfinite(ratio) and ratio >= 1000:
        return "1000 or more"
    return f"{ratio:.0f}" if math.isfinite(ratio) and ratio >= 100 else num(ratio)


def _phase_apd(p) -> str:
    """``"phase 1 (stance): APD 0.139, 5.33 times its healthy upper limit 0.0261"``."""
    return (f"phase {p.phase} ({p.name}): APD {num(p.apd)}, {times(p.apd / p.band.high)} times its healthy upper "
            f"limit {num(p.band.high)}")


def verdict(label: str, reason: str) -> str:
    """The leg's label in plain words with its reason (:mod:`gaitcli.labels`), before the APD's own sentence.

    >>> verdict("abnormal", "knee flexion excursion 20 deg smaller than healthy at 110 steps/min")
    'Abnormal: knee flexion excursion 20 deg smaller than healthy at 110 steps/min. APD:'
    """
    if label == "abnormal":
        return sentence(f"Abnormal: {reason}") + " APD:"
    return "Normal: every index lies within its healthy limit (the APD of each phase; the hip and knee curves " \
           "against healthy walking at this cadence). APD:"


def headline(*, label: str, apd_ci: tuple[float, float], threshold: float, phases: Sequence) -> str:
    """The plain-words verdict of an assessment, from the numbers of the APD-per-phase bars.

    Each phase is judged against healthy people in the same phase: the grey
    band of the bars, whose upper limit is ``exp(mean + factor SD)`` of the
    healthy log values (:class:`gaitcli.report._content.HealthyBand`).  A phase is *above* when its APD exceeds that limit (the
    bars print its value in bold red), and *most* above is the largest ratio
    ``APD_k / upper limit_k``, the gap between bar and band on the log axis.
    The phase with the largest APD is not necessarily the most deviant one
    (healthy people have larger APDs in some phases than in others), so when the
    tallest bar is not among the phases named it is named too, with its limit.

    Parameters
    ----------
    label : {"normal", "abnormal"}
    apd_ci : (float, float)
        Bootstrap interval of the overall APD.
    threshold : float
        The healthy threshold of the overall APD.
    phases : sequence of PhaseResult
        Per-phase APD with its :class:`HealthyBand` (``phase``, ``name``,
        ``apd``, ``band``), in phase order.

    Returns
    -------
    str
        Every number is printed by :func:`num`, as on the bars and in the tables.
    """
    above = sorted((p for p in phases if _above_limit(p)), key=lambda p: -p.apd / p.band.high)
    if label == "abnormal" and above:
        text = f"Deviates from the healthy reference, most in {_phase_apd(above[0])}."
        if len(above) > 1:
            text += " Also above the healthy range: " + "; ".join(map(_phase_apd, above[1:])) + "."
    elif label == "abnormal":
        text = "Deviates from the healthy reference overall, although no single phase lies above its healthy range."
    elif above:
        text = "Walks within the healthy range overall, but above it in " + "; ".join(map(_phase_apd, above)) + "."
    else:
        text = "Walks within the healthy range."
    tallest = max(phases, key=lambda p: p.apd, default=None)
    named = {p.phase for p in above}
    if (tallest is not None and tallest.phase not in named and (named or label == "abnormal")
            and math.isfinite(tallest.band.sd_log)):
        text += (f" The largest APD of any phase, {num(tallest.apd)} in phase {tallest.phase} ({tallest.name}), "
                 f"does not exceed its healthy upper limit {num(tallest.band.high)}.")
    low, high = apd_ci
    if low <= threshold <= high:
        text += " The confidence interval crosses the healthy threshold, so this label is uncertain."
    return text
