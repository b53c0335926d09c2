"""The DWA's dynamic window and its plan, without JAX: shared by every backend and the NumPy reference.

Speeds reachable in one control interval under the vehicle's limits, steering angles under
the servo rate limit, the grid fractions the window is sampled at, the arc-length samples of
the clearance, and the chosen command (:class:`DWAPlan`). See :mod:`optnav.planners.dwa.planner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from optnav.models.vehicle import VehicleParams
from optnav.planners.dwa.config import DWAConfig


@dataclass(frozen=True)
class DWAPlan:
    """The chosen command. ``ok`` is False when no candidate is admissible (then: brake)."""

    v: float  # target forward speed [m/s]
    omega: float  # yaw rate [rad/s]
    steer: float  # δ = atan(ω L / v) [rad]
    index: int  # best candidate (-1 if none admissible)
    score: float
    n_admissible: int
    clearance: float  # of the chosen arc [m]
    ok: bool
    reason: str = ""


def window_bounds(cfg: DWAConfig, vehicle: VehicleParams, v0: Any, steer0: Any, xp: Any = np) -> tuple[Any, Any, Any, Any]:
    """(v_lo, v_hi, δ_lo, δ_hi) of the dynamic window from speed v0 [m/s] and steering δ0 [rad]
    (``xp``: np on the host, jnp inside the JAX planner's trace)."""
    v_max = cfg.speed_cap(vehicle.max_speed)
    v_min = min(cfg.v_min, v_max)
    i = cfg.interval
    v_lo = xp.clip(v0 - vehicle.max_decel * i, v_min, v_max)
    v_hi = xp.clip(v0 + vehicle.max_accel * i, v_min, v_max)
    d_max, dd = vehicle.max_steer, vehicle.max_steer_rate * i
    d_lo = xp.clip(steer0 - dd, -d_max, d_max)
    d_hi = xp.clip(steer0 + dd, -d_max, d_max)
    return v_lo, v_hi, d_lo, d_hi


def grid_fractions(n: int, single: float) -> np.ndarray:
    """n evenly spaced fractions in [0, 1] (``single`` when n = 1)."""
    return np.array([single]) if n == 1 else np.linspace(0.0, 1.0, n)


def arc_lengths(cfg: DWAConfig, vehicle: VehicleParams) -> np.ndarray:
    """Clearance sample arc lengths s_j = j·ds, j = 0 … J [m] (shared by every curvature)."""
    return cfg.clearance_ds * np.arange(cfg.n_arc_samples(vehicle.max_speed))


def brake_plan(cfg: DWAConfig, vehicle: VehicleParams, v0: float, steer0: float) -> DWAPlan:
    """The plan when nothing can stop in time: brake as hard as the window allows, keep the wheel."""
    v_lo, _, d_lo, d_hi = window_bounds(cfg, vehicle, float(v0), float(steer0))
    d = float(np.clip(steer0, d_lo, d_hi))
    return DWAPlan(v=float(v_lo), omega=float(v_lo) * math.tan(d) / vehicle.wheelbase, steer=d,
                   index=-1, score=-math.inf, n_admissible=0, clearance=0.0, ok=False,
                   reason="no admissible velocity: every arc collides before it can stop")


def steer_from_omega(v: float, omega: float, wheelbase: float) -> float:
    """δ = atan(ω L / v) [rad]; 0 when v = 0 (the arc is undefined at rest)."""
    if abs(v) < 1e-9:
        return 0.0
    return math.atan(omega * wheelbase / v)
