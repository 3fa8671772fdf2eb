"""Test support: what the APD-per-phase figure of a report shows, and the check that the words agree with it.

:func:`plotted_bars` records, while a report is rendered, the drawn content of
every APD-per-phase figure (tick labels, the number printed over each bar and
whether it is bold red, the bar tops, the grey healthy bands, the dashed
threshold line), read back from the matplotlib figure just before it becomes a
PNG.  :func:`check_headline` then parses a headline sentence and checks every
phase and number it names against that figure.
"""

from __future__ import annotations

import math
import re
from contextlib import contextmanager
from dataclasses import dataclass
from unittest import mock

import lxml.html
from matplotlib.colors import same_color

from gaitcli.report import _plots
from gaitcli.report._words import num, times

NUMBER = r"(\d+(?:\.\d+)?(?:e[+-]\d+)?)"
NAMED = re.compile(rf"phase (\d+) \(([^)]*)\): APD {NUMBER}, ({NUMBER[1:-1]}|1000 or more) times its healthy upper "
                   rf"limit {NUMBER}")
PHASE_FINDING = re.compile(r"APD in ([^;.]+?) (\d+\.\d) times its healthy limit")
TALLEST = re.compile(rf"The largest APD of any phase, {NUMBER} in phase (\d+) \(([^)]*)\), does not exceed its healthy "
                     rf"upper limit {NUMBER}\.")


@dataclass(frozen=True)
class Bar:
    """One group of the figure: tick label, printed value, bar top, bold red or not, top of the grey band."""

    label: str
    text: str
    value: float
    highlighted: bool
    band_top: float | None


@dataclass(frozen=True)
class Figure:
    """The phase bars (in tick order) and the overall bar of one subject and side, and the threshold line."""

    phases: tuple[Bar, ...]
    overall: Bar
    threshold: float
    limit_texts: tuple[str, ...] = ()  # the printed per-phase limits of the label, in phase order


def read_bars(fig) -> Figure:
    """Read a single-session APD-per-phase figure back from its artists."""
    (ax,) = fig.axes
    labels = [t.get_text().replace("\n", " ") for t in ax.get_xticklabels()]  # long phase names wrap
    bands, tops = {}, {}
    for r in ax.patches:
        centre = round(r.get_x() + r.get_width() / 2)
        if same_color(r.get_facecolor(), _plots.BAND):
            bands[centre] = r.get_y() + r.get_height()
        else:
            tops[centre] = r.get_y() + r.get_height()
    values = [t for t in ax.texts if not same_color(t.get_color(), _plots.PHASE_LIMIT)]
    limit_texts = tuple(t.get_text() for t in sorted(ax.texts, key=lambda t: t.xy[0])
                        if same_color(t.get_color(), _plots.PHASE_LIMIT))
    printed = {round(t.xy[0]): t for t in values}
    bars = [Bar(label, printed[i].get_text(), tops[i],
                printed[i].get_fontweight() == "bold" and same_color(printed[i].get_color(), _plots.ABOVE),
                bands.get(i)) for i, label in enumerate(labels)]
    (threshold,) = [c for c in ax.collections if same_color(c.get_color()[0], _plots.ABOVE)]
    assert labels[-1] == "overall APD" and len(printed) == len(labels) == len(tops)
    return Figure(tuple(bars[:-1]), bars[-1], float(threshold.get_segments()[0][0][1]), limit_texts)


@contextmanager
def plotted_bars():
    """Record :func:`read_bars` of every APD-per-phase figure drawn inside, keyed by (subject, side)."""
    shown: dict[tuple[str, str], Figure] = {}
    real_bars, real_png = _plots.phase_bars, _plots._png

    def spy(section, info):
        def grab(fig):
            shown[(section.subject, section.side)] = read_bars(fig)
            return real_png(fig)

        with mock.patch.object(_plots, "_png", grab):
            return real_bars(section, info)

    with mock.patch.object(_plots, "phase_bars", spy):
        yield shown


def check_headline(headline: str, figure: Figure) -> None:
    """Assert that the headline names exactly the bold red phases, most above first, with the figure's numbers.

    A headline of a row with the combined label (issue #33) starts with its verdict and reason, then
    ``APD:`` and the APD's own sentence, which is checked here against the bars."""
    if " APD: " in headline:
        verdict, headline = headline.split(" APD: ", 1)
        assert verdict.startswith(("Abnormal: ", "Normal: ")), verdict
        for where, ratio in PHASE_FINDING.findall(verdict):  # the reason's ratio is printed at that phase's limit
            (k,) = [k for k, bar in enumerate(figure.phases) if bar.label.split(": ", 1)[1] == where]
            assert figure.limit_texts[k].endswith(f" ({ratio} x)"), (verdict, figure.limit_texts)
    deviates = headline.startswith("Deviates from the healthy reference")
    assert deviates == (figure.overall.value > figure.threshold), (headline, figure.overall, figure.threshold)
    assert deviates or headline.startswith("Walks within the healthy range")
    above = [(k, bar) for k, bar in enumerate(figure.phases, 1) if bar.highlighted]
    above.sort(key=lambda kb: -kb[1].value / kb[1].band_top)
    named = NAMED.findall(headline)
    assert [int(k) for k, *_ in named] == [k for k, _ in above], (headline, figure)
    for (k, name, apd, ratio, limit), (_, bar) in zip(named, above):
        assert bar.label == f"{k}: {name}"
        assert apd == bar.text
        assert limit == num(bar.band_top)
        assert ratio == times(bar.value / bar.band_top)
        assert bar.value > bar.band_top
    if deviates and above:
        assert headline.startswith(f"Deviates from the healthy reference, most in phase {above[0][0]} ")
    k_tall, tallest = max(enumerate(figure.phases, 1), key=lambda kb: kb[1].value)
    clause = TALLEST.findall(headline)
    if (above or deviates) and not tallest.highlighted and tallest.band_top is not None:
        assert clause == [(tallest.text, str(k_tall), tallest.label.split(": ", 1)[1], num(tallest.band_top))], headline
        assert tallest.value <= tallest.band_top
    else:
        assert clause == [], headline
    assert all(math.isfinite(bar.value) for bar in figure.phases)


def html_headlines(html: str) -> dict[tuple[str, str], str]:
    """(subject, side) -> headline of its first assessment in an HTML report."""
    doc = lxml.html.fromstring(html)
    return {(s.get("data-subject"), s.get("data-side")):
            " ".join(s.xpath('.//p[@class="verdict"]')[0].text_content().split())
            for s in doc.xpath('//section[@data-section="subject"]')}


def markdown_headlines(md: str) -> dict[tuple[str, str], str]:
    """(subject, side) -> headline of its first assessment in a Markdown report."""
    out, key = {}, None
    for line in md.splitlines():
        if m := re.fullmatch(r"## (.+), (left|right) leg", line):
            key = (re.sub(r"\\(.)", r"\1", m[1]), m[2])  # Markdown escapes of the subject name
        elif key and key not in out and (m := re.fullmatch(r"\*\*(.+)\*\*", line)):
            out[key] = re.sub(r"\\(.)", r"\1", m[1])
    return out
