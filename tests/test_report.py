"""The clinical report (gaitcli.report): sections and numbers of HTML, Markdown and JSON, and the score reader.

A small simulated cohort (3 healthy subjects x 2 cadences x 6 cycles, left leg)
is trained once per session; one more subject is scored in two sessions.
"""

from __future__ import annotations

import base64
import io
import json
import struct

import lxml.html
import pytest

from gaitcli.dataset import InputFile, sha256_file
from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.learning import Step1Options
from gaitcli.model import ReferenceModel
from gaitcli.report import build_report, load_score_rows, write_report
from gaitcli.report._words import ci, num, signed
from gaitcli.samples import collect_samples
from gaitcli.scoring import SubjectScore, score_legs
from gaitcli.simulate import simulate_dataset

DATE = "2000-01-02"
SESSIONS = ("2024-01-15", "2024-06-20")


def _legs(items, pipeline):
    return [lc for item in items for lc in pipeline.analyse_file(item, "left")]


def S(rows):
    """Score rows (dicts, as in the JSON lines) as the SubjectScore objects reports are built from."""
    return [SubjectScore.from_json(r, file="test", line=i) for i, r in enumerate(rows, start=1)]


@pytest.fixture(scope="session")
def scored(tmp_path_factory):
    """(rows of two sessions of S4, model, model path, score JSON-lines path)."""
    root = tmp_path_factory.mktemp("report")
    ref = simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(95, 115), n_cycles=6, seed=1)
    model = ReferenceModel(step1=Step1Options(n_rbf=(10,)), n_rbf_step2=20, side="left")
    train_items = [InputFile(p, p.parent.name) for p in ref]
    legs = _legs(train_items, model.pipeline)
    model.fit(collect_samples(legs), files=[{"path": str(p), "subject": p.parent.name, "sha256": sha256_file(p)}
                                            for p in ref])
    model_path = root / "m.gaitref"
    model.save(model_path)
    model = ReferenceModel.load(model_path)
    items = []
    for i, session in enumerate(SESSIONS):
        (path,) = simulate_dataset(root / session, subjects=["S4"], cadences=(100,), n_cycles=6, seed=10 + i)
        items.append(InputFile(path, "S4", session=session))
    results = score_legs(model, _legs(items, model.pipeline), by="session", model_sha256=sha256_file(model_path))
    rows = [r.to_json() for r in results]
    jsonl = root / "scores.jsonl"
    jsonl.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows, model, model_path, jsonl


@pytest.fixture(scope="session")
def html_two(scored):
    rows, model, path, _ = scored
    return lxml.html.fromstring(build_report(S(rows), model, model_path=path, fmt="html", report_date=DATE))


@pytest.fixture(scope="session")
def html_one(scored):
    rows, model, path, _ = scored
    return lxml.html.fromstring(build_report(S(rows[:1]), model, model_path=path, fmt="html", report_date=DATE))


def _text(el) -> str:
    return " ".join(el.text_content().split())


def _assessment(doc, row):
    (section,) = doc.xpath(f'//section[@data-section="subject"][@data-subject="{row["subject"]}"]'
                           f'[@data-side="{row["side"]}"]')
    (art,) = section.xpath(f'.//article[@data-section="assessment"][@data-group="{row["group"]}"]')
    return art


def _fields(el, field):
    return [_text(e) for e in el.xpath(f'.//*[@data-field="{field}"]')]


def test_html_headline_and_phase_numbers_match_the_scores(scored, html_two):
    rows = scored[0]
    assert [r["group"] for r in rows] == list(SESSIONS)
    for row in rows:
        art = _assessment(html_two, row)
        (head,) = art.xpath('.//*[@data-section="headline"]')
        assert _fields(head, "apd") == [num(row["apd"])]
        assert _fields(head, "apd_ci") == [ci(*row["apd_ci"])]
        assert _fields(head, "z") == [signed(row["z"])]
        assert _fields(head, "label") == [row["label"]]
        for name, value in row["baselines"].items():
            assert _fields(head, f"baseline_{name}") == [num(value)]
        verdict = _text(head.xpath('.//p[@class="verdict"]')[0])
        # the leg's verdict and reason (issue #33), then the APD's own sentence
        assert verdict.startswith("Normal: " if row["label"] == "normal" else "Abnormal: ")
        apd_sentence = verdict.split(" APD: ", 1)[1]
        assert apd_sentence.startswith("Walks within the healthy range" if row["apd_label"] == "normal"
                                       else "Deviates")
        (phases,) = art.xpath('.//section[@data-section="phases"]')
        assert _fields(phases, "apd_phase") == [num(v) for v in row["apd_phase"]]
        assert _fields(phases, "name") == ["stance", "pre-swing to mid-swing", "mid-swing to heel strike"]
        (scores,) = art.xpath('.//section[@data-section="scores"]')
        threshold = scores.xpath('.//tr[@data-key="threshold"]/td[@data-field="value"]')
        assert [_text(t) for t in threshold] == [num(row["threshold"])]
    text = _text(html_two)
    assert "does not by itself raise the APD" in text
    summary = html_two.xpath('//section[@data-section="summary"]')[0]
    assert _fields(summary, "apd") == [num(r["apd"]) for r in rows]


def _drawn_texts(plot: str, build) -> list:
    """(the plot's first argument, [(axes title, text, bold red, colour)], [y tick labels]) of every figure ``plot``
    draws in ``build``."""
    from unittest import mock

    from matplotlib.colors import same_color

    from gaitcli.report import _plots

    drawn, real_plot, real_png = [], getattr(_plots, plot), _plots._png

    def spy(first, *args, **kwargs):
        def grab(fig):
            fig.canvas.draw()  # the tick labels
            drawn.append((first, [(ax.get_title(), t.get_text(), t.get_fontweight() == "bold"
                                   and same_color(t.get_color(), _plots.ABOVE), t.get_color())
                                  for ax in fig.axes for t in ax.texts],
                          [t.get_text() for ax in fig.axes for t in ax.get_yticklabels() if t.get_text()]))
            return real_png(fig)

        with mock.patch.object(_plots, "_png", grab):
            return real_plot(first, *args, **kwargs)

    with mock.patch.object(_plots, plot, spy):
        build()
    return drawn


def test_curves_print_each_kinematic_deviation_and_bars_each_phase_limit(scored):
    """The joint curves print every kinematic feature's deviation from healthy at the leg's cadence (the label's
    numbers, whole degrees; bold red exactly where it is beyond its limit), and the APD bars print each phase's
    limit of the label beside its dotted line; the log axis is labelled in plain numbers."""
    from matplotlib.colors import same_color

    from gaitcli.report import _plots

    rows, model, path, _ = scored
    build = lambda: build_report(S(rows), model, model_path=path, fmt="html", report_date=DATE)  # noqa: E731
    curves = _drawn_texts("curves", build)
    assert len(curves) == len(rows)
    for a, texts, _ in curves:
        kin = a.score.kinematics
        assert kin is not None and len(kin.names) == 8
        want = sorted((f"{n.split()[0].capitalize()} flexion",
                       (f"excursion {d:+.0f} deg" if n.endswith("excursion") else f"{d:+.0f} deg"), bool(f))
                      for n, d, f in zip(kin.names, kin.deviation_deg, kin.flagged))
        assert sorted((title, text, red) for title, text, red, _ in texts if text.endswith(" deg")) == want
    bars = _drawn_texts("phase_bars", build)
    assert len(bars) == 1  # one subject and side, two sessions
    for section, texts, ticks in bars:
        assert ticks and all(t == num(float(t)) for t in ticks), ticks  # plain numbers, no mathtext source
        want = [num(limit) + (f" ({p.apd / limit:.1f} x)" if p.apd > limit else "")
                for a in section.assessments for p, limit in zip(a.phases, a.score.apd_phase_threshold, strict=True)]
        assert len(want) == 3 * len(section.assessments) == 6
        assert [t for _, t, _, colour in texts if same_color(colour, _plots.PHASE_LIMIT)] == want


def test_ratios_to_the_limit_read_as_words_not_false_precision():
    from gaitcli.report._words import times

    assert [times(r) for r in (5.333, 53.33, 533.3, 999.7, 1000.0, 1.27e6)] == [
        "5.33", "53.3", "533", "1000", "1000 or more", "1000 or more"]


def test_cycles_left_out_for_their_speed_are_said_in_plain_words(scored):
    rows, model, path, _ = scored
    row = dict(rows[0], cycles_outside_reference=2)
    doc = lxml.html.fromstring(build_report(S([row]), model, model_path=path, fmt="html", report_date=DATE))
    text = _text(_assessment(doc, row))
    n = row["n_cycles"]
    assert (f"2 of the {n + 2} cycles were slower or faster than every healthy training walk and were left out"
            in text)
    assert f"only the {n} cycles at the reference's speeds were scored" in text
    cells = [[_text(td) for td in tr.xpath("./th|./td")] for tr in _assessment(doc, row).xpath(".//tr")]
    assert [c for c in cells if c[0].startswith("Cycles left out")] == [
        ["Cycles left out (outside the reference's speeds)", f"2 of {n + 2}"]]
    alone = lxml.html.fromstring(build_report(S(rows[:1]), model, model_path=path, fmt="html", report_date=DATE))
    assert "were left out" not in _text(_assessment(alone, rows[0]))


def test_html_spatiotemporal_and_provenance(scored, html_two):
    rows, model, model_path, _ = scored
    art = _assessment(html_two, rows[0])
    (st,) = art.xpath('.//section[@data-section="spatiotemporal"]')
    params = _fields(st, "parameter")
    for name in ("Stride time (s)", "Cadence (steps/min)", "Stance (% of cycle)", "Walking speed (m/s)",
                 "Stride time symmetry index (%)"):
        assert name in params
    cadence = _fields(st, "scored")[params.index("Cadence (steps/min)")]
    assert 80 < float(cadence.split()[0]) < 130
    (files,) = art.xpath('.//section[@data-section="files"]')
    assert _fields(files, "sha256") == [sha256_file(f) for f in rows[0]["files"]]
    (prov,) = html_two.xpath('//section[@data-section="provenance"]')
    text = _text(prov)
    assert sha256_file(model_path) in text and DATE in text
    assert "3 healthy subjects (S1, S2, S3)" in text and f"{model.cohort_['n_cycles']} cycles" in text


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_html_plots_are_embedded_png_images(html_two):
    figures = html_two.xpath("//figure[@data-plot]")
    names = [f.get("data-plot") for f in figures]
    assert names.count("trend") == 1 and names.count("phase-bars") == 1
    assert names.count("curves") == 2 and names.count("phase-plane") == 2
    for fig in figures:
        (img,) = fig.xpath(".//img")
        src = img.get("src")
        assert src.startswith("data:image/png;base64,")
        width, height = _png_size(base64.b64decode(src.split(",", 1)[1]))
        assert width > 300 and height > 200
        assert img.get("alt") and _text(fig.xpath(".//figcaption")[0])


def test_html_is_self_contained(html_two):
    assert not html_two.xpath("//script | //link | //iframe")
    for attr in html_two.xpath("//@src | //@href"):
        assert attr.startswith(("data:", "#")), attr
    assert "@media print" in html_two.xpath("//style")[0].text


def test_trend_section_only_with_several_sessions(scored, html_two, html_one):
    rows, model, path, _ = scored
    assert len(html_two.xpath('//section[@data-section="trend"]')) == 1
    assert not html_one.xpath('//section[@data-section="trend"]')
    assert not html_one.xpath('//figure[@data-plot="trend"]')
    one = json.loads(build_report(S(rows[:1]), model, model_path=path, fmt="json", report_date=DATE))
    assert one["subjects"][0]["trend"] is False
    md_one = build_report(S(rows[:1]), model, model_path=path, fmt="md", report_date=DATE)
    assert "APD over sessions" not in md_one


def test_markdown_and_json_carry_the_same_numbers(scored, html_two):
    rows, model, path, _ = scored
    md = build_report(S(rows), model, model_path=path, fmt="md", report_date=DATE)
    doc = json.loads(build_report(S(rows), model, model_path=path, fmt="json", report_date=DATE))
    assert "APD over sessions" in md and DATE in md and sha256_file(path) in md
    assert doc["date"] == DATE and doc["model"]["sha256"] == sha256_file(path)
    (subject,) = doc["subjects"]
    assert subject["trend"] is True
    for row, a in zip(rows, subject["assessments"]):
        assert a["group"] == row["group"]
        assert a["apd"] == row["apd"] and a["apd_ci"] == row["apd_ci"] and a["z"] == row["z"]
        assert a["label"] == row["label"] and a["baselines"] == row["baselines"]
        assert [p["apd"] for p in a["phases"]] == row["apd_phase"]
        assert [f["sha256"] for f in a["files"]] == [sha256_file(f) for f in row["files"]]
        art = _assessment(html_two, row)
        assert a["headline"] == _text(art.xpath('.//p[@class="verdict"]')[0])
        assert f"APD {num(row['apd'])} (95 % interval {ci(*row['apd_ci'])}), z {signed(row['z'])}" in md
        for v in row["apd_phase"]:
            assert f"| {num(v)} |" in md
        for cell in _fields(art.xpath('.//section[@data-section="spatiotemporal"]')[0], "scored"):
            assert f"| {cell} |" in md
        cadence = next(p for p in a["spatiotemporal"]["parameters"] if p["name"] == "Cadence")
        assert 80 < cadence["mean"] < 130
        assert len(a["curves"]["hip_knee_flexion_mean_deg"]) == 101


def test_write_report_picks_the_format_from_the_name(scored, tmp_path):
    rows, model, path, jsonl = scored
    out = write_report(load_score_rows([jsonl]), model, model_path=path, out=tmp_path / "r.md", report_date=DATE)
    assert out.read_text().startswith("# Gait assessment")
    assert [p.name for p in tmp_path.iterdir()] == ["r.md"]
    with pytest.raises(GaitUsageError, match="unknown report format"):
        build_report(S(rows), model, model_path=path, fmt="pdf")


def test_scores_of_another_model_are_refused(scored):
    rows, model, path, _ = scored
    other = dict(rows[0], model_sha256="0" * 64)
    with pytest.raises(GaitUsageError, match="scored with model sha256 000000000000"):
        build_report(S([other]), model, model_path=path, fmt="json")
    with pytest.raises(GaitUsageError, match="scored twice"):
        build_report(S([rows[0], rows[0]]), model, model_path=path, fmt="json")


def test_report_needs_no_recordings(scored):
    """Issue #19: a report is made from the score rows alone (recordings moved or deleted)."""
    rows, model, path, _ = scored
    gone = [dict(r, files=[f"/nonexistent/{i}.mvnx" for i, _ in enumerate(r["files"])]) for r in rows]
    a = json.loads(build_report(S(rows), model, model_path=path, fmt="json", report_date=DATE))
    b = json.loads(build_report(S(gone), model, model_path=path, fmt="json", report_date=DATE))
    for sa, sb in zip(a["subjects"], b["subjects"]):
        for x, y in zip(sa["assessments"], sb["assessments"]):
            x.pop("files"), y.pop("files")
            assert x == y


# ---------------------------------------------------------------- reading score lines


def test_load_score_rows_reads_files_and_stdin(scored):
    rows, _, _, jsonl = scored
    text = jsonl.read_text()
    assert [r.to_json() for r in load_score_rows([jsonl])] == rows
    assert [r.to_json() for r in load_score_rows(["-"], stdin=io.StringIO("\n" + text + "\n"))] == rows


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('{"subject": "S4",', "not valid JSON"),
        ("[1, 2]", "a JSON list; expected an object"),
        ("{}", "no key 'subject'"),
        ('{"apd": -1}', None),
    ],
)
def test_malformed_score_lines_name_file_and_line(scored, tmp_path, line, message):
    good = scored[3].read_text().splitlines()[0]
    bad = tmp_path / "bad.jsonl"
    bad.write_text(good + "\n" + line + "\n")
    with pytest.raises(GaitDataError) as info:
        load_score_rows([bad])
    text = str(info.value)
    assert text.startswith(f"{bad}: line 2: ") and "\n" not in text
    if message:
        assert message in text


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"apd": "high"}, 'apd is "high"; expected a positive number'),
        ({"apd_ci": [0.2, 0.1]}, "apd_ci is [0.2, 0.1]; expected [low, high]"),
        ({"label": "maybe"}, 'label is "maybe"; expected "normal" or "abnormal"'),
        ({"apd_phase": [0.1]}, "1 apd_phase values for 3 phases"),
        ({"side": "both"}, 'expected "left" or "right"'),
    ],
)
def test_wrong_values_are_named(scored, change, message):
    row = dict(scored[0][0], **change)
    with pytest.raises(GaitDataError, match=r"^<stdin>: line 1: ") as info:
        load_score_rows(["-"], stdin=io.StringIO(json.dumps(row) + "\n"))
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"n_cycles": int("9" * 400)}, "n_cycles of 400 digits is more than the {curves} accepted cycles"),
        ({"n_cycles": "curves+1"}, "n_cycles {curves+1} is more than the {curves} accepted cycles"),
        ({"n_samples": "n_cycles-1"}, "n_cycles {n_cycles} is more than n_samples {n_cycles-1}"),
        ({"gait": "n_candidate+1"}, "{curves} curves, {n_candidate+1} accepted and {n_candidate} candidate cycles"),
    ],
)
def test_counts_that_cannot_be_true_are_refused(scored, change, message):
    """Counts are checked against each other and against the cycles the row carries curves of (issue #34)."""
    row = json.loads(json.dumps(scored[0][0]))
    known = {"curves": len(row["gait"]["curves_deg"]), "n_cycles": row["n_cycles"],
             "n_candidate": row["gait"]["n_candidate"]}
    assert row["n_cycles"] <= known["curves"] == row["gait"]["n_accepted"] <= known["n_candidate"]
    (key, value), = change.items()
    if key == "gait":
        row["gait"]["n_accepted"] = eval(value, {}, known)
    else:
        row[key] = eval(value, {}, known) if isinstance(value, str) else value
    with pytest.raises(GaitDataError, match=r"^<stdin>: line 1") as info:
        load_score_rows(["-"], stdin=io.StringIO(json.dumps(row) + "\n"))
    assert message.format(**{k: eval(k, {}, known) for k in ("curves", "curves+1", "n_cycles", "n_cycles-1",
                                                             "n_candidate", "n_candidate+1")}) in str(info.value)


def test_number_beyond_pythons_digit_limit_is_a_data_error(scored):
    row = scored[0][0]
    text = json.dumps(row).replace(f'"n_cycles": {row["n_cycles"]},', '"n_cycles": ' + "9" * 5000 + ",")
    assert "9" * 5000 in text
    with pytest.raises(GaitDataError, match="line 1: not valid JSON .a number with too many digits"):
        load_score_rows(["-"], stdin=io.StringIO(text + "\n"))


def test_blank_lines_cost_nothing(scored, tmp_path, monkeypatch):
    """Two million blank lines before one good row: the nesting check runs on the row only (it took 170 us
    per line, past 120 s for the file), so the file is checked and read in about a second."""
    import gaitcli.dataset as dataset

    calls = []
    depth = dataset.json_depth
    monkeypatch.setattr(dataset, "json_depth", lambda line: calls.append(line) or depth(line))
    good = scored[3].read_text().splitlines()[0]
    path = tmp_path / "blank.jsonl"
    path.write_text("\n" * 2_000_000 + " \t\n" + good + "\n")
    dataset.check_score_file(path)
    assert calls == [good + "\n"]
    assert [r.to_json() for r in load_score_rows([path])] == [scored[0][0]]


def test_recordings_and_missing_files_are_usage_errors(tmp_path):
    with pytest.raises(GaitUsageError, match="is a recording, not scores; run gait score"):
        load_score_rows([tmp_path / "walk.mvnx.gz"])
    with pytest.raises(GaitUsageError, match="no such file"):
        load_score_rows([tmp_path / "nothing.jsonl"])
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n\n")
    with pytest.raises(GaitDataError, match="no scores found"):
        load_score_rows([empty])
