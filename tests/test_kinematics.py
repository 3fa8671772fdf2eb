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
    savgol,
    savgol_weights,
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


def _exact_savgol_weights(window, order, deriv):
    """The weights of :func:`savgol_weights` in exact rational arithmetic (normal equations, Gauss-Jordan),
    as a list of rows of Fractions."""
    from fractions import Fraction

    h = window // 2
    t = [Fraction(j) for j in range(-h, h + 1)]
    n = order + 1
    v = [[tj**m for m in range(n)] for tj in t]
    a = [[sum(row[i] * row[k] for row in v) for k in range(n)] + [Fraction(int(i == k)) for k in range(n)]
         for i in range(n)]
    for c in range(n):
        a[c] = [x / a[c][c] for x in a[c]]
        for r in range(n):
            if r != c:
                a[r] = [x - a[r][c] * y for x, y in zip(a[r], a[c])]
    inv = [row[n:] for row in a]
    pinv = [[sum(inv[m][k] * v[j][k] for k in range(n)) for j in range(window)] for m in range(n)]

    def d_power(m, tk):  # d^deriv/dt^deriv t^m at tk
        if m < deriv:
            return Fraction(0)
        c = Fraction(1)
        for f in range(m - deriv + 1, m + 1):
            c *= f
        return c * tk ** (m - deriv)

    return [[sum(d_power(m, tk) * pinv[m][j] for m in range(n)) for j in range(window)] for tk in t]


def _exact_savgol(q, window, order, deriv, rate_hz):
    """:func:`savgol` of the float samples ``q`` (n, k) computed exactly, then rounded once."""
    from fractions import Fraction

    weights = _exact_savgol_weights(window, order, deriv)
    h, n = window // 2, q.shape[0]
    scale = Fraction(rate_hz) ** deriv
    out = np.empty_like(q)
    for c in range(q.shape[1]):
        col = [Fraction(v) for v in q[:, c].tolist()]
        for i in range(n):
            mid = min(max(i, h), n - 1 - h)  # the window's middle sample: centred, or the first/last window
            row = weights[i - mid + h]
            out[i, c] = float(scale * sum(w * col[mid - h + j] for j, w in enumerate(row)))
    return out


@pytest.mark.parametrize("window,order,deriv", [(5, 2, 0), (9, 3, 1), (9, 5, 1), (21, 5, 0), (21, 3, 2), (31, 6, 2)])
def test_savgol_weights_match_exact_least_squares(window, order, deriv):
    exact = np.array(_exact_savgol_weights(window, order, deriv), dtype=float)
    ours = savgol_weights(window, order, deriv, positions=range(window))
    np.testing.assert_allclose(ours, exact, rtol=0, atol=5e-15 * np.abs(exact).max())
    np.testing.assert_array_equal(savgol_weights(window, order, deriv), ours[[window // 2]])  # default: the middle


def test_savgol_derivative_is_rounded_at_its_own_size():
    # hip-like angles near -1.5 rad moving ~1e-2 rad per frame: a plain dot product of the weights with
    # the angles rounds at eps * 1.5 rad * 120 Hz = 4e-14 rad/s (here 33 spacings; scipy 63, 142 at the edges)
    rate = 120.0
    t = np.arange(120) / rate
    q = np.column_stack([-1.5 + 0.4 * np.sin(2 * np.pi * t), -0.6 - 0.5 * np.cos(2 * np.pi * 0.9 * t + 1)])
    exact = _exact_savgol(q, 9, 3, 1, rate)
    bound = 6 * np.spacing(np.abs(exact).max())  # 2.7e-15 rad/s (edges 5, interior 2 spacings)
    assert np.abs(savgol(q, 9, 3, deriv=1, rate_hz=rate) - exact).max() <= bound
    plain = savgol_weights(9, 3, 1)[0] * rate  # the same weights applied as a dot product
    inner = np.array([plain @ q[i - 4:i + 5] for i in range(4, 116)])
    assert np.abs(inner - exact[4:116]).max() > bound  # the bound is one the plain sum misses
    smooth = _exact_savgol(q, 9, 3, 0, rate)
    assert np.abs(savgol(q, 9, 3, rate_hz=rate) - smooth).max() <= 4 * np.spacing(1.5)


def test_savgol_exact_on_polynomials_of_its_order():
    # a cubic is its own least-squares cubic: every sample, edges included, gets the exact derivative
    rate = 60.0
    t = np.arange(40) / rate
    q = np.column_stack([1 - 2 * t + 3 * t**2 - 4 * t**3, 0.5 * t**3])
    dq = np.column_stack([-2 + 6 * t - 12 * t**2, 1.5 * t**2])
    np.testing.assert_allclose(savgol(q, 9, 3, deriv=1, rate_hz=rate), dq, rtol=0, atol=1e-11)
    np.testing.assert_allclose(savgol(q, 9, 3, deriv=2, rate_hz=rate), np.column_stack([6 - 24 * t, 3 * t]),
                               rtol=0, atol=1e-8)
    np.testing.assert_allclose(savgol(q, 9, 3, rate_hz=rate), q, rtol=0, atol=1e-14)


@pytest.mark.parametrize("window,order", [(w, o) for w in (3, 5, 9, 11, 21) for o in (1, 2, 3, 5) if o < w])
@pytest.mark.parametrize("deriv", [0, 1, 2])
def test_savgol_matches_scipy_interp_mode(window, order, deriv):
    from scipy.signal import savgol_filter  # the reference; gaitcli itself does not import scipy.signal for this

    rng = np.random.default_rng(window * 100 + order * 10 + deriv)
    q = np.cumsum(rng.normal(size=(window + 37, 2)), axis=0)  # walk: edges differ from the middle
    ours = savgol(q, window, order, deriv=deriv, rate_hz=120.0)
    ref = savgol_filter(q, window, order, deriv=deriv, delta=1 / 120.0, axis=0, mode="interp")
    h = window // 2
    scale = np.abs(ref).max()
    # scipy's own rounding (lstsq of the unscaled Vandermonde matrix) reaches 1e-13 at window 21, order 5
    np.testing.assert_allclose(ours[h:-h], ref[h:-h], rtol=0, atol=1e-12 * scale)  # interior
    np.testing.assert_allclose(ours[:h], ref[:h], rtol=0, atol=1e-12 * scale)  # edge fits
    np.testing.assert_allclose(ours[-h:], ref[-h:], rtol=0, atol=1e-12 * scale)
    # 1-D input, and exactly one window
    np.testing.assert_allclose(savgol(q[:window, 0], window, order, deriv=deriv),
                               savgol_filter(q[:window, 0], window, order, deriv=deriv, mode="interp"),
                               rtol=0, atol=1e-12 * np.abs(q[:window, 0]).max())


def test_savgol_memory_does_not_grow_with_the_window_squared():
    # a 1 s window at 20 kHz is a 20001-frame window: a (window, window) weight matrix would be 3.2 GB
    import tracemalloc

    t = np.linspace(-1, 1, 20001)
    q = np.column_stack([t**3, 2 * t])
    tracemalloc.start()
    du = savgol(q, 20001, 3, deriv=1, rate_hz=10000.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20 * q.nbytes
    np.testing.assert_allclose(du, np.column_stack([3 * t**2, np.full_like(t, 2.0)]), rtol=0, atol=1e-8)


def test_savgol_refuses_bad_windows():
    for window, order in ((4, 2), (5, 5), (5, -1)):
        with pytest.raises(ValueError, match="expected an odd window"):
            savgol_weights(window, order)
    with pytest.raises(ValueError, match="at least the window"):
        savgol(np.zeros(4), 5, 2)


def test_derivative_filter_is_the_savgol_derivative():
    # what u = dq/dt uses: window 9 at 120 Hz, order 3, first derivative per second; short signals use gradient
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 2))
    np.testing.assert_array_equal(DerivativeFilter().derivative(q, 120.0), savgol(q, 9, 3, deriv=1, rate_hz=120.0))
    np.testing.assert_array_equal(DerivativeFilter().derivative(q[:8], 120.0), np.gradient(q[:8], 1 / 120.0, axis=0))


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
