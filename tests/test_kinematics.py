"""Two-link state, derivative and walking direction (paper Fig. 3 convention)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import real_file
from gaitcli.errors import GaitDataError
from gaitcli.io.mvnx import read_mvnx
from gaitcli.kinematics import (
    DerivativeFilter,
    flexion_from_state,
    foot_position,
    heading_from_quaternion,
    leg_kinematics,
    two_link_state,
)


def test_comfort_posture_convention():
    # paper's x* = (-90, -25) deg is hip 0, knee 25 deg flexion
    x = two_link_state(np.array([0.0]), np.array([25.0]))
    np.testing.assert_allclose(np.rad2deg(x), [[-90.0, -25.0]])
    hip, knee = flexion_from_state(x)
    np.testing.assert_allclose([hip[0], knee[0]], [0.0, 25.0])


def test_foot_position_closed_form():
    lengths = (0.4, 0.5)
    # straight leg hanging vertically: foot 0.9 m below the hip
    np.testing.assert_allclose(foot_position(np.array([[-np.pi / 2, 0.0]]), lengths), [[0.0, -0.9]], atol=1e-15)
    # thigh horizontal forward, shank hanging down
    np.testing.assert_allclose(foot_position(np.array([[0.0, -np.pi / 2]]), lengths), [[0.4, -0.5]], atol=1e-15)


def test_savgol_derivative_of_sine_matches_closed_form():
    rate = 120.0
    t = np.arange(600) / rate
    q = np.column_stack([0.5 * np.sin(2 * np.pi * t), 0.3 * np.cos(2 * np.pi * 0.8 * t)])
    du = DerivativeFilter().derivative(q, rate)
    exact = np.column_stack([0.5 * 2 * np.pi * np.cos(2 * np.pi * t), -0.3 * 2 * np.pi * 0.8 * np.sin(2 * np.pi * 0.8 * t)])
    assert DerivativeFilter().window_frames(rate) == 9
    np.testing.assert_allclose(du[10:-10], exact[10:-10], atol=2e-3)


def test_heading_from_yaw_quaternion():
    yaw = np.deg2rad([0.0, 90.0, -30.0])
    q = np.column_stack([np.cos(yaw / 2), np.zeros(3), np.zeros(3), np.sin(yaw / 2)])
    np.testing.assert_allclose(heading_from_quaternion(q), np.column_stack([np.cos(yaw), np.sin(yaw)]), atol=1e-12)


def test_leg_kinematics_from_synthetic(mvnx_factory):
    path, ja = mvnx_factory(n=60)
    leg = leg_kinematics(read_mvnx(path), "left")
    np.testing.assert_array_equal(leg.hip_flex_deg, ja[:, 18, 2])
    np.testing.assert_allclose(leg.x[:, 0], np.deg2rad(ja[:, 18, 2] - 90.0))
    np.testing.assert_allclose(leg.x[:, 1], np.deg2rad(-ja[:, 19, 2]))
    assert leg.link_lengths_m == pytest.approx((0.42, 0.41))
    assert leg.heel_contact is not None and leg.foot_rel.shape == (60, 2)


def test_frozen_legs_refused_real_upper_body():
    rec = read_mvnx(real_file("upper_body_mvn2019.mvnx"))
    with pytest.raises(GaitDataError, match="exactly 0 .*UpperBody"):
        leg_kinematics(rec, "left")


def test_radians_by_mistake_and_nan(mvnx_factory):
    from conftest import joint_angle_frames

    ja = joint_angle_frames(40)
    ja[:, 18, 2] = np.deg2rad(ja[:, 18, 2])
    path, _ = mvnx_factory(joint_angles=ja, n=40)
    with pytest.raises(GaitDataError, match="look like radians"):
        leg_kinematics(read_mvnx(path), "left")
    ja = joint_angle_frames(40)
    ja[7, 19, 2] = np.nan
    path, _ = mvnx_factory("nan.mvnx", joint_angles=ja, n=40)
    with pytest.raises(GaitDataError, match="frame 7: jointAngle jLeftKnee"):
        leg_kinematics(read_mvnx(path), "left")


def test_missing_knee_joint(mvnx_factory):
    path, _ = mvnx_factory()
    path.write_bytes(path.read_bytes().replace(b'label="jLeftKnee"', b'label="jLeftKneeX"'))
    with pytest.raises(GaitDataError, match="no joint 'jLeftKnee'"):
        leg_kinematics(read_mvnx(path), "left")
