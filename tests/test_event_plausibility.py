"""Plausibility of events (issue #34): planted event sequences, the real trials' events with swapped sides and
half-cycle shifts, stepping in place, and simulated walkers whose stance foot slides."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import real_file
from gaitcli.dataset import InputFile
from gaitcli.events import GaitEvents, check_events, walking_excursion
from gaitcli.events._plausibility import (
    ALTERNATION, MIN_EXCURSION_M, MIN_PROGRESS_M, STANCE_SHARE, STILL_STANCE, contralateral_shares,
)
from gaitcli.io import mvnx_writer, read_recording
from gaitcli.kinematics import leg_kinematics
from gaitcli.pipeline import Pipeline
from gaitcli.simulate import mvnx_frames, simulate_trial, stepping_in_place

STRIDE = 100


def planted(start: int, stance: float, n: int = 8, method: str = "velocity") -> GaitEvents:
    """Initial contacts every STRIDE rows from ``start``, each toe-off ``stance`` of a stride later."""
    hs = start + STRIDE * np.arange(n)
    return GaitEvents(hs, (hs + round(stance * STRIDE))[:-1], method)


@pytest.fixture(scope="module")
def treadmill():
    rec = read_recording(real_file("treadmill_si02_gaitalytics.c3d"))
    return {side: leg_kinematics(rec, side) for side in ("left", "right")}


@pytest.fixture(scope="module")
def angles_only(treadmill):
    """A leg without positions, long enough for the planted events (only timing is checked on it)."""
    return dataclasses.replace(treadmill["left"], foot_rel=None, toe_rel=None, pelvis_fwd=None)


@pytest.mark.parametrize(("stance", "other_at", "fails"), [
    (0.60, 50, ""), (0.30, 50, "stance share 30 %"), (0.85, 50, "stance share 85 %"),
    (0.60, 5, "other leg's contact at 5 %"), (0.60, 95, "other leg's contact at 95 %"),
    (0.46, 36, ""), (0.74, 64, ""),
])
def test_planted_sequences(angles_only, stance, other_at, fails):
    """Stance share within 45-75 % and the other leg's contact within 35-65 % of the cycle pass, others fail."""
    assert STANCE_SHARE == (0.45, 0.75) and ALTERNATION == (0.35, 0.65)
    check = check_events(angles_only, planted(10, stance), planted(10 + other_at, 0.6))
    assert check.checked == ("stance share", "alternation")
    assert check.passed == (not fails) and fails in check.reason
    assert check.words().startswith("events checked: stance share, alternation; source velocity")


def test_contralateral_share_by_hand():
    events = GaitEvents(np.array([0, 100, 210]), np.array([60, 170]), "zeni")
    other = GaitEvents(np.array([40, 155, 400]), np.array([]), "zeni")
    np.testing.assert_allclose(contralateral_shares(events, other), [0.40, 0.50])


def test_foot_contacts_are_not_checked(angles_only):
    check = check_events(angles_only, planted(10, 0.2, method="contacts"), planted(12, 0.2, method="contacts"))
    assert check.passed and check.checked == () and check.words() == "events checked: none; source contacts"


def test_excursion_below_a_walking_range_is_not_walking():
    """Small foot excursion and no progression: not walking; either one large enough: walking."""
    assert (MIN_EXCURSION_M, MIN_PROGRESS_M) == (0.2, 0.1)
    forward = np.concatenate([0.06 * np.sin(np.linspace(0, 2 * np.pi, 100)), 0.3 * np.sin(np.linspace(0, 6, 100))])
    still, travel = np.zeros(200), np.linspace(0.0, 0.3, 200)
    for pelvis in (None, still):
        assert walking_excursion(forward, pelvis, 0, 100).startswith(
            "not walking: the foot moves 0.12 m fore and aft relative to the pelvis and the pelvis 0.00 m")
        assert walking_excursion(forward, pelvis, 100, 200) == ""  # a treadmill: excursion 0.6 m
    assert walking_excursion(forward, travel, 0, 100) == ""  # short steps overground: 0.15 m of progression


def test_real_file_events_pass_and_planted_faults_are_caught(treadmill):
    """The treadmill's file events pass every check; swapped sides and half-cycle shifts are caught."""
    from gaitcli.events import FileEvents

    events = {side: FileEvents().detect(leg) for side, leg in treadmill.items()}
    for side, leg in treadmill.items():
        other = events["right" if side == "left" else "left"]
        check = check_events(leg, events[side], other)
        assert check.passed and check.checked == ("stance share", "still foot", "alternation"), check
        # the other side's events on this leg (both legs' files swapped)
        swapped = check_events(leg, dataclasses.replace(other, method="file"), events[side])
        assert not swapped.passed and swapped.reason.startswith("stance foot moves")  # they still alternate
        # both legs' contacts together (issue #34: within 70 ms): this leg's events as the other leg's too
        together = check_events(leg, events[side], dataclasses.replace(events[side], heel_strikes=events[side]
                                                                       .heel_strikes + 5))
        assert not together.passed and together.reason.startswith("other leg's contact at 4 %")
        # every event half a cycle later
        half = int(np.median(np.diff(events[side].heel_strikes))) // 2
        shift = dataclasses.replace(events[side], heel_strikes=events[side].heel_strikes + half,
                                    toe_offs=events[side].toe_offs + half)
        shifted = check_events(leg, shift, other)
        assert not shifted.passed and "stance foot moves" in shifted.reason
        speed = float(shifted.reason.split("stance foot moves at ")[1].split(" x")[0])
        assert speed > 10 * STILL_STANCE


def test_real_trials_keep_their_cycles(treadmill):
    """The treadmill trial keeps its ten cycles per leg, each with the check in its row."""
    item = InputFile(real_file("treadmill_si02_gaitalytics.c3d"), "SI02")
    for lc in Pipeline().analyse_file(item):
        assert len(lc.accepted) == 10 and lc.checked.check.passed and lc.events_note() is None
        assert lc.events_check() == "events checked: stance share, still foot, alternation; source file"


def _write(trial, path, contacts):
    header, frames = mvnx_frames(trial, contacts=contacts)
    return mvnx_writer.write_mvnx(path, header, frames)


def test_sliding_stance_foot_is_rejected_for_its_events(tmp_path):
    """A simulated walker without contacts (its stance foot slides): every detector's events fail, so no cycle is
    accepted (the velocity detector's were accepted at wrong times), and the reason says why."""
    trial = simulate_trial("S7", 119, n_cycles=6, seed=5)
    path = _write(trial, tmp_path / "slide.mvnx", contacts=False)
    for lc in Pipeline().analyse_file(InputFile(path, "S7")):
        assert not lc.accepted and not lc.checked.check.passed and not lc.rejected  # it walks
        assert [c.source for c in lc.checked.failed] == ["velocity", "highpass", "zeni", "shank", "height"]
        assert "no detector's events pass" in lc.events_note()
        assert all(c.reason.startswith("events implausible (velocity: ") or "for walking" in c.reason
                   or "toe-offs" in c.reason or "gap" in c.reason for c in lc.cycles)


def test_named_detector_that_fails_marks_its_cycles(tmp_path):
    """--events zeni on the sliding walker: its cycles stay as asked, each row and the note say the check failed."""
    from gaitcli.events import ZeniEvents

    trial = simulate_trial("S4", 119, n_cycles=6, seed=5)
    path = _write(trial, tmp_path / "slide.mvnx", contacts=False)
    auto = {lc.leg.side: lc for lc in Pipeline().analyse_file(InputFile(path, "S4"))}
    for lc in Pipeline(events=ZeniEvents()).analyse_file(InputFile(path, "S4")):
        assert lc.accepted and [c.source for c in lc.checked.failed] == ["zeni"] and not lc.checked.rejects
        assert "; failed: " in lc.events_check() and "stance foot moves at " in lc.events_check()
        assert lc.events_note().endswith("its cycles are used as --events asked, marked in the rows")
        assert not auto[lc.leg.side].accepted


def test_stepping_in_place_is_not_walking_and_walking_is(tmp_path):
    trial = simulate_trial("S4", 110, n_cycles=6, seed=5)
    walking = Pipeline().analyse_file(InputFile(_write(trial, tmp_path / "walk.mvnx", True), "S4"))
    stepping = Pipeline().analyse_file(InputFile(_write(stepping_in_place(trial), tmp_path / "step.mvnx", True), "S4"))
    for walk, step in zip(walking, stepping):
        assert len(walk.accepted) == len(walk.cycles) > 0 and not walk.rejected
        assert step.rejected.startswith("not walking: the foot moves 0.0")
        assert len(step.cycles) == len(walk.cycles) and not step.accepted
        assert all(c.reason.startswith("not walking: the foot moves 0.") for c in step.cycles)


@pytest.mark.parametrize(("heel_strikes", "reason"), [
    ([], "no initial contacts found"), ([40], "one initial contact found (a cycle needs two)"),
])
def test_too_few_contacts_fail_and_auto_moves_on(angles_only, heel_strikes, reason):
    """A detector with fewer than two initial contacts on a leg (contacts too) fails; the next one is used."""
    from gaitcli.events import choose_checked

    empty = GaitEvents(np.asarray(heel_strikes, int), np.zeros(0, int), "contacts")
    assert check_events(angles_only, empty).reason == reason
    right = dataclasses.replace(angles_only, side="right")
    good = {"left": planted(10, 0.6, method="zeni"), "right": planted(60, 0.6, method="zeni")}
    chosen = choose_checked([angles_only, right], [lambda leg: empty if leg.side == "left" else good["right"],
                                                   lambda leg: good[leg.side]])
    left = chosen["left"]
    assert left.check.passed and left.events is good["left"] and [c.reason for c in left.failed] == [reason]
    assert left.note() == f"events: contacts failed ({reason}); using zeni (events checked: stance share, " \
                          "alternation; source zeni)"
    assert left.words().endswith(f"source zeni (after contacts failed: {reason})")
    assert chosen["right"].check.passed and chosen["right"].failed == ()


def test_every_attempt_failing_keeps_the_first_that_found_a_cycle(angles_only):
    """No events from the first detector, implausible ones from the second: the second's cycles are kept (and
    rejected), the row text names both."""
    from gaitcli.events import choose_checked

    bad = planted(10, 0.30, method="zeni")  # stance share 30 %
    chosen = choose_checked([angles_only], [lambda leg: GaitEvents(np.zeros(0, int), np.zeros(0, int), "velocity"),
                                            lambda leg: bad])["left"]
    assert chosen.events is bad and chosen.rejects and chosen.check.reason == "stance share 30 % (walking 45-75 %)"
    assert chosen.words() == ("events checked: stance share; source zeni; failed: stance share 30 % (walking "
                              "45-75 %); velocity failed too")
    assert chosen.note().startswith("events: velocity failed (no initial contacts found), then zeni; no detector")


def test_walking_anywhere_bounds_every_window():
    """The widest fore-aft range over any window: stepping in place (0.12 m, pelvis still) is not walking over
    any window; one stride of 0.5 m excursion or a pelvis travelling 0.1 m within a window is walking."""
    from gaitcli.events import walking_anywhere

    t = np.arange(1000)
    step = 0.06 * np.sin(2 * np.pi * t / 120)
    assert walking_anywhere(step, np.zeros(1000), 150) == (
        "not walking: the foot moves 0.12 m fore and aft relative to the pelvis and the pelvis 0.00 m at most over "
        "any 150 frames (the longest cycle) (walking: at least 0.2 m or 0.1 m; stepping, shuffling or turning on "
        "the spot)")
    stride = step.copy()
    stride[600:660] = 0.25 * np.sin(np.linspace(0, np.pi, 60))  # one window of 0.25 m
    assert walking_anywhere(stride, None, 150) == ""
    drift = np.where(t < 500, 0.0, 0.099 * (t - 500) / 149)  # the pelvis progresses 0.099 m per 150 frames
    assert walking_anywhere(step, drift, 150).startswith("not walking") and walking_anywhere(step, drift, 152) == ""
    # every cycle of at most the window fails walking_excursion where walking_anywhere rejects the leg
    assert all(walking_excursion(step, drift, a, a + 150) for a in range(0, 850, 7))


def test_stepping_in_place_without_contacts_is_rejected_as_not_walking(tmp_path):
    """Without footContacts the velocity detector finds no contacts on stepping in place: auto moves on (every
    other detector's events fail too: no walking speed over the ground; shank's also disagree with height's)
    and every cycle of the first
    that found any (highpass) is rejected as not walking; with --events velocity (no events at all) the leg
    itself is rejected as not walking, and gait score says so."""
    from gaitcli.events import FootVelocityEvents
    from gaitcli.scoring import ScoreTask

    trial = stepping_in_place(simulate_trial("S4", 110, n_cycles=6, seed=5))
    item = InputFile(_write(trial, tmp_path / "step.mvnx", False), "S4")
    for lc in Pipeline().analyse_file(item):
        assert lc.checked.failed[0].source == "velocity" and lc.checked.failed[0].reason == "no initial contacts found"
        assert [c.source for c in lc.checked.failed] == ["velocity", "highpass", "zeni", "shank", "height"]
        shank = lc.checked.failed[3]
        assert shank.reason.startswith("no walking speed over the ground") and shank.reason.endswith(
            " % of the cycle away (agreeing: at most 25 %)") and "; height's initial contacts 4" in shank.reason
        assert lc.events.method == "highpass" and len(lc.cycles) >= 4 and not lc.accepted
        # its cycles: not walking, or too short (highpass finds two contacts per stride here); the leg: not walking
        assert all(c.reason.startswith(("not walking: the foot moves 0.0", "too short for walking")) for c in lc.cycles)
        assert lc.rejected.startswith("not walking: the foot moves 0.0") and lc.rejected in lc.no_cycles_note()
        assert "velocity failed (no initial contacts found)" in lc.events_note()
    for lc in Pipeline(events=FootVelocityEvents()).analyse_file(item):
        assert lc.cycles == [] and lc.rejected.startswith("not walking: the foot moves 0.0")
        assert lc.leg.rate_hz == 120 and Pipeline().bounds.max_s == 2.5  # the longest cycle: 300 frames
        assert lc.rejected.endswith("over any 300 frames (the longest cycle) (walking: at least 0.2 m or 0.1 m; "
                                    "stepping, shuffling or turning on the spot)")
        assert lc.no_cycles_note().endswith(f"candidate cycles: 0): {lc.rejected}")
        assert lc.events_note().endswith("events: velocity failed (no initial contacts found); --events asked for "
                                         "it, so the leg has no cycle")
        reason, _ = ScoreTask(None, [lc], [], "S4", lc.leg.side, "", "", 0).not_assessable_reason(3)
        assert reason == f"no accepted gait cycles (0 initial contacts found; rejected: 1 leg {lc.rejected})"


def test_agreement_shares_by_hand():
    """The second detector's nearest contact per cycle, a share of the cycle wrapped to +-0.5: a contact it
    missed (a whole cycle away) counts as 0, half a cycle off as +-0.5."""
    from gaitcli.events._plausibility import agreement_shares

    events = GaitEvents(np.array([0, 100, 200, 300]), np.array([60, 160, 260]), "velocity")
    close = GaitEvents(np.array([3, 203, 352]), np.zeros(0, int), "zeni")  # misses the contact at 100
    np.testing.assert_allclose(agreement_shares(events, close), [0.03, 0.03, 0.03])
    half = GaitEvents(np.array([48, 151, 252]), np.zeros(0, int), "zeni")
    np.testing.assert_allclose(agreement_shares(events, half), [0.48, -0.49, -0.49])  # 151 is nearer 200 than 252
    assert agreement_shares(events, GaitEvents(np.zeros(0, int), np.zeros(0, int), "zeni")).size == 0


@pytest.mark.parametrize(("offset", "fails"), [(5, ""), (-24, ""), (25, ""), (26, "26 %"), (50, "50 %"), (-30, "30 %")])
def test_planted_agreement(angles_only, offset, fails):
    """The second detector's contacts within 25 % of the cycle pass; farther fail (median over cycles)."""
    from gaitcli.events._plausibility import AGREEMENT, SECOND_DETECTOR

    assert AGREEMENT == 0.25 and SECOND_DETECTOR["velocity"] == "zeni" and SECOND_DETECTOR["shank"] == "height"
    check = check_events(angles_only, planted(60, 0.6), None, planted(60 + offset, 0.6, method="zeni"))
    assert check.checked == ("stance share", "agreement") and check.passed == (not fails)
    if fails:
        assert check.reason == f"zeni's initial contacts {fails} of the cycle away (agreeing: at most 25 %)"


def test_agreement_catches_both_legs_half_a_cycle_off(treadmill):
    """Angles only (no still-foot check): both legs' shank events half a cycle late still alternate and keep
    their stance share; only the height detector's contacts, half a cycle away, catch them."""
    from gaitcli.events import HeightEvents, ShankEvents

    legs = {s: dataclasses.replace(leg, foot_rel=None, toe_rel=None, pelvis_fwd=None) for s, leg in treadmill.items()}
    shank = {s: ShankEvents().detect(leg) for s, leg in legs.items()}
    half = int(np.median(np.diff(shank["left"].heel_strikes))) // 2
    late = {s: dataclasses.replace(e, heel_strikes=e.heel_strikes + half, toe_offs=e.toe_offs + half)
            for s, e in shank.items()}
    for side, leg in legs.items():
        other = "right" if side == "left" else "left"
        height = HeightEvents().detect(leg)
        assert check_events(leg, shank[side], shank[other], height).passed
        assert check_events(leg, late[side], late[other]).passed  # without a second detector: not caught
        caught = check_events(leg, late[side], late[other], height)
        assert caught.checked == ("stance share", "alternation", "agreement")
        assert caught.reason.startswith("height's initial contacts ") and 45 <= int(caught.reason.split()[3]) <= 50


def test_feet_that_never_rest_fail_the_still_foot_check(treadmill):
    """The treadmill leg with its foot carried along by the pelvis (no rest on the belt): no walking speed over
    the ground, so no kinematic or recorded events on it count as evidence."""
    from gaitcli.events import FileEvents
    from gaitcli.events._velocity import foot_speed

    leg = treadmill["left"]
    events, other = FileEvents().detect(leg), FileEvents().detect(treadmill["right"])
    assert foot_speed(leg) is not None and check_events(leg, events, other).passed
    carried = leg.foot_rel.copy()
    carried[:, 0] = 0.1
    sliding = dataclasses.replace(leg, foot_rel=carried, toe_rel=None)
    assert foot_speed(sliding) is None
    check = check_events(sliding, events, other)
    assert check.checked == ("stance share", "still foot", "alternation")
    assert check.reason == ("no walking speed over the ground (below 0.1 m/s: standing, stepping in place, or feet "
                            "that slide with the body)")


def test_foot_speed_is_kept_for_the_last_two_legs(treadmill):
    """The still-foot check and the velocity detector ask for a leg's speed in turn: the second call returns the
    first's (read-only) array; another leg, or the same arrays in a new leg object, are computed afresh."""
    from gaitcli.events._velocity import _RECENT_LEGS, _foot_speed, foot_speed

    left, right = treadmill["left"], treadmill["right"]
    first = foot_speed(left)
    assert foot_speed(left) is first and not first.flags.writeable
    np.testing.assert_array_equal(first, _foot_speed(left, 10.0, 0.1, 0.05))
    assert foot_speed(left, cutoff_hz=8.0) is not first  # other settings: not the kept result
    copy = dataclasses.replace(left)
    assert foot_speed(copy) is not first and np.array_equal(foot_speed(copy), first)
    assert _RECENT_LEGS == 2 and foot_speed(right) is foot_speed(right)
