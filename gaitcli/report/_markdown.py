"""The report as Markdown: the same sections, words and numbers as the HTML, without the figures.

Figures are left out (a note says so and points to the HTML form); every table
is printed by :mod:`._tables`, so the numbers match the HTML exactly.

Every string that comes from data goes through :func:`text`: line breaks and
other control characters become spaces (a subject cannot start a heading or
a block), ``& < >`` become HTML entities (no raw HTML such as ``<script>``)
and the Markdown punctuation ``\\ ` * _ [ ] |`` is backslash-escaped (no
emphasis, code, links or table cells from data).
"""

from __future__ import annotations

import re

from gaitcli.report import _tables, _words
from gaitcli.report._content import Assessment, Report, SubjectSection

FIGURE_NOTE = ("*Figures (APD per phase, hip and knee curves, phase plane, session trend) are in the HTML "
               "report: `gait report ... --format html`.*")


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;"}
_PUNCTUATION = re.compile(r"([\\`*_\[\]|])")


def text(value) -> str:
    """``value`` as inert inline Markdown text: one line, no HTML, no Markdown syntax."""
    one_line = _CONTROL.sub(" ", str(value))
    return _PUNCTUATION.sub(r"\\\1", "".join(_ENTITIES.get(c, c) for c in one_line))


def _table(table: _tables.Table) -> str:
    lines = ["| " + " | ".join(map(text, table.header)) + " |", "|" + "---|" * len(table.header)]
    lines += ["| " + " | ".join(map(text, row)) + " |" for row in table.rows]
    return "\n".join(lines)


def _assessment(a: Assessment) -> list[str]:
    title = f"Session {a.score.group}" if a.score.group else "All recordings"
    out = [f"### {text(title)}", "", f"**{text(a.headline)}**", "",
           f"APD {_words.num(a.score.apd)} (95 % interval {_words.ci(*a.score.apd_ci)}), z {_words.signed(a.score.z)}, "
           f"result **{text(a.score.label)}** (healthy threshold {_words.num(a.score.threshold)}).", ""]
    out += [f"> {text(n)}" for n in a.notes] + ([""] if a.notes else [])
    out += ["#### APD per phase", "", _table(_tables.phases(a)), "",
            "#### All scores", "", _table(_tables.scores(a)), "",
            *(["#### Personal healthy reference", "", f"**{text(a.score.personal.sentence())}**", "",
               _table(_tables.personal(a)), "", text(_tables.PERSONAL_NOTE), ""] if a.score.personal else []),
            "#### Spatiotemporal parameters", "", _table(_tables.spatiotemporal(a)), "",
            text(_tables.cycle_counts(a)), "",
            "#### Recordings", "", _table(_tables.files(a)), ""]
    return out


def _section(s: SubjectSection) -> list[str]:
    out = [f"## {text(s.subject)}, {text(s.side)} leg", ""]
    if s.has_trend:
        trend = _tables.Table(("Session", "APD", "95 % interval", "z", "Result"),
                              tuple((a.score.group or "\u2013", _words.num(a.score.apd), _words.ci(*a.score.apd_ci),
                                     _words.signed(a.score.z), a.score.label) for a in s.assessments),
                              ("group", "apd", "apd_ci", "z", "label"))
        out += ["### APD over sessions", "", _table(trend), ""]
    for a in s.assessments:
        out += _assessment(a)
    return out


def render_markdown(report: Report) -> str:
    """The whole report as Markdown text."""
    info = report.model
    names = "; ".join(f"phase {k}: {text(n)}" for k, n in enumerate(info.phase_names, 1))
    out = ["# Gait assessment: approximate policy difference", "",
           f"Report date {text(report.date)} \u00b7 gaitcli {text(report.software_version)}", "", FIGURE_NOTE, "",
           "## Summary", "", _table(_tables.summary(report)), "",
           *(["## Not assessable", "", _words.NOT_ASSESSABLE_EXPLANATION, "",
              _table(_tables.not_assessable(report)), ""] if report.not_assessable else []),
           "## How to read this report", "", _words.APD_EXPLANATION, "",
           _words.Z_EXPLANATION.format(alpha=100 * info.alpha), "", _words.BASELINE_EXPLANATION, "",
           f"The gait cycle runs from heel strike to the next heel strike of the same foot ({names}).", ""]
    for s in report.sections:
        out += _section(s)
    out += ["## Data provenance", "", _table(_tables.model(info, report)), ""]
    if info.training_files:
        out += ["### Training recordings", "",
                _table(_tables.Table(("Training recording", "SHA-256"),
                                     tuple((f.path, f.sha256) for f in info.training_files), ("path", "sha256"))), ""]
    return "\n".join(out)
