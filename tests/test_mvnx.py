"""The streaming MVNX reader: synthetic files with exact values, and the real exports."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from conftest import CONTACTS, JOINTS, SEGMENTS, real_file
from gaitcli.errors import GaitDataError
from gaitcli.io.mvnx import LEG_JOINTS, read_mvnx


@pytest.mark.parametrize("version", ["3", "4"])
def test_synthetic_values_exact(mvnx_factory, version):
    path, ja = mvnx_factory(version=version, n=25, rate=60)
    rec = read_mvnx(path)
    assert rec.meta.version == version
    assert rec.n_frames == 25
    np.testing.assert_array_equal(rec.joint_angles, ja)
    np.testing.assert_array_equal(rec.frame_index, np.arange(25))
    np.testing.assert_allclose(rec.time_s, np.arange(25) / 60.0, rtol=0, atol=1e-15)
    assert rec.meta.joints == tuple(JOINTS)
    assert rec.meta.points["LeftUpperLeg"]["jLeftKnee"].tolist() == [0.0, 0.0, -0.42]
    np.testing.assert_allclose(rec.positions["Pelvis"][:, 0], 0.01 * np.arange(25))
    np.testing.assert_array_equal(rec.orientations["LeftFoot"][3], [1.0, 0.0, 0.0, 0.0])
    if version == "4":
        assert rec.meta.contact_labels == CONTACTS
        assert rec.contacts["LeftFoot_Toe"].tolist() == [(i + 1) % 2 == 1 for i in range(25)]
    else:
        assert rec.contacts is None and rec.meta.contact_labels is None
        assert any("no footContacts" in note for note in rec.meta.notes)


def test_element_order_does_not_matter(mvnx_factory):
    a, ja = mvnx_factory("a.mvnx")
    b, _ = mvnx_factory("b.mvnx", order=("centerOfMass", "jointAngle", "footContacts", "position", "orientation"))
    ra, rb = read_mvnx(a), read_mvnx(b)
    np.testing.assert_array_equal(ra.joint_angles, rb.joint_angles)
    np.testing.assert_array_equal(ra.positions["LeftFoot"], rb.positions["LeftFoot"])
    for label in CONTACTS:
        np.testing.assert_array_equal(ra.contacts[label], rb.contacts[label])


def test_missing_optional_blocks_and_channel_selection(mvnx_factory):
    path, ja = mvnx_factory(order=("jointAngle",), contacts=False)
    rec = read_mvnx(path, channels=("jointAngle",))
    np.testing.assert_array_equal(rec.joint_angles, ja)
    assert rec.positions == {} and rec.orientations == {} and rec.contacts is None


def test_gzip_is_transparent(mvnx_factory):
    plain, ja = mvnx_factory("t.mvnx")
    gz, _ = mvnx_factory("t.mvnx", gz=True)
    assert gz.name.endswith(".mvnx.gz")
    np.testing.assert_array_equal(read_mvnx(gz).joint_angles, read_mvnx(plain).joint_angles)


def test_time_axis_from_index_not_rounded_time(mvnx_factory):
    path, _ = mvnx_factory(rate=120, first_index=7, n=5)
    rec = read_mvnx(path)
    np.testing.assert_allclose(rec.time_s, np.arange(7, 12) / 120.0)


@pytest.mark.parametrize(
    "hook, fragment",
    [
        (lambda i, b: b.update(jointAngle=b["jointAngle"] + " 1.0") if i == 4 else None, "frame 4: jointAngle: expected 66 numbers, found 67"),
        (lambda i, b: b.update(jointAngle=b["jointAngle"].replace(" ", " abc ", 1)) if i == 3 else None, "frame 3: jointAngle"),
        (lambda i, b: b.update(jointAngle=None) if i == 2 else None, "frame 2: no <jointAngle> element"),
        (lambda i, b: b.update(position="1 2 3") if i == 0 else None, "frame 0: position: expected 69 numbers"),
    ],
)
def test_malformed_channel_names_file_and_frame(mvnx_factory, hook, fragment):
    path, _ = mvnx_factory(frame_hook=hook)
    with pytest.raises(GaitDataError) as info:
        read_mvnx(path)
    msg = str(info.value)
    assert fragment in msg and str(path) in msg and "\n" not in msg


def test_non_numeric_value_is_reported_with_frame(mvnx_factory):
    def hook(i, b):
        if i == 6:
            b["jointAngle"] = b["jointAngle"].replace(b["jointAngle"].split()[5], "nan?", 1)

    path, _ = mvnx_factory(frame_hook=hook, n=10)
    with pytest.raises(GaitDataError, match=r"frame 6: jointAngle: non-numeric value 'nan\?'"):
        read_mvnx(path)


def test_truncated_file(mvnx_factory):
    path, _ = mvnx_factory(n=40)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(GaitDataError, match="not well-formed XML after frame"):
        read_mvnx(path)


def test_not_mvnx(tmp_path):
    p = tmp_path / "x.mvnx"
    p.write_text("<?xml version='1.0'?><html><body/></html>")
    with pytest.raises(GaitDataError, match="root element is 'html'"):
        read_mvnx(p)
    p.write_text("hello, not xml at all")
    with pytest.raises(GaitDataError, match="not well-formed XML"):
        read_mvnx(p)


def test_wrong_namespace(mvnx_factory):
    path, _ = mvnx_factory()
    path.write_bytes(path.read_bytes().replace(b"http://www.xsens.com/mvn/mvnx", b"urn:other"))
    with pytest.raises(GaitDataError, match="namespace 'urn:other'"):
        read_mvnx(path)


def test_duplicated_frame_index(mvnx_factory):
    path, _ = mvnx_factory(n=6)
    path.write_bytes(path.read_bytes().replace(b'index="3" tc', b'index="2" tc'))  # the frame, not a contactDefinition
    with pytest.raises(GaitDataError, match="frame 2: frame index 2 is duplicated"):
        read_mvnx(path)


def test_entity_declaring_doctype_refused(mvnx_factory):
    path, _ = mvnx_factory()
    data = path.read_bytes().replace(
        b'<?xml version="1.0" encoding="UTF-8"?>',
        b'<?xml version="1.0"?><!DOCTYPE mvnx [<!ENTITY x SYSTEM "file:///etc/passwd">]>',
    )
    path.write_bytes(data)
    with pytest.raises(GaitDataError, match="DOCTYPE declares entities"):
        read_mvnx(path)


def test_commented_doctype_is_fine(mvnx_factory):
    path, ja = mvnx_factory()
    data = path.read_bytes().replace(
        b'<?xml version="1.0" encoding="UTF-8"?>',
        b'<?xml version="1.0"?>\n<!--<!DOCTYPE mvnx SYSTEM "http://www.xsens.com/mvn/mvnx/schema.dtd">-->',
    )
    path.write_bytes(data)
    np.testing.assert_array_equal(read_mvnx(path).joint_angles, ja)


def test_bad_frame_rate(mvnx_factory):
    path, _ = mvnx_factory()
    path.write_bytes(path.read_bytes().replace(b'frameRate="60"', b'frameRate="0"'))
    with pytest.raises(GaitDataError, match="subject: frameRate is '0', expected a positive number"):
        read_mvnx(path)


# --- real exports written by Xsens software (../shared/data/real, see its README) ---


def test_real_v3_mvn_studio_424():
    path = real_file("standing_mvnstudio424_v3.mvnx")
    rec = read_mvnx(path)
    assert rec.meta.version == "3"
    assert rec.meta.app_version == "4.2.4"
    assert rec.meta.frame_rate_hz == 240
    assert rec.n_frames == 4
    assert len(rec.meta.segments) == 23 and len(rec.meta.joints) == 22
    assert "jRightC7Shoulder" in rec.meta.joints
    assert rec.contacts is None and rec.meta.contact_labels is None
    np.testing.assert_array_equal(rec.joint_angle("jLeftHip")[0], [2.536962, -0.589502, -10.860195])
    np.testing.assert_array_equal(rec.joint_angle("jLeftKnee")[0], [1.051345, -1.268811, 2.778345])
    assert rec.meta.points["Pelvis"]["jLeftHip"].tolist() == [0.000037, 0.079215, 0.000367]


def test_real_v4_upper_body():
    path = real_file("upper_body_mvn2019.mvnx")
    assert hashlib.sha256(path.read_bytes()).hexdigest().startswith("cd8cc790")
    rec = read_mvnx(path)
    assert rec.meta.version == "4"
    assert rec.meta.frame_rate_hz == 60
    assert rec.n_frames == 112
    assert rec.meta.configuration == "UpperBody"
    assert len(rec.meta.segments) == 23 and len(rec.meta.joints) == 22
    assert rec.meta.contact_labels == CONTACTS
    assert all(v.all() for v in rec.contacts.values())
    legs = [rec.joint_angle(j) for j in ("jLeftHip", "jLeftKnee", "jRightHip", "jRightKnee")]
    assert all(not np.any(a) for a in legs)


def test_empty_channel_text_is_an_error_not_a_shift(mvnx_factory):
    path, _ = mvnx_factory(frame_hook=lambda i, b: b.update(jointAngle="") if i == 5 else None)
    with pytest.raises(GaitDataError, match="frame 5: jointAngle: expected 66 numbers, found 0"):
        read_mvnx(path)


# ---------------------------------------------------------------- kept columns only (hip and knee, leg segments)


#: The hip and knee joints in file order, and their rows of the (n, 22, 3) angles written.
LEG_ORDER = ("jRightHip", "jRightKnee", "jLeftHip", "jLeftKnee")
LEG_ROWS = [JOINTS.index(j) for j in LEG_ORDER]


def test_kept_joints_are_the_file_values_in_file_order(mvnx_factory):
    path, ja = mvnx_factory(n=700)  # more than one chunk of frames
    rec = read_mvnx(path, joints=(*LEG_JOINTS[::-1], "jNoSuchJoint"))
    assert rec.meta.joints == LEG_ORDER and rec.joint_angles.shape == (700, 4, 3)
    np.testing.assert_array_equal(rec.joint_angles, ja[:, LEG_ROWS])
    for j in LEG_ORDER:
        np.testing.assert_array_equal(rec.joint_angle(j), ja[:, JOINTS.index(j)])
    # leg segment positions: x = 0.01 * index, z = linspace(1, 0, 23)[segment]; one contiguous array each
    for seg, p in rec.positions.items():
        np.testing.assert_allclose(p, np.column_stack([0.01 * np.arange(700), np.zeros(700),
                                                       np.full(700, np.linspace(1, 0, 23)[SEGMENTS.index(seg)])]),
                                   rtol=0, atol=5e-7)
        assert p.flags.c_contiguous
    assert read_mvnx(path, joints=()).joint_angles.shape == (700, 0, 3)


def _with_text(blocks, name, text):
    blocks[name] = text


@pytest.mark.parametrize(
    "hook, fragment",
    [
        (lambda i, b: _with_text(b, "jointAngle", b["jointAngle"] + " 1.0") if i == 4 else None,
         "frame 4: jointAngle: expected 66 numbers, found 67"),
        (lambda i, b: _with_text(b, "jointAngle", b["jointAngle"].rsplit(" ", 1)[0]) if i == 4 else None,
         "frame 4: jointAngle: expected 66 numbers, found 65"),
        # one frame short and the next one long: the chunk's count of spaces alone would match
        (lambda i, b: _with_text(b, "jointAngle", b["jointAngle"].rsplit(" ", 1)[0] if i == 3 else
                                 b["jointAngle"] + " 1.0") if i in (3, 4) else None,
         "frame 3: jointAngle: expected 66 numbers, found 65"),
        # one value split in two by a tab: 67 values with 65 spaces
        (lambda i, b: _with_text(b, "jointAngle", b["jointAngle"].replace(".", "\t.", 1)) if i == 2 else None,
         "frame 2: jointAngle: expected 66 numbers, found 67"),
        (lambda i, b: _with_text(b, "position", b["position"] + " 0.5") if i == 1 else None,
         "frame 1: position: expected 69 numbers, found 70"),
        (lambda i, b: _with_text(b, "jointAngle", "") if i == 5 else None,
         "frame 5: jointAngle: expected 66 numbers, found 0"),
        (lambda i, b: _with_text(b, "jointAngle", " ".join(["1.0"] * 44 + ["x"] + ["1.0"] * 21)) if i == 6 else None,
         "frame 6: jointAngle: non-numeric value 'x'"),  # value 45: jRightHip flexion, kept
    ],
)
def test_kept_columns_still_count_every_value(mvnx_factory, hook, fragment):
    path, _ = mvnx_factory(frame_hook=hook, n=12)
    with pytest.raises(GaitDataError) as info:
        read_mvnx(path, joints=LEG_JOINTS)
    msg = str(info.value)
    assert fragment in msg and str(path) in msg and "\n" not in msg


@pytest.mark.parametrize("sep", ["\t", "\n", "  ", " \r\n "])
def test_other_whitespace_between_values_reads_the_same_values(mvnx_factory, sep):
    def hook(i, b):
        if i % 3 == 1:
            b["jointAngle"] = " " + b["jointAngle"].replace(" ", sep) + sep
            b["position"] = b["position"].replace(" ", sep, 7)

    plain, ja = mvnx_factory("plain.mvnx", n=20)
    spaced, _ = mvnx_factory("spaced.mvnx", n=20, frame_hook=hook)
    a, b = read_mvnx(plain, joints=LEG_JOINTS), read_mvnx(spaced, joints=LEG_JOINTS)
    np.testing.assert_array_equal(b.joint_angles, ja[:, LEG_ROWS])
    for seg in a.positions:
        np.testing.assert_array_equal(a.positions[seg], b.positions[seg])


def test_values_not_kept_are_counted_not_converted(mvnx_factory):
    # a non-number in jL5S1 (not kept) is not noticed; every value kept is exact
    path, ja = mvnx_factory(n=10, frame_hook=lambda i, b: _with_text(b, "jointAngle", "x" + b["jointAngle"][1:])
                            if i == 3 else None)
    np.testing.assert_array_equal(read_mvnx(path, joints=LEG_JOINTS).joint_angles, ja[:, LEG_ROWS])
    with pytest.raises(GaitDataError, match="frame 3: jointAngle: non-numeric value"):
        read_mvnx(path)  # all joints kept: every value converted


def test_frames_with_another_element_order_are_read_by_name(mvnx_factory):
    path, ja = mvnx_factory(n=30)
    text = path.read_text()
    # frame 7: jointAngle moved before orientation; frame 9: footContacts last
    head, rest = text.split('index="7"', 1)
    frame, tail = rest.split("</frame>", 1)
    angles = frame[frame.index("<jointAngle>"):frame.index("</jointAngle>") + len("</jointAngle>")]
    frame = frame.replace(angles, "").replace("<orientation>", angles + "<orientation>", 1)
    text = head + 'index="7"' + frame + "</frame>" + tail
    head, rest = text.split('index="9"', 1)
    frame, tail = rest.split("</frame>", 1)
    contacts = frame[frame.index("<footContacts>"):frame.index("</footContacts>") + len("</footContacts>")]
    text = head + 'index="9"' + frame.replace(contacts, "") + contacts + "</frame>" + tail
    path.write_text(text)
    rec = read_mvnx(path, joints=LEG_JOINTS)
    np.testing.assert_array_equal(rec.joint_angles, ja[:, LEG_ROWS])
    assert rec.contacts["LeftFoot_Toe"].tolist() == [(i + 1) % 2 == 1 for i in range(30)]
