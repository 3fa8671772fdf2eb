"""The streaming MVNX reader: synthetic files with exact values, and the real exports."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from conftest import CONTACTS, JOINTS, real_file
from gaitcli.errors import GaitDataError
from gaitcli.io.mvnx import read_mvnx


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
