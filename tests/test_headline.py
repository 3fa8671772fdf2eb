"""The report headline: its words name what the APD-per-phase bars show, with the same numbers.

Unit cases build healthy bands with known limits (``exp(mean_log + 2 sd_log)``,
closed form); the report case renders HTML and Markdown for a small simulated
cohort (3 healthy subjects, both legs; one normal and one abnormal subject) and
checks every headline against the figure as drawn (:mod:`_report_check`).
"""

from __future__ import annotations

import math

import lxml.html
import pytest
from _report_check import NAMED, TALLEST, check_headline, html_headlines, markdown_headlines, plotted_bars

from gaitcli.dataset import InputFile, sha256_file
from gaitcli.learning import Step1Options
from gaitcli.model import ReferenceModel
from gaitcli.report import build_report
from gaitcli.report._content import HealthyBand, PhaseResult
from gaitcli.report._words import headline, num
from gaitcli.samples import collect_samples
from gaitcli.scoring import score_legs
from gaitcli.simulate import simulate_dataset

NAMES = ("stance", "pre-swing to mid-swing", "mid-swing to heel strike")


def _phase(k: int, apd: float, typical: float, sd_log: float) -> PhaseResult:
    band = HealthyBand(k, NAMES[k - 1], (), math.log(typical), sd_log, 2.0)
    return PhaseResult(k, NAMES[k - 1], apd, band.z(apd), band)


def _say(label: str, *phases: PhaseResult, ci=(1.0, 2.0), threshold: float = 0.5) -> str:
    return headline(label=label, apd_ci=ci, threshold=threshold, phases=phases)


def test_issue_case_names_the_phase_furthest_above_its_band_and_the_tallest_bar():
    # issue 24: phase 2 has the tallest bar (1.81) but phase 1 (0.157) is much further above its own band
    p1 = _phase(1, 0.157, 0.02, 0.1)   # upper limit 0.02 e^0.2 = 0.02443, ratio 6.43
    p2 = _phase(2, 1.81, 0.5, 0.4)     # upper limit 0.5 e^0.8 = 1.1128, ratio 1.63
    p3 = _phase(3, 0.05, 0.06, 0.3)    # within
    text = _say("abnormal", p1, p2, p3)
    assert NAMED.findall(text) == [("1", "stance", "0.157", num(0.157 / (0.02 * math.exp(0.2))), "0.0244"),
                                   ("2", "pre-swing to mid-swing", "1.81", "1.63", "1.11")]
    assert text.startswith("Deviates from the healthy reference, most in phase 1 (stance): APD 0.157, 6.43 times")
    assert "Also above the healthy range: phase 2 (pre-swing to mid-swing): APD 1.81" in text
    assert TALLEST.findall(text) == []  # the tallest bar is named already


def test_most_above_is_the_ratio_to_the_upper_limit_not_z():
    narrow = _phase(1, 1.2 * 0.02 * math.exp(0.1), 0.02, 0.05)  # 1.2 x its limit: z = 2 + ln 1.2 / 0.05 = 5.6
    wide = _phase(2, 2.0 * 0.1 * math.exp(1.0), 0.1, 0.5)       # 2.0 x its limit: z = 2 + ln 2 / 0.5 = 3.4
    assert narrow.z > wide.z
    text = _say("abnormal", narrow, wide)
    assert [k for k, *_ in NAMED.findall(text)] == ["2", "1"]
    assert [r for *_, r, _ in NAMED.findall(text)] == ["2", "1.2"]


def test_tallest_bar_within_its_band_is_named_with_its_limit():
    p1 = _phase(1, 0.1, 0.02, 0.1)
    p2 = _phase(2, 0.3, 0.4, 0.5)  # tallest, below its limit 0.4 e = 1.087
    text = _say("abnormal", p1, p2)
    assert TALLEST.findall(text) == [("0.3", "2", "pre-swing to mid-swing", "1.09")]
    assert [k for k, *_ in NAMED.findall(text)] == ["1"]


def test_normal_and_no_phase_above():
    within = (_phase(1, 0.02, 0.02, 0.1), _phase(2, 0.3, 0.3, 0.4))
    assert _say("normal", *within) == "Walks within the healthy range."
    text = _say("abnormal", *within)
    assert text == ("Deviates from the healthy reference overall, although no single phase lies above its healthy "
                    "range. The largest APD of any phase, 0.3 in phase 2 (pre-swing to mid-swing), does not exceed "
                    "its healthy upper limit 0.668.")
    one_high = (_phase(1, 0.05, 0.02, 0.1), _phase(2, 0.3, 0.3, 0.4))
    text = _say("normal", *one_high)
    assert text.startswith("Walks within the healthy range overall, but above it in phase 1 (stance): APD 0.05, ")
    assert TALLEST.findall(text) == [("0.3", "2", "pre-swing to mid-swing", "0.668")]


def test_phase_without_a_healthy_spread_is_never_called_above():
    unknown = _phase(1, 10.0, 0.02, float("nan"))
    assert math.isnan(unknown.band.high)
    assert _say("normal", unknown, _phase(2, 0.3, 0.3, 0.4)) == "Walks within the healthy range."


def test_uncertain_label_is_said():
    p = (_phase(1, 0.02, 0.02, 0.1),)
    assert _say("normal", *p, ci=(0.4, 0.6), threshold=0.5).endswith("so this label is uncertain.")
    assert "uncertain" not in _say("normal", *p, ci=(0.1, 0.4), threshold=0.5)


@pytest.fixture(scope="module")
def small_report(tmp_path_factory):
    """(HTML text, Markdown text, plotted figures) of a normal and an abnormal subject, both legs."""
    root = tmp_path_factory.mktemp("headline")
    ref = simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(95, 115), n_cycles=6, seed=1)
    model = ReferenceModel(step1=Step1Options(n_rbf=(10,)), n_rbf_step2=20, side="both")

    def legs(paths, subject=None):
        items = [InputFile(p, subject or p.parent.name) for p in paths]
        return [lc for item in items for lc in model.pipeline.analyse_file(item, "both")]

    model.fit(collect_samples(legs(ref)),
              files=[{"path": str(p), "subject": p.parent.name, "sha256": sha256_file(p)} for p in ref])
    model_path = root / "m.gaitref"
    digest = model.save(model_path)
    normal = simulate_dataset(root / "n", subjects=["S6"], cadences=(105,), n_cycles=6, seed=2)
    abnormal = simulate_dataset(root / "a", subjects=["S7"], cadences=(105,), n_cycles=6, seed=3, policy="sinusoid")
    scores = score_legs(model, legs(normal, "normal") + legs(abnormal, "abnormal"), model_sha256=digest)
    with plotted_bars() as shown:
        html = build_report(scores, model, model_path=model_path, fmt="html", report_date="2000-01-02")
    md = build_report(scores, model, model_path=model_path, fmt="md", report_date="2000-01-02")
    return html, md, shown, [s.to_json() for s in scores]


def test_report_headlines_match_the_plotted_bars(small_report):
    html, md, shown, rows = small_report
    heads = html_headlines(html)
    assert set(heads) == set(shown) == {(s, side) for s in ("abnormal", "normal") for side in ("left", "right")}
    assert markdown_headlines(md) == heads
    for key, text in heads.items():
        check_headline(text, shown[key])
    # the leg's verdict with its reason (issue #33), then the APD's own sentence
    assert heads[("abnormal", "left")].startswith("Abnormal: ")
    assert " APD: Deviates from the healthy reference, most in phase " in heads[("abnormal", "left")]
    assert heads[("normal", "left")].startswith("Normal: every index lies within its healthy limit")
    assert " APD: Walks within the healthy range" in heads[("normal", "left")]
    for text in (" ".join(lxml.html.fromstring(html).text_content().split()), " ".join(md.split())):
        assert "the headline names the phases above their own healthy range, most above first" in text


def test_summary_apd_and_threshold_are_the_plotted_ones(small_report):
    html, _, shown, rows = small_report
    doc = lxml.html.fromstring(html)
    (summary,) = doc.xpath('//section[@data-section="summary"]//tbody')
    for tr in summary.xpath("./tr"):
        cells = {td.get("data-field"): " ".join(td.text_content().split()) for td in tr.xpath("./td")}
        figure = shown[(cells["subject"], cells["side"])]
        assert cells["apd"] == figure.overall.text
        assert cells["label"] == ("abnormal" if figure.overall.value > figure.threshold else "normal")
    for row in rows:
        assert num(shown[(row["subject"], row["side"])].threshold) == num(row["threshold"])
