"""PID speed loop: feed-forward + PID, anti-windup, filtered derivative (paper §2.3.3)."""

from __future__ import annotations

import numpy as np
import pytest

from optnav.planners import PID, PIDConfig
from optnav.sim2d.config import PhysicsConfig

PHY = PhysicsConfig()
MASS, CRR, G = 90.0, 0.04, 9.81


def motor_model(v_target, steps=120, dt=0.05, cfg=None, load=0.0, v0=0.0, noise=0.0, seed=0):
    """The simulator's DC-motor model on flat ground: m v̇ = F u − b v − c_rr m g − load."""
    pid = PID(cfg or PIDConfig())
    rng = np.random.default_rng(seed)
    v, vs, us, integ = v0, [], [], []
    sub = 10
    for k in range(steps):
        tgt = v_target(k * dt) if callable(v_target) else v_target
        u = pid.step(tgt, v + noise * rng.normal(), dt)
        for _ in range(sub):
            f = PHY.motor_force * u - PHY.motor_back_emf * v - (CRR * MASS * G if v > 1e-6 or u * PHY.motor_force > CRR * MASS * G else 0.0) - load
            v = max(v + f / MASS * dt / sub, 0.0)
        vs.append(v)
        us.append(u)
        integ.append(pid.integral)
    return np.array(vs), np.array(us), np.array(integ)


def test_step_response_settles_without_overshoot():
    v, u, _ = motor_model(0.8, steps=120)
    assert v.max() <= 0.8 * 1.05  # < 5 % overshoot with the default gains
    t_settle = np.flatnonzero(np.abs(v - 0.8) > 0.02 * 0.8)
    assert (t_settle[-1] + 1) * 0.05 < 2.0  # within 2 % after 2 s
    assert abs(v[-1] - 0.8) < 0.005


def test_integral_removes_a_steady_load_the_feedforward_does_not_know():
    v, _, _ = motor_model(0.6, steps=400, load=30.0)
    assert abs(v[-1] - 0.6) < 0.005
    v_p, _, _ = motor_model(0.6, steps=400, load=30.0, cfg=PIDConfig(ki=0.0))
    assert abs(v_p[-1] - 0.6) > 0.02  # without the integral the load leaves an offset


def test_anti_windup_bounds_the_integral_under_saturation():
    # 2 m/s is unreachable (u saturates at 1): the integrator must not keep growing
    v, u, integ = motor_model(lambda t: 2.0 if t < 10.0 else 0.5, steps=300, load=0.0)
    sat = slice(40, 200)
    assert np.all(u[sat] == 1.0)
    assert np.ptp(integ[sat]) < 1e-9  # frozen while saturated in the same direction
    # and after the target drops, the speed comes down without a long saturated tail
    assert np.all(np.abs(v[-40:] - 0.5) < 0.01)
    no_aw_integral = 1.2 * 10.0  # what a plain integrator would have summed (e ≈ 1.2 m/s for 10 s)
    assert abs(integ[199]) < 0.1 * no_aw_integral


def test_a_robot_held_back_by_a_constant_force_reaches_the_set_speed():
    """A resisting force far beyond what the feed-forward knows (a gully at full lock): the
    error stays large for seconds, and the integral must act on it (it did not while it was
    limited to |e| < 0.15 m/s: the robot crawled at 2 cm/s with the motor at 0.72)."""
    v, u, integ = motor_model(0.5, steps=600, load=250.0)
    assert abs(v[-1] - 0.5) < 0.005
    assert u[-1] > 0.9  # nearly full effort: F u = b v + rolling + 250 N
    assert np.argmax(v > 0.45) * 0.05 < 8.0  # out within seconds, not minutes
    assert integ[-1] > 1.0


def test_the_integral_holds_while_the_error_is_shrinking():
    # a set-point step is carried by the feed-forward and P: the integral stays small, so no overshoot
    v, _, integ = motor_model(0.8, steps=40)
    assert np.abs(integ).max() < 0.02
    # an error that is held (the robot does not move; u stays below saturation) is integrated at Ki
    pid = PID()
    u = [pid.step(0.3, 0.0, 0.05) for _ in range(21)]
    assert max(u) < 1.0
    assert pid.integral == pytest.approx(20 * 0.05 * 0.3, rel=1e-9)  # tick k integrates the error of k − 1
    assert u[-1] - u[0] == pytest.approx(PIDConfig().ki * 20 * 0.05 * 0.3, rel=1e-9)


def test_derivative_is_filtered():
    cfg_f = PIDConfig(kd=0.2, tau_d=0.2)
    cfg_raw = PIDConfig(kd=0.2, tau_d=0.0)
    _, u_f, _ = motor_model(0.8, steps=200, cfg=cfg_f, noise=0.02)
    _, u_r, _ = motor_model(0.8, steps=200, cfg=cfg_raw, noise=0.02)
    assert np.std(np.diff(u_f[50:])) < 0.6 * np.std(np.diff(u_r[50:]))


def test_feedforward_matches_the_motor_model():
    pid = PID()
    for v in (0.3, 0.8):
        u = pid.feedforward(v)
        force = PHY.motor_force * u - PHY.motor_back_emf * v - CRR * MASS * G
        assert abs(force) < 0.05 * PHY.motor_force  # balances back-EMF + rolling resistance
    assert pid.feedforward(0.0) == 0.0
    assert PID().step(0.0, 0.0) == 0.0


def test_step_response_in_the_simulator_world():
    pytest.importorskip("pymunk")
    from optnav.scenario import load_scenario
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.world import World

    sc = load_scenario("default", ["terrain.roughness=0.0", "terrain.gullies_per_100m=0.0", "terrain.rolling_resistance_sigma=0.0"])
    fld = generate_field(sc.field, 0)
    world = World(sc.world, fld, 0)
    s = world.reset(pose=(-3.0, -3.0, 0.0), speed=0.0)
    pid = PID(sc.pid)
    v = []
    for _ in range(100):
        u = pid.step(0.8, s.vx, 0.05)
        s = world.step(u, 0.0, 0.05)
        v.append(s.vx)
    v = np.array(v)
    assert v.max() < 0.8 * 1.10
    assert np.all(np.abs(v[-20:] - 0.8) < 0.04)
