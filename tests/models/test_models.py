"""The bicycle model: one definition, three backends that agree; Ackermann geometry."""

import math

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from optnav.config import ConfigError, validate
from optnav.models import VehicleParams, ackermann_wheel_angles, extended_rhs, kinematic_rhs, rk4_step, turning_radius

jax.config.update("jax_enable_x64", True)

finite = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
steer = st.floats(-0.7, 0.7, allow_nan=False)
speed = st.floats(-2, 3, allow_nan=False)


def _casadi_fn(rhs, nx, nu, dt, L):
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    return ca.Function("f", [x, u], [rk4_step(rhs, x, u, dt, L, "casadi")])


@settings(max_examples=60, deadline=None)
@given(finite, finite, angle, speed, steer, st.floats(0.2, 3.0))
def test_three_backends_agree_kinematic(x, y, th, v, d, L):
    s = np.array([x, y, th])
    u = np.array([v, d])
    ref = rk4_step(kinematic_rhs, s, u, 0.1, L)
    jx = np.asarray(jax.jit(lambda a, b: rk4_step(kinematic_rhs, a, b, 0.1, L, "jax"))(jnp.array(s), jnp.array(u)))
    cs = np.asarray(_casadi_fn(kinematic_rhs, 3, 2, 0.1, L)(s, u)).ravel()
    np.testing.assert_allclose(jx, ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cs, ref, rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(finite, finite, angle, speed, steer, st.floats(-2, 2), st.floats(-1, 1))
def test_three_backends_agree_extended(x, y, th, v, d, a, dd):
    s = np.array([x, y, th, v, d])
    u = np.array([a, dd])
    ref = rk4_step(extended_rhs, s, u, 0.05, 0.75)
    jx = np.asarray(rk4_step(extended_rhs, jnp.array(s), jnp.array(u), 0.05, 0.75, "jax"))
    cs = np.asarray(_casadi_fn(extended_rhs, 5, 2, 0.05, 0.75)(s, u)).ravel()
    np.testing.assert_allclose(jx, ref, atol=1e-9)
    np.testing.assert_allclose(cs, ref, atol=1e-9)


def test_jax_vmap_batches():
    states = jnp.zeros((7, 3))
    controls = jnp.stack([jnp.ones(7), jnp.linspace(-0.5, 0.5, 7)], axis=-1)
    out = jax.vmap(lambda s, u: kinematic_rhs(s, u, 0.75, "jax"))(states, controls)
    np.testing.assert_allclose(np.asarray(out[:, 2]), np.tan(np.linspace(-0.5, 0.5, 7)) / 0.75, atol=1e-12)


def test_constant_steer_traces_the_turning_circle():
    L, d, v, dt = 0.75, 0.4, 1.0, 0.01
    s = np.zeros(3)
    pts = []
    for _ in range(2000):
        s = rk4_step(kinematic_rhs, s, np.array([v, d]), dt, L)
        pts.append(s[:2].copy())
    R = turning_radius(L, d)
    centre = np.array([0.0, R])  # left turn from the origin heading east
    radii = np.linalg.norm(np.array(pts) - centre, axis=1)
    np.testing.assert_allclose(radii, R, atol=1e-8)


def test_ackermann_wheel_angles():
    L, W = 0.75, 0.55
    inner, outer = ackermann_wheel_angles(L, W, 0.3)
    R = L / math.tan(0.3)
    assert inner == pytest.approx(math.atan(L / (R - W / 2)))
    assert outer == pytest.approx(math.atan(L / (R + W / 2)))
    assert inner > 0.3 > outer > 0
    i2, o2 = ackermann_wheel_angles(L, W, -0.3)
    assert (i2, o2) == pytest.approx((-inner, -outer))
    assert ackermann_wheel_angles(L, W, 0.0) == (0.0, 0.0)
    assert turning_radius(L, 0.0) == math.inf


def test_vehicle_params_validation():
    v = VehicleParams()
    assert v.min_turn_radius == pytest.approx(v.wheelbase / math.tan(math.radians(v.max_steer_deg)))
    with pytest.raises(ConfigError, match="vehicle.wheelbase"):
        validate(VehicleParams, {"wheelbase": -1.0}, prefix="vehicle")
    with pytest.raises(ConfigError, match="min_speed"):
        validate(VehicleParams, {"min_speed": 2.0, "max_speed": 1.0})
    with pytest.raises(ConfigError, match="unknown key 'vehicle.wheel_base'"):
        validate(VehicleParams, {"wheel_base": 1.0}, prefix="vehicle")
    with pytest.raises(ValidationError, match="frozen"):
        v.wheelbase = 2.0  # frozen


def test_level_camera_pose_is_cached_read_only_and_equals_the_computed_one():
    """A level chassis reuses one (R, t) (perception maps every frame with it): the same
    values as the general formula, read-only so no caller can corrupt it; a tilted or −0.0
    attitude takes the general path."""
    from optnav.models.camera import CameraConfig, CameraModel, attitude_matrix

    cam = CameraModel.from_config(CameraConfig())
    R, t = cam.pose()
    a = attitude_matrix(0.0, 0.0)
    assert np.array_equal(R, a @ cam.R_robot_cam) and np.array_equal(t, a @ cam.position)
    assert cam.pose(0.0, 0.0)[0] is R
    with pytest.raises(ValueError):
        R[0, 0] = 1.0
    R2, _ = cam.pose(0.05, 0.0)
    assert R2 is not R and np.array_equal(R2, attitude_matrix(0.05, 0.0) @ cam.R_robot_cam)
    assert cam.pose(-0.0, 0.0)[0] is not R
