"""The PID's walking-pace schedule (``pid.low_speed_below``): on a plant that sticks (static resistance
above the rolling one, as a rover at full lock in loose soil), the paper's gains stall and then surge
to a multiple of the set-point once the integral has built the breakaway effort; the walking-pace
gains and the overspeed unwinding hold the set-point."""

from __future__ import annotations

import numpy as np
import pytest

from optnav.planners.pid import PID, PIDConfig

M, F_MOTOR, BEMF, G = 90.0, 400.0, 200.0, 9.81  # the sim's rover: mass [kg], F = 400 u - 200 v [N]


def drive(cfg: PIDConfig, v_set: float = 0.15, t_end: float = 40.0, dt: float = 0.05, sub: int = 20,
          patch: float = 0.35, period: float = 1.0, static: float = 0.30, rolling: float = 0.25, firm: float = 0.04) -> np.ndarray:
    """Speed [m/s] per control tick of a 1-D rover crossing sticky patches (``patch`` m of every ``period`` m:
    static resistance coefficient ``static`` above the rolling one ``rolling``, loose soil at full lock) between
    firm ground (``firm``); Coulomb stick-slip: stuck until the drive force exceeds static·m·g
    (Armstrong-Hélouvry, Dupont & Canudas de Wit, Automatica 30(7), 1994)."""
    pid = PID(cfg.model_copy(update={"dt": dt}))
    v, x, out = 0.0, 0.0, []
    h = dt / sub
    for _ in range(int(t_end / dt)):
        u = pid.step(v_set, v, dt)
        for _ in range(sub):
            st, ro = (static, rolling) if (x % period) < patch else (firm, firm)
            f = F_MOTOR * u - BEMF * v
            if v <= 1e-9:  # stuck: the static resistance holds it
                v = (f - ro * M * G) / M * h if f > st * M * G else 0.0
            else:
                v = max(v + (f - ro * M * G) / M * h, 0.0)
            x += v * h
        out.append(v)
    return np.asarray(out)[80:]  # past the first 4 s


def test_plain_pid_stalls_then_surges_on_stick_slip():
    v = drive(PIDConfig())
    assert v.max() > 2.5 * 0.15  # the surge after each breakaway
    assert np.mean(v > 1.5 * 0.15) > 0.15
    assert np.mean(v < 0.05) > 0.2  # and the stalls


def test_walking_pace_holds_the_set_point_on_stick_slip():
    v, plain = drive(PIDConfig(low_speed_below=0.25)), drive(PIDConfig())
    assert v.max() < 2.0 * 0.15
    assert np.mean(v > 1.5 * 0.15) < 0.08
    assert np.mean(v < 0.05) < 0.5 * np.mean(plain < 0.05)
    assert abs(v.mean() - 0.15) < 0.03


def test_walking_pace_without_the_unwinding_surges():
    # the overspeed unwinding is what removes the breakaway effort: with it (nearly) off the surges return
    v = drive(PIDConfig(low_speed_below=0.25, overspeed_tau=100.0))
    assert np.mean(v > 1.5 * 0.15) > 0.15


def test_above_walking_pace_the_paper_gains_act():
    # a set-point above low_speed_below runs on kp / ki exactly as without the schedule
    a = drive(PIDConfig(), v_set=0.5)
    b = drive(PIDConfig(low_speed_below=0.25), v_set=0.5)
    np.testing.assert_array_equal(a, b)


def test_gain_change_is_bumpless():
    pid = PID(PIDConfig(low_speed_below=0.25))
    for _ in range(40):
        pid.step(0.4, 0.3)
    i_cmd = pid.cfg.ki * pid.integral
    pid.step(0.2, 0.3)  # into walking pace: the integral's command carries over
    assert pid.cfg.low_speed_ki * pid.integral == pytest.approx(i_cmd, abs=0.02)


def test_walking_pace_brakes_downhill():
    # downhill (the slope pushes 0.1 m g forward, more than the rolling resistance): the integral must go negative
    # and brake; draining it toward zero on the overspeed would leave the rover running 0.05 m/s fast
    v = drive(PIDConfig(low_speed_below=0.25), static=-0.06, rolling=-0.06, firm=-0.06)
    assert abs(v[-100:].mean() - 0.15) < 0.01
