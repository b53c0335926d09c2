"""A speed profile through planned turns, set by how fast the steering can turn.

A front-steered vehicle at speed v follows a path's curvature rate dκ/ds only if its steering
turns at δ̇ = L cos²δ · v · dκ/ds (κ = tan δ / L, so dκ/dt = δ̇ sec²δ / L), and a slow linear
actuator (10–26°/s at the wheels in the calibrated field set) caps δ̇. Slowing down where the path's
curvature changes lets a continuous-curvature turn with short clothoid transitions be driven as
planned instead of widened (the speed half of "speed and steering control in turns", the paper's
future work; autosteer turn automation plans its speed through the headland the same way:
Backman et al., Biosystems Engineering 139, 2015; speed profiles under curvature and acceleration
limits: Lepetič et al., Robotics and Autonomous Systems 45(3–4), 2003).

    v_steer(s) = m · δ̇_max / (L · cos²δ(s) · |dκ/ds|),   δ(s) = atan(L κ(s))

clipped to [v_min, v_max], held over ``lead`` metres either side of each slow stretch (the
tracker's preview acts on the curvature that far ahead), and joined to the faster stretches by
|d(v²)/ds| ≤ 2a (a grey erosion of v² with a cone, :func:`scipy.ndimage.grey_erosion`). Units SI;
the profile is computed once per planned path (at reset), never in a control step.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import grey_erosion, minimum_filter1d


def steering_rate_speed(kappa: np.ndarray, dkappa_ds: np.ndarray, wheelbase: float, max_steer_rate: float,
                        margin: float) -> np.ndarray:
    """The fastest speed [m/s] (inf on straights and arcs) at which ``margin`` of the steering rate
    ``max_steer_rate`` [rad/s] keeps up with the curvature rate ``dkappa_ds`` [1/m²] at curvature ``kappa`` [1/m]."""
    cos2 = 1.0 / (1.0 + (wheelbase * np.asarray(kappa, float)) ** 2)
    rate = np.abs(np.asarray(dkappa_ds, float)) * wheelbase * cos2
    with np.errstate(divide="ignore"):
        return np.where(rate > 0.0, margin * max_steer_rate / rate, math.inf)


def turn_speed_profile(s: np.ndarray, kappa: np.ndarray, wheelbase: float, max_steer_rate: float, margin: float,
                       v_max: float, v_min: float, accel: float, lead: float = 0.0, v_curve: float = math.inf) -> np.ndarray:
    """The speed profile v(s) [m/s] along a path sampled at arc length ``s`` (N,) [m] with curvature
    ``kappa`` (N,) [1/m] (see the module doc). ``accel`` [m/s²] bounds the change of speed along the path;
    ``v_curve`` caps it wherever the path curves (κ ≠ 0: a turn's arcs, where the steering sits near its lock
    and a disturbance has little steering left to be corrected with)."""
    s = np.asarray(s, float)
    kappa = np.asarray(kappa, float)
    if len(s) < 3:
        return np.full(len(s), float(v_max))
    v = steering_rate_speed(kappa, np.gradient(kappa, s), wheelbase, max_steer_rate, margin)
    v = np.where(kappa != 0.0, np.minimum(v, v_curve), v)
    v = np.clip(v, v_min, v_max)
    gaps = np.diff(s)
    ds = max(float(np.min(gaps)), 0.2 * float(np.median(gaps)))  # the cone in samples: the shortest gap keeps it conservative
    if lead > 0.0:
        v = minimum_filter1d(v, size=2 * int(math.ceil(lead / ds)) + 1, mode="nearest")
    n = int(math.ceil((v_max**2 - v_min**2) / (2.0 * accel * ds)))
    if n > 0:  # v(s)² ≤ v(s')² + 2 a |s − s'|: reached by braking before and accelerating after
        cone = -2.0 * accel * ds * np.abs(np.arange(-n, n + 1, dtype=float))
        v = np.sqrt(grey_erosion(v**2, structure=cone, mode="nearest"))
    return v
