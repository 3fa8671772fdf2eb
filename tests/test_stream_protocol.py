"""The MVN datagram parser, the frame assembler, the joint mapping and the gap-filling buffer."""

from __future__ import annotations

import struct
import tracemalloc

import numpy as np
import pytest

from gaitcli.io.mvnx_writer import JOINTS
from gaitcli.stream._assemble import FrameAssembler
from gaitcli.stream._buffer import (
    AGREE_FRAMES, FILLED_ANGLES, FILLED_FLEXION, FLEXION_FROM_POSE, FrameBuffer, eno_fill, interpolate, one_sided_refill,
    turn_distance,
)
from gaitcli.stream._frames import FLEXION_JOINTS, joint_angle_array, joint_point_ids, leg_flexion_from_pose, pose_arrays
from gaitcli.stream._protocol import (
    HEADER, JOINT_ANGLES, POSE, Items, Rejected, Skipped, TimeCode, encode_items, encode_timecode, parse_datagram,
)

RNG = np.random.default_rng(7)


def pose_values(n=23, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.concatenate([rng.normal(size=(n, 3)), q], axis=1)


def test_pose_round_trip_is_exact_in_float32_and_header_fields_survive():
    values = pose_values()
    ids = np.arange(1, 24)
    (d,) = encode_items(POSE, 4242, 35_000, ids, values, character=3, body_segments=23, props=1)
    assert len(d) == 24 + 23 * 32 and d[:6] == b"MXTP02"
    p = parse_datagram(d)
    assert isinstance(p, Items)
    h = p.header
    assert (h.message_type, h.sample, h.datagram_index, h.last, h.n_items, h.time_ms, h.character, h.props) == (
        "02", 4242, 0, True, 23, 35_000, 3, 1)
    np.testing.assert_array_equal(p.ids[:, 0], ids)
    np.testing.assert_array_equal(p.values, values.astype(np.float32))
    # the header is the published big-endian layout: counter at bytes 6..9, payload size at 22..23
    assert struct.unpack(">I", d[6:10])[0] == 4242 and struct.unpack(">H", d[22:24])[0] == 23 * 32


def test_pose_arrays_place_segments_by_id_in_any_order_and_mark_absent_ones():
    values = pose_values()
    full = parse_datagram(encode_items(POSE, 1, 8, np.arange(1, 24), values)[0])
    order = np.random.default_rng(4).permutation(23)[:20]  # 20 segments, shuffled: the general path
    part = parse_datagram(encode_items(POSE, 1, 8, order + 1, values[order])[0])
    pos, quat = pose_arrays(full)
    np.testing.assert_array_equal(pos, values[:, :3].astype(np.float32))
    np.testing.assert_array_equal(quat, values[:, 3:].astype(np.float32))
    ppos, pquat = pose_arrays(part)
    seen = np.isin(np.arange(23), order)
    np.testing.assert_array_equal(ppos[seen], pos[seen])
    np.testing.assert_array_equal(pquat[seen], quat[seen])
    assert np.isnan(ppos[~seen]).all() and np.isnan(pquat[~seen]).all() and (~seen).sum() == 3
    pos[0, 0] = 99.0  # the arrays are the frame's own, not views of the datagram's values
    assert full.values[0, 0] != 99.0


def test_split_sample_is_reassembled_in_any_order():
    values = pose_values()
    parts = encode_items(POSE, 10, 0, np.arange(1, 24), values, max_payload=5 * 32)
    assert len(parts) == 5 and [d[10] for d in parts] == [0, 1, 2, 3, 4 | 0x80]
    asm = FrameAssembler(reorder_frames=0)
    out = []
    for i in (3, 0, 4, 1, 2):
        out += asm.add(parse_datagram(parts[i]))
    assert len(out) == 1
    np.testing.assert_array_equal(pose_arrays(out[0].pose)[0], values[:, :3].astype(np.float32))


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d[:10], "truncated"),
    (lambda d: b"MXTQ" + d[4:], "id"),
    (lambda d: b"MXTPab" + d[6:], "id"),
    (lambda d: d + b"\0", "payload_size"),
    (lambda d: d[:22] + struct.pack(">H", 100) + d[24:], "payload_size"),
    (lambda d: d[:11] + bytes([250]) + d[12:], "count"),
    (lambda d: d[:24] + struct.pack(">I", 1) + struct.pack(">f", float("nan")) + d[32:], "nan"),
])
def test_bad_datagrams_are_rejected_with_their_reason(mutate, reason):
    (d,) = encode_items(POSE, 1, 0, np.arange(1, 24), pose_values())
    p = parse_datagram(mutate(d))
    assert isinstance(p, Rejected) and p.reason == reason


def test_joint_angles_map_by_segment_pair_with_either_point_id_base():
    angles = RNG.normal(0, 30, size=(22, 3))
    ids = joint_point_ids()
    (d,) = encode_items(JOINT_ANGLES, 1, 0, ids, angles)
    np.testing.assert_array_equal(joint_angle_array(parse_datagram(d)), angles.astype(np.float32))
    # the passage of the specification that encodes point IDs as 100 x segment ID + index
    seg = ids // 256
    (d100,) = encode_items(JOINT_ANGLES, 1, 0, seg * 100 + 1, angles)
    np.testing.assert_array_equal(joint_angle_array(parse_datagram(d100)), angles.astype(np.float32))
    # ergonomic joints (other segment pairs) are ignored; the hip keeps its row
    ergo = np.array([[256 * 1 + 5, 256 * 5 + 1], [256 * 5 + 2, 256 * 7 + 1]])
    (dx,) = encode_items(JOINT_ANGLES, 1, 0, np.vstack([ids[[14]], ergo]), np.vstack([angles[[14]], np.ones((2, 3))]))
    got = joint_angle_array(parse_datagram(dx))
    assert list(JOINTS)[14] == "jRightHip"
    np.testing.assert_array_equal(got[14], angles[14].astype(np.float32))
    assert np.isnan(np.delete(got, 14, axis=0)).all()


def test_timecode_and_unknown_types():
    tc = parse_datagram(encode_timecode(5, 3_723_456))
    assert isinstance(tc, TimeCode) and tc.text == "01:02:03.456"
    other = HEADER.pack(b"MXTP13", 1, 0x80, 0, 0, 0, 23, 0, 0, b"\0\0", 3) + b"abc"
    assert isinstance(parse_datagram(other), Skipped)


def frame(sample, avatar=0, angle=0.0):
    pose = encode_items(POSE, sample, sample * 8, np.arange(1, 24), pose_values(seed=sample), character=avatar)
    ja = np.zeros((22, 3))
    ja[:, 2] = angle
    return pose + encode_items(JOINT_ANGLES, sample, sample * 8, joint_point_ids(), ja, character=avatar)


def test_assembler_keeps_one_avatar_counts_gaps_and_reorders():
    asm = FrameAssembler(avatar=1, reorder_frames=4)
    datagrams = []
    for s in range(100, 140):
        if s in (110, 111, 125):  # lost samples
            continue
        datagrams.append(frame(s, avatar=1))
        datagrams.append(frame(s, avatar=0))  # a second suit on the same port
    flat = [d for f in datagrams for d in f]
    flat[40], flat[44] = flat[44], flat[40]  # avatar 1: sample s+1 pose before sample s pose
    out = [f for d in flat for f in asm.add(parse_datagram(d))] + asm.flush()
    samples = [f.sample for f in out]
    assert samples == sorted(samples) == [s for s in range(100, 140) if s not in (110, 111, 125)]
    assert all(f.pose is not None and f.angles is not None for f in out)
    st = asm.stats
    assert st.lost_frames == 3 and st.late == 0 and st.other_avatars[0] == len(out) * 2 and st.reordered >= 1


def test_late_duplicate_and_wild_counters_are_counted_not_used():
    asm = FrameAssembler(reorder_frames=2)
    for s in range(10):
        for d in frame(s):
            asm.add(parse_datagram(d))
    late = frame(1)[1]
    assert asm.add(parse_datagram(late)) == []
    assert asm.stats.late == 1
    wild = frame(4_000_000_000)[0]
    assert asm.add(parse_datagram(wild)) == [] and asm.stats.out_of_range == 1


def test_one_corrupted_counter_ahead_loses_nothing_but_a_real_outage_is_followed():
    asm = FrameAssembler(reorder_frames=4)
    out = []
    for s in range(40):
        datagrams = frame(s)
        if s == 10:
            bad = bytearray(datagrams[0])
            bad[9] = 110  # counter 10 -> 110 in one datagram
            out += asm.add(parse_datagram(bytes(bad)))
        if 20 <= s < 30:  # a real outage of 10 samples
            continue
        for d in datagrams:
            out += asm.add(parse_datagram(d))
    out += asm.flush()
    assert [f.sample for f in out] == [s for s in range(40) if not 20 <= s < 30]
    st = asm.stats
    assert st.late == 0 and st.lost_frames == 10 and st.out_of_range == 1


def test_buffer_fills_short_gaps_with_the_smoother_parabola_and_breaks_long_ones():
    t = np.arange(60)
    knee = 30 + 20 * np.sin(2 * np.pi * t / 40)  # degrees
    buf = FrameBuffer(max_gap_frames=3, history_frames=100)
    lost = {10, 11, 30, 31, 32, 33, 34}  # a 2-frame gap (filled) and a 5-frame gap (not)
    for i in t:
        if i in lost:
            continue
        ang = np.zeros((22, 3), np.float32)
        ang[:, 2] = knee[i]
        pos = np.zeros((23, 3), np.float32)
        quat = np.tile(np.float32([1, 0, 0, 0]), (23, 1))
        buf.push(1000 + int(i), ang, pos, quat)
    buf.flush()
    w = buf.window()
    assert list(w["index"]) == [i for i in t if i not in {30, 31, 32, 33, 34}]
    got = {int(i): float(a) for i, a in zip(w["index"], w["angles"][:, 15, 2])}
    for i in (10, 11):
        expect = eno_fill(i, (8, knee[8]), (9, knee[9]), (12, knee[12]), (13, knee[13]))
        assert got[i] == pytest.approx(expect, abs=1e-4)
        assert abs(got[i] - knee[i]) < 0.15  # the parabola stays within 0.15 deg of the true curve
    assert int(np.count_nonzero(w["filled"] & FILLED_ANGLES)) == 2
    assert buf.stats.breaks == 1
    assert buf.stats.flexion_from_pose == 0  # identity quaternions disagree with the angles: never used


@pytest.mark.parametrize("name", ["standing_mvnstudio424_v3.mvnx", "sample"])
def test_flexion_from_the_pose_is_mvns_joint_angle(name):
    """Hip and knee flexion from the segment quaternions equal the file's jointAngle flexion (MVN's ZXY)."""
    from pathlib import Path

    from conftest import real_file

    from gaitcli.io.mvnx import read_mvnx
    from gaitcli.io.mvnx_writer import SEGMENTS

    path = (Path(__file__).resolve().parents[1] / "gaitcli/sample_data/test/S6_normal/S6_c129.mvnx.gz"
            if name == "sample" else real_file(name))
    rec = read_mvnx(path, segments=SEGMENTS)
    quat = np.stack([rec.orientations[s] for s in SEGMENTS], axis=1)
    flex = np.stack([rec.joint_angle(j)[:, 2] for j in FLEXION_JOINTS], axis=1)
    assert np.abs(leg_flexion_from_pose(quat) - flex).max() < 1e-3  # degrees; the files print 6 decimals
    assert np.ptp(flex) > 5 or name != "sample"


def sagittal_frame(hip: float, knee: float):
    """Angles and pose of a frame whose legs move in the sagittal plane only (thigh pitch -hip, shank knee - hip)."""
    from gaitcli.io.mvnx_writer import SEGMENTS

    ang = np.zeros((22, 3), np.float32)
    quat = np.tile(np.float32([1, 0, 0, 0]), (23, 1))
    for side in ("Left", "Right"):
        ang[list(JOINTS).index(f"j{side}Hip"), 2] = hip
        ang[list(JOINTS).index(f"j{side}Knee"), 2] = knee
        for seg, pitch in ((f"{side}UpperLeg", -hip), (f"{side}LowerLeg", knee - hip)):
            half = np.radians(pitch) / 2
            quat[SEGMENTS.index(seg)] = (np.cos(half), 0.0, np.sin(half), 0.0)
    return ang, np.zeros((23, 3), np.float32), quat


def test_buffer_takes_lost_flexion_from_the_pose_once_the_two_agree():
    t = np.arange(60)
    hip, knee = 10 + 25 * np.sin(2 * np.pi * t / 30), 35 + 30 * np.sin(2 * np.pi * t / 30 + 1)
    angles_lost, both_lost = {3, 20, 21, 40}, {50}
    buf = FrameBuffer(max_gap_frames=3, history_frames=100)
    for i in t:
        if i in both_lost:
            continue
        ang, pos, quat = sagittal_frame(hip[i], knee[i])
        if i in angles_lost:
            ang[:] = np.nan
        buf.push(int(i), ang, pos, quat)
    buf.flush()
    w = buf.window()
    assert list(w["index"]) == list(t)
    got = w["angles"][:, [list(JOINTS).index(j) for j in FLEXION_JOINTS], 2]
    flags = w["filled"]
    # frame 3 comes after only 3 frames with both messages (< AGREE_FRAMES): interpolated, like frame 50
    assert AGREE_FRAMES > 3
    assert [int(i) for i in t if flags[i] & FILLED_FLEXION] == [3, 50]
    assert [int(i) for i in t if flags[i] & FLEXION_FROM_POSE] == [20, 21, 40]
    assert all(flags[i] & FILLED_ANGLES for i in (3, 20, 21, 40, 50))
    truth = np.column_stack([hip, knee, hip, knee])
    assert np.abs(got[[20, 21, 40]] - truth[[20, 21, 40]]).max() < 1e-3  # from the pose: exact up to float32
    assert 1e-3 < np.abs(got[3] - truth[3]).max() < 0.5  # the parabola: close, not exact
    assert buf.stats.flexion_from_pose == 3 and buf.stats.filled_flexion == 2


def test_buffer_bridges_a_long_joint_angle_outage_when_the_pose_carries_the_flexion():
    """Type 20 lost for frames 20-29 (10 > max_gap_frames): with ``angles_gap_frames=20`` the frames are kept,
    hip and knee flexion from the pose, the other joints on straight lines; without it they are dropped."""
    t = np.arange(60)
    hip, knee = 10 + 25 * np.sin(2 * np.pi * t / 30), 35 + 30 * np.sin(2 * np.pi * t / 30 + 1)
    elbow = list(JOINTS).index("jRightElbow")
    windows = {}
    for limit in (None, 20):
        buf = FrameBuffer(max_gap_frames=3, history_frames=100, angles_gap_frames=limit)
        for i in t:
            ang, pos, quat = sagittal_frame(hip[i], knee[i])
            ang[elbow] = (0.0, 0.0, float(i))  # a joint the analysis does not use, moving 1 deg per frame
            if 20 <= i < 30:
                ang[:] = np.nan
            buf.push(int(i), ang, pos, quat)
        buf.flush()
        windows[limit] = buf.window()
    assert list(windows[None]["index"]) == [i for i in t if not 20 <= i < 30]
    w = windows[20]
    assert list(w["index"]) == list(t)
    lost = slice(20, 30)
    assert np.all(w["filled"][lost] & FILLED_ANGLES) and np.all(w["filled"][lost] & FLEXION_FROM_POSE)
    assert not np.any(w["filled"][lost] & FILLED_FLEXION)
    got = w["angles"][:, [list(JOINTS).index(j) for j in FLEXION_JOINTS], 2]
    assert np.abs(got[lost] - np.column_stack([hip, knee, hip, knee])[lost]).max() < 1e-3
    np.testing.assert_allclose(w["angles"][lost, elbow, 2], t[lost], atol=1e-4)  # the straight line 19 -> 30


def test_eno_fill_takes_the_parabola_on_the_smooth_side_of_a_turn():
    """A knee that stops flexing at frame 10 and extends 5 deg per frame after it, frame 11 lost: the parabola
    through 9, 10, 12 cuts across the turn; the one through 10, 12, 13 lies on the straight extension (exact)."""
    def knee(t):
        return t if t <= 10 else 10 - 5 * (t - 10)

    before, left, right, after = ((t, np.array([knee(t)], float)) for t in (9, 10, 12, 13))
    assert eno_fill(11, before, left, right, after)[0] == pytest.approx(5.0, abs=1e-12)
    assert abs(interpolate(11, before, left, right)[0] - 5.0) > 1.0
    # on a smooth curve the two parabolas agree with the curve: either choice is exact for a quadratic
    q = [(t, np.array([0.3 * t * t - 2 * t + 1])) for t in (9, 10, 12, 13)]
    assert eno_fill(11, *q)[0] == pytest.approx(0.3 * 121 - 22 + 1, abs=1e-9)
    # without the frame after the gap: the parabola through the frames before; without either: a straight line
    assert eno_fill(11, before, left, right, None)[0] == pytest.approx(interpolate(11, before, left, right)[0])
    assert eno_fill(11, None, left, right, None)[0] == pytest.approx(5.0)


def test_one_sided_refill_and_turn_distance():
    """A quadratic is continued exactly from either side (distance 0); a lost peak of 30 - 3 |t - 10| that was
    interpolated to 28 is continued to 30 from both sides (distance 2); a frame without three received
    frames on both sides keeps its value."""
    t = np.arange(20)
    values = np.column_stack([30 - 3 * np.abs(t - 10.0), 0.5 * t**2 - t])
    filled = np.zeros(20, bool)
    filled[[4, 10, 18]] = True
    given = values.copy()
    given[10, 0] = 28.0  # the parabola through 8, 9, 11 (and 9, 11, 12): vertex 28 at frame 10
    given[18, 1] += 1.0
    assert interpolate(10, (8, 24.0), (9, 27.0), (11, 27.0)) == pytest.approx(28.0)
    refill = one_sided_refill(given, filled, t)
    assert refill[10, 0] == pytest.approx(30.0, abs=1e-12) and refill[4, 1] == pytest.approx(values[4, 1], abs=1e-12)
    assert refill[18, 1] == given[18, 1]  # one received frame after it
    np.testing.assert_array_equal(refill[~filled], given[~filled])
    dist = turn_distance(given, filled, t)
    assert dist[10] == pytest.approx(2.0, abs=1e-12) and dist[4] == pytest.approx(0.0, abs=1e-12)
    assert dist[18] == 0 and not dist[~filled].any()


def mutate(data: bytes, rng) -> bytes:
    b = bytearray(data)
    kind = rng.integers(5)
    if kind == 0 and len(b) > 1:
        return bytes(b[: rng.integers(len(b))])
    if kind == 1:
        for _ in range(rng.integers(1, 8)):
            b[rng.integers(len(b))] = rng.integers(256)
        return bytes(b)
    if kind == 2:
        return bytes(rng.integers(0, 256, size=rng.integers(0, 200), dtype=np.uint8))
    if kind == 3:
        b[11] = rng.integers(256)  # number of items
        return bytes(b)
    b[6:10] = rng.integers(0, 256, size=4, dtype=np.uint8).tobytes()  # sample counter
    return bytes(b)


def test_fuzz_10000_datagrams_no_exception_and_flat_memory():
    rng = np.random.default_rng(11)
    good = [d for s in range(50) for d in frame(s, angle=20.0)]
    asm = FrameAssembler()
    buf = FrameBuffer(history_frames=500)
    peaks = []
    tracemalloc.start()
    try:
        for i in range(10_000):
            d = good[i % len(good)] if rng.random() < 0.3 else mutate(good[rng.integers(len(good))], rng)
            for f in asm.add(parse_datagram(d)):
                pos, quat = pose_arrays(f.pose)
                buf.push(f.sample, joint_angle_array(f.angles), pos, quat)
            if i in (2_000, 9_999):
                peaks.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    st = asm.stats
    assert st.datagrams == 10_000 and sum(st.rejected.values()) > 1_000
    assert peaks[1] - peaks[0] < 200_000, peaks  # bytes: no growth with the number of datagrams


def test_rate_from_rounded_time_codes_despite_corrupted_ones():
    from gaitcli.stream._live import estimate_rate

    for rate in (60.0, 100.0, 120.0, 240.0):
        sample = np.arange(500, 500 + int(rate * 1.2), dtype=float)
        time_ms = np.floor(sample * 1000.0 / rate + 0.5)
        time_ms[[5, 17]] = [9e6, 0.0]  # two corrupted headers
        assert estimate_rate(sample, time_ms) == rate
    assert estimate_rate(np.arange(10.0), np.zeros(10)) is None


def test_live_view_says_why_a_leg_has_no_score_in_a_few_words():
    from gaitcli.stream._receive import status

    assert status(None) == "waiting"
    assert status("phase 2 has 1 accepted cycles; the APD needs at least 3 in every phase") == "waiting (1 of 3 cycles)"
    assert status("4 of 4 cycles are slower than every walk of the healthy reference, so phase 1 has 0 cycles at "
                  "the reference's speeds; the APD needs at least 3") == "outside the reference's speeds"
