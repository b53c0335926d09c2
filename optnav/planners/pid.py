"""PID speed loop with feed-forward, anti-windup and a filtered derivative (paper §2.3.3).

    e = v_target − v
    u = u_ff(v_target) + Kp e + Ki ∫e dt + Kd de/dt,   u_ff(v) = u0·sign(v) + k_ff v

The motor command u is dimensionless in [u_min, u_max] (−1 … 1 = full reverse … full
forward). The integral acts on an error that the other terms are not removing, and only
then (conditional integration, two conditions, both judged per tick):

- **anti-windup (clamping)**: not while the output is saturated in the direction of the
  error — more integral could not move the motor further;
- **convergence hold**: not while the error is already shrinking with a time constant shorter
  than ``i_converge_tau`` (|e| e-folds faster than that: the feed-forward and the
  proportional term are carrying a transient — accelerating from rest, braking for a
  turn). Whether the error was shrinking is only known after the command acted, so tick
  k decides on the error of tick k − 1 from the speed change measured since (filtered
  derivative): a set-point jump is not integrated on the tick it happens.

An error that persists — a load, a slope, a robot held at full lock in a gully — is
integrated at the full rate Ki however large it is, until the output saturates; an earlier
version integrated only while |e| < 0.15 m/s (integral separation), so a robot held back
by more than the feed-forward knows never built the effort to get out. The derivative acts
on the measurement (no kick on set-point steps) through a first-order low-pass with time
constant ``tau_d``.

**Walking pace** (``low_speed_below`` > 0; off by default, the paper's one gain set): at set-points at or
below it the loop runs on its own gains ``low_speed_kp``, ``low_speed_ki`` (a gain schedule on the
set-point: Åström & Hägglund, *Advanced PID Control*, ISA 2006, §9, gain scheduling), and an overspeed
of more than ``overspeed_margin`` there unwinds a driving integral with time constant ``overspeed_tau``,
held by no convergence hold (an integral already braking, downhill, integrates on). Why: at full lock in loose soil the rover sticks
(the static resistance exceeds the rolling one), the integral builds the breakaway effort, and once the
wheels break loose that effort drives it at 2-4x the set-point for seconds — the windup of a plant with
stiction (Åström & Hägglund 2006, §3.5: windup is any nonlinearity that stops the output acting, here
the static friction; the remedy, the integral reset when the cause ends). A stiffer proportional term
gives most of the breakaway effort from the error itself, so it vanishes with the error.
"""

from __future__ import annotations

import math

from pydantic import Field

from optnav.config import Section


class PIDConfig(Section):
    kp: float = Field(0.8, ge=0.0, le=1e3, description="proportional gain [1/(m/s)]")
    ki: float = Field(0.6, ge=0.0, le=1e3, description="integral gain [1/m]")
    kd: float = Field(0.02, ge=0.0, le=1e3, description="derivative gain [s/(m/s)]")
    tau_d: float = Field(0.1, ge=0.0, le=10.0, description="derivative low-pass time constant [s]")
    k_ff: float = Field(0.5, ge=0.0, le=100.0, description="feed-forward command per m/s [1/(m/s)]")
    u0: float = Field(0.09, ge=0.0, le=1.0, description="feed-forward static command (rolling resistance) [-]")
    i_converge_tau: float = Field(
        1.0, gt=0.0, le=100.0,
        description="the integral holds while the speed error shrinks with a time constant shorter than this [s] "
        "(the other terms are removing it); it integrates an error that persists or grows",
    )
    low_speed_below: float = Field(
        0.0, ge=0.0, le=5.0,
        description="walking pace: set-points at or below this [m/s] use low_speed_kp / low_speed_ki and unwind an "
        "overspeed's integral; 0 = off (the paper's one gain set)")
    low_speed_kp: float = Field(2.0, ge=0.0, le=1e3, description="proportional gain at walking pace [1/(m/s)]")
    low_speed_ki: float = Field(1.5, ge=0.0, le=1e3, description="integral gain at walking pace [1/m]")
    overspeed_margin: float = Field(0.05, ge=0.0, le=5.0, description="at walking pace: faster than the set-point by more than this [m/s] unwinds the integral")
    overspeed_tau: float = Field(0.3, gt=0.0, le=100.0, description="time constant of that unwinding [s]")
    u_min: float = Field(-1.0, ge=-1.0, le=0.0)
    u_max: float = Field(1.0, gt=0.0, le=1.0)
    dt: float = Field(0.05, gt=0.0, le=1.0, description="loop period [s] (paper: 50 ms)")


class PID:
    """Discrete PID speed controller; call :meth:`step` once per ``cfg.dt``."""

    def __init__(self, cfg: PIDConfig | None = None) -> None:
        self.cfg = cfg or PIDConfig()
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self._d_filt = 0.0
        self._prev_meas: float | None = None
        self._pending: tuple[float, float] | None = None  # (e, dt) of the last tick, not yet integrated
        self._ki = self.cfg.ki  # the integral gain in use (walking pace has its own)

    def feedforward(self, v_target: float) -> float:
        c = self.cfg
        if v_target == 0.0:
            return 0.0
        return math.copysign(c.u0, v_target) + c.k_ff * v_target

    def step(self, v_target: float, v_meas: float, dt: float | None = None) -> float:
        """Motor command for target and measured speed [m/s]."""
        c = self.cfg
        h = c.dt if dt is None else dt
        e = v_target - v_meas
        if self._prev_meas is None:
            self._prev_meas = v_meas
        raw_d = -(v_meas - self._prev_meas) / h
        self._prev_meas = v_meas
        a = h / (c.tau_d + h) if c.tau_d > 0 else 1.0
        self._d_filt += a * (raw_d - self._d_filt)

        walking = 0.0 < abs(v_target) <= c.low_speed_below
        kp, ki = (c.low_speed_kp, c.low_speed_ki) if walking else (c.kp, c.ki)
        if ki != self._ki and ki > 0.0:  # bumpless transfer between the gain sets: the same integral command
            self.integral *= self._ki / ki
        self._ki = ki
        sign = math.copysign(1.0, v_target)
        overspeed = walking and (v_meas - v_target) * sign > c.overspeed_margin
        if overspeed and self.integral * sign > 0.0:
            # broke loose after sticking: the breakaway effort goes (the integral is in m, ki·I the command); an
            # integral already braking (downhill) is left to integrate the overspeed on
            self.integral *= math.exp(-h / c.overspeed_tau)
        if self._pending is not None:
            e_prev, h_prev = self._pending
            # d_filt ≈ −dv/dt since that error: it was shrinking faster than |e|/tau if e·(−v̇) < −e²/tau
            converging = e_prev * self._d_filt < -(e_prev * e_prev) / c.i_converge_tau
            if not converging or overspeed:
                self.integral += e_prev * h_prev
        u_unsat = self.feedforward(v_target) + kp * e + ki * self.integral + c.kd * self._d_filt
        u = min(max(u_unsat, c.u_min), c.u_max)
        saturated_same_way = (u_unsat > c.u_max and e > 0) or (u_unsat < c.u_min and e < 0)
        self._pending = None if saturated_same_way else (e, h)
        return u
