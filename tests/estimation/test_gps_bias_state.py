"""The GNSS error states of the global EKF (``ekf.gps.bias_state``): a fix offset that persists (RTK's slowly
wandering error) is learned from the camera's view of the mapped rows, so the estimate goes to the row and the
camera is not gated out; without the states the estimate stays on the offset fixes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.estimation.config import ProcessNoiseConfig
from optnav.estimation.ekf import EKF, V, W, X, Y

OFFSET = 0.06  # the fixes' persisting error across the row [m]


def drive_row(bias_state: bool, n: int = 600, dt: float = 0.1, v: float = 0.8, seed: int = 0) -> EKF:
    """A rover driving the mapped row y = 0 along +x at ``v``: odometry speed and yaw rate, GPS fixes 6 cm to
    the left of the truth (σ 1.5 cm white on top), the camera's lane offset and heading of the row (σ 2 cm,
    0.5 deg), each at 10 Hz; gates 5 σ (GPS) and 4 σ (row)."""
    rng = np.random.default_rng(seed)
    sig = [0.02, 0.02, math.radians(1.0), 0.05, 0.05, 0.2]
    f = EKF(ProcessNoiseConfig(), [0.0, OFFSET, 0.0, v, 0.0, 0.0], sig,
            gps_bias_sigma0=0.03 if bias_state else None, gps_bias_q=0.03 * math.sqrt(2.0 / 120.0))
    for k in range(1, n + 1):
        t = k * dt
        f.predict(t)
        f.update_state([V, W], [v, 0.0], [0.03, 0.06])
        x_true = v * t
        f.update_position((x_true + rng.normal(0, 0.015), OFFSET + rng.normal(0, 0.015)), 0.015, gate=5.0)
        # the camera: the row centreline through (0, 0) along +x, seen from the true pose (0 offset, 0 heading)
        f.update_row(rng.normal(0, 0.02), rng.normal(0, math.radians(0.5)), (0.0, 0.0), 0.0, 0.02, math.radians(0.5), gate=4.0)
    return f


def test_bias_state_learns_the_offset_and_the_estimate_goes_to_the_row():
    f = drive_row(True)
    assert abs(f.x[Y]) < 0.01  # on the row, not on the fixes
    assert f.gps_bias[1] == pytest.approx(OFFSET, abs=0.01)
    assert f.x[X] == pytest.approx(0.8 * 60.0, abs=0.05)  # along the row GPS still holds it


def test_without_the_state_the_estimate_stays_on_the_fixes():
    f = drive_row(False)
    assert abs(f.x[Y]) > 0.04  # the camera's measurements gated out: the 6 cm offset stays
    assert f.gps_bias == (0.0, 0.0)


def test_the_fix_observes_position_plus_error_state():
    f = EKF(ProcessNoiseConfig(), [1.0, 2.0, 0.3, 0.0, 0.0, 0.0], [0.01] * 6, gps_bias_sigma0=0.5)
    f.x[f.gps_bias_index:f.gps_bias_index + 2] = (0.1, -0.2)
    # a fix exactly at p + R a + g is no innovation: nothing moves
    c, s = math.cos(0.3), math.sin(0.3)
    ok, d = f.update_position((1.0 + 0.5 * c + 0.1, 2.0 + 0.5 * s - 0.2), 0.02, antenna_x=0.5)
    assert ok and d == pytest.approx(0.0, abs=1e-9)


def _localizer_stub(**gps):
    from types import SimpleNamespace

    from optnav.estimation.config import GPSFusion, HeadingBiasConfig
    from optnav.estimation.localizer import Localizer

    loc = Localizer.__new__(Localizer)  # only the two noise rules are exercised: no sensors, no kernels
    loc.cfg = SimpleNamespace(gps=GPSFusion(bias_state=True, **gps), heading_bias=HeadingBiasConfig(enabled=True, deviation_deg=3.0))
    loc.global_ = EKF(ProcessNoiseConfig(), [0.0] * 6, [0.01] * 6, heading_bias_sigma0=0.01, gps_bias_sigma0=0.03)
    return loc


def test_float_fixes_let_the_error_states_wander_as_the_float_solution():
    loc = _localizer_stub(bias_float_sigma=0.25, bias_float_tau=30.0)
    g = loc.global_.gps_bias_index
    loc._float_bias_noise(10.0, 4)
    p0 = loc.global_.P[g, g]
    loc._float_bias_noise(11.0, 4)  # an RTK fix: the states' own random walk only (in predict)
    assert loc.global_.P[g, g] == p0
    loc._float_bias_noise(12.0, 5)  # one second of float: + 2 sigma^2 dt / tau on each axis
    assert loc.global_.P[g, g] - p0 == pytest.approx(2.0 * 0.25**2 / 30.0)
    assert loc.global_.P[g + 1, g + 1] - p0 == pytest.approx(2.0 * 0.25**2 / 30.0)


def test_compass_bias_variance_grows_with_the_heading_turned():
    from optnav.estimation.ekf import B, YAW

    loc = _localizer_stub()
    loc._deviation_noise()
    p0 = loc.global_.P[B, B]
    for k in range(1, 101):  # a half turn in 100 ticks
        loc.global_.x[YAW] = math.pi * k / 100
        loc._deviation_noise()
    assert loc.global_.P[B, B] - p0 == pytest.approx((2.0 * math.radians(3.0)) ** 2)
    p1 = loc.global_.P[B, B]
    loc._deviation_noise()  # driving straight: no growth from heading
    assert loc.global_.P[B, B] == p1


def test_a_reanchor_puts_the_estimate_on_the_fix_and_restarts_the_error_states():
    """After a run of gated-out fixes the position re-anchors to the fix itself: an error state that still holds
    an RTK-float offset (9 cm) must not move the re-anchored estimate off the returning fixes."""
    f = EKF(ProcessNoiseConfig(), [0.0, 0.0, 0.0, 0.5, 0.0, 0.0], [0.02, 0.02, 0.02, 0.05, 0.05, 0.2],
            gps_bias_sigma0=0.03, gps_bias_q=0.001)
    g = f.gps_bias_index
    f.x[g + 1] = 0.09  # learned while floating
    f.P[g + 1, Y] = f.P[Y, g + 1] = 1e-4
    f.reset_position((5.0, 1.0), 0.02)
    assert (f.x[X], f.x[Y]) == (5.0, 1.0)
    assert tuple(f.gps_bias) == (0.0, 0.0)
    assert f.P[g + 1, g + 1] == pytest.approx(0.03**2) and f.P[g + 1, Y] == 0.0
