"""The report as one self-contained HTML file (inline CSS, figures as base64 PNG, no network).

Readable on a laptop screen and printable (A4, one subject per page). Every
number is printed by :mod:`._tables` / :mod:`._words`; table cells carry a
``data-field`` attribute and each part a ``data-section`` attribute, so the
file can also be checked by a program.

Everything that comes from data (subjects, sessions, file names, baseline
keys, labels, notes, model fields) is escaped with :func:`html.escape`
(``& < > " '``), in text and in attribute values alike; no attribute value
is written without it.
"""

from __future__ import annotations

import base64
from html import escape

from gaitcli.report import _plots, _tables, _words
from gaitcli.report._content import Assessment, Report, SubjectSection

CSS = """
:root { --ink: #1d1d1f; --muted: #5f6368; --line: #d0d4d9; --ok: #1a7f37; --bad: #b2182b; --band: #f3f4f6; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--ink);
       margin: 0 auto; padding: 24px 28px 48px; max-width: 1040px; }
h1 { font-size: 1.6em; margin: 0 0 4px; }
h2 { font-size: 1.3em; margin: 1.6em 0 .5em; padding-bottom: 4px; border-bottom: 2px solid var(--ink); }
h3 { font-size: 1.1em; margin: 1.3em 0 .4em; }
h4 { font-size: 1em; margin: 1.1em 0 .3em; color: var(--muted); }
p { margin: .4em 0; }
.meta, .note, figcaption { color: var(--muted); font-size: .9em; }
table { border-collapse: collapse; margin: .4em 0 .8em; font-size: .92em; }
th, td { text-align: left; padding: 3px 10px 3px 0; border-bottom: 1px solid var(--line); vertical-align: top; }
th { font-weight: 600; }
td.num { font-variant-numeric: tabular-nums; }
.hash { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: .8em; word-break: break-all; }
figure { margin: .6em 0 1em; }
figure img { display: block; max-width: 100%; height: auto; }
.headline { border-left: 6px solid var(--ok); background: var(--band); padding: 10px 16px; margin: .6em 0 1em; }
.headline.abnormal { border-left-color: var(--bad); }
.verdict { font-size: 1.15em; font-weight: 600; margin: 0 0 .3em; }
.keynums { display: flex; flex-wrap: wrap; gap: 6px 26px; margin: .4em 0; }
.keynums div { min-width: 110px; }
.keynums .k { display: block; color: var(--muted); font-size: .8em; }
.keynums .v { font-size: 1.25em; font-weight: 600; font-variant-numeric: tabular-nums; }
.label-normal { color: var(--ok); } .label-abnormal { color: var(--bad); }
.warn { color: var(--bad); font-weight: 600; }
.pair { display: flex; flex-wrap: wrap; gap: 0 28px; align-items: flex-start; }
.assessment { border-top: 1px dashed var(--line); margin-top: 1.2em; }
nav ol { margin: .3em 0; padding-left: 1.4em; }
a { color: #0b57d0; }
details summary { cursor: pointer; color: var(--muted); }
@page { size: A4; margin: 14mm 12mm; }
@media print {
  body { font-size: 10.5pt; max-width: none; padding: 0; }
  nav, details summary { display: none; }
  details { display: block; }
  section.subject { break-before: page; }
  figure, table, .headline { break-inside: avoid; }
  h2, h3, h4 { break-after: avoid; }
  a { color: inherit; text-decoration: none; }
  .headline { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
}
"""


def _table(table: _tables.Table, *, cls: str = "", numeric: tuple[str, ...] = ()) -> str:
    head = "".join(f"<th>{escape(str(h))}</th>" for h in table.header)
    body = []
    keys = table.keys or ("",) * len(table.rows)
    for key, row in zip(keys, table.rows):
        cells = []
        for field, cell in zip(table.fields, row):
            klass = ' class="hash"' if field == "sha256" or key == "model_sha256" else (
                ' class="num"' if field in numeric else "")
            cells.append(f'<td data-field="{escape(str(field))}"{klass}>{escape(str(cell))}</td>')
        body.append((f'<tr data-key="{escape(str(key))}">' if key else "<tr>") + "".join(cells) + "</tr>")
    attr = f' class="{escape(cls)}"' if cls else ""
    return f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _figure(plot: _plots.Plot, name: str) -> str:
    data = base64.b64encode(plot.png).decode("ascii")
    return (f'<figure data-plot="{escape(name)}"><img src="data:image/png;base64,{data}" alt="{escape(plot.alt)}">'
            f"<figcaption>{escape(plot.caption)}</figcaption></figure>")


def _headline(a: Assessment) -> str:
    keys = [
        ("APD", _words.num(a.score.apd), "apd"),
        ("95 % interval", _words.ci(*a.score.apd_ci), "apd_ci"),
        ("z", _words.signed(a.score.z), "z"),
        ("result", a.score.label, "label"),
    ] + [(_words.BASELINE_NAMES.get(k, k), _words.num(v), f"baseline_{k}") for k, v in sorted(a.score.baselines.items())]
    nums = "".join(
        f'<div><span class="k">{escape(k)}</span><span class="v{escape(" label-" + a.score.label) if f == "label" else ""}" '
        f'data-field="{escape(f)}">{escape(v)}</span></div>'
        for k, v, f in keys
    )
    notes = "".join(f'<p class="warn">{escape(n)}</p>' for n in a.notes)
    return (f'<div class="headline {escape(a.score.label)}" data-section="headline"><p class="verdict">{escape(a.headline)}</p>'
            f'<div class="keynums">{nums}</div>'
            f'<p class="note">Healthy threshold {escape(_words.num(a.score.threshold))}; the template baselines are shown for '
            f"comparison only (they are not corrected for walking speed).</p>{notes}</div>")


def _assessment(a: Assessment, report: Report, colour: str) -> str:
    info = report.model
    title = f"Session {a.score.group}" if a.score.group else "All recordings"
    parts = [f'<article class="assessment" data-section="assessment" data-group="{escape(a.score.group)}">',
             f"<h3>{escape(title)}</h3>", _headline(a),
             '<div class="pair"><section data-section="phases"><h4>APD per phase</h4>',
             _table(_tables.phases(a), numeric=("apd_phase", "healthy", "z_phase")), "</section>",
             '<section data-section="scores"><h4>All scores</h4>',
             _table(_tables.scores(a), numeric=("value",)), "</section></div>"]
    if a.score.gait.curves.shape[0]:
        parts += ['<section data-section="curves"><h4>Hip and knee flexion over the gait cycle</h4>',
                  _figure(_plots.curves(a, info, colour), "curves"), "</section>",
                  '<section data-section="phase-plane"><h4>Movement pattern and the healthy reference policy</h4>',
                  _figure(_plots.phase_plane(a, info), "phase-plane"), "</section>"]
    else:
        parts.append('<p class="warn">No accepted cycles in the recordings: no curves to draw.</p>')
    if a.score.personal is not None:  # issue #22
        parts += ['<section data-section="personal"><h4>Personal healthy reference</h4>',
                  f'<p class="verdict" data-field="personal_sentence">{escape(a.score.personal.sentence())}</p>',
                  _figure(_plots.personal(a, info, colour), "personal"),
                  _table(_tables.personal(a), numeric=("hip_rms", "knee_rms", "hip_mean", "knee_mean", "hip_end",
                                                       "knee_end", "hip_template", "knee_template")),
                  f'<p class="note">{escape(_tables.PERSONAL_NOTE)}</p></section>']
    parts += ['<section data-section="spatiotemporal"><h4>Spatiotemporal parameters</h4>',
              _table(_tables.spatiotemporal(a), numeric=("scored", "other")),
              f'<p class="note">{escape(_tables.cycle_counts(a))} Mean \u00b1 SD over accepted cycles; cadence in '
              "steps per minute (120 / stride time); symmetry index 100 (L \u2212 R) / (\u00bd (L + R)), 0 = "
              "symmetric.</p></section>",
              '<section data-section="files"><h4>Recordings</h4>', _table(_tables.files(a)), "</section>",
              "</article>"]
    return "".join(parts)


def _section(s: SubjectSection, report: Report) -> str:
    info = report.model
    parts = [f'<section class="subject" id="{escape(s.anchor)}" data-section="subject" data-subject="{escape(s.subject)}" '
             f'data-side="{escape(s.side)}">', f"<h2>{escape(s.subject)}, {escape(s.side)} leg</h2>"]
    if s.has_trend:
        parts += ['<section data-section="trend"><h3>APD over sessions</h3>',
                  _figure(_plots.trend(s, info), "trend"), "</section>"]
    parts += ['<section data-section="phase-bars"><h3>APD per phase against healthy people</h3>',
              _figure(_plots.phase_bars(s, info), "phase-bars"), "</section>"]
    colours = _plots.SESSION_COLOURS
    parts += [_assessment(a, report, colours[i % len(colours)]) for i, a in enumerate(s.assessments)]
    parts.append("</section>")
    return "".join(parts)


def _about(report: Report) -> str:
    names = "; ".join(f"phase {k}: {n}" for k, n in enumerate(report.model.phase_names, 1))
    return ('<section data-section="about"><h2>How to read this report</h2>'
            f"<p>{escape(_words.APD_EXPLANATION)}</p>"
            f"<p>{escape(_words.Z_EXPLANATION.format(alpha=100 * report.model.alpha))}</p>"
            f"<p>{escape(_words.BASELINE_EXPLANATION)}</p>"
            f"<p>The gait cycle runs from heel strike to the next heel strike of the same foot and is split into "
            f"phases ({escape(names)}).</p></section>")


def _provenance(report: Report) -> str:
    info = report.model
    training = _tables.Table(("Training recording", "SHA-256"),
                             tuple((f.path, f.sha256) for f in info.training_files), ("path", "sha256"))
    return ('<section data-section="provenance"><h2>Data provenance</h2>' + _table(_tables.model(info, report))
            + f"<details><summary>{len(info.training_files)} training recordings of the reference model</summary>"
            + _table(training) + "</details></section>")


def render_html(report: Report) -> str:
    """The whole report as an HTML document (UTF-8 text)."""
    nav = "".join(f'<li><a href="#{escape(s.anchor)}">{escape(s.subject)}, {escape(s.side)} leg</a></li>'
                  for s in report.sections)
    body = [
        "<header><h1>Gait assessment: approximate policy difference</h1>",
        f'<p class="meta">Report date {escape(report.date)} \u00b7 gaitcli {escape(report.software_version)} '
        f"\u00b7 reference model {escape(_model_name(report))} ({len(report.model.cohort_subjects)} healthy "
        "subjects)</p></header>",
        '<section data-section="summary"><h2>Summary</h2>',
        _table(_tables.summary(report), numeric=("apd", "apd_ci", "z")),
        f"<nav><ol>{nav}</ol></nav></section>",
        *(('<section data-section="not-assessable"><h2>Not assessable</h2>'
            f"<p>{escape(_words.NOT_ASSESSABLE_EXPLANATION)}</p>" + _table(_tables.not_assessable(report))
            + "</section>",) if report.not_assessable else ()),
        _about(report),
        *(_section(s, report) for s in report.sections),
        _provenance(report),
    ]
    return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>Gait report {escape(report.date)}</title><style>{CSS}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")


def _model_name(report: Report) -> str:
    """The model file's name as shown in the header."""
    return report.model.file.path.replace("\\", "/").rsplit("/", 1)[-1]
