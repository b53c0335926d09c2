"""Steering on a planned turn: the plan's curvature fed forward, ahead by the actuator's lag, plus feedback.

On a planned (clothoid) headland turn the curvature κ_plan(s) is known in advance. A rear-axle
referenced kinematic bicycle drives it exactly with δ_ff = atan(L κ_plan) (Rajamani, *Vehicle
Dynamics and Control*, 2nd ed. 2012, §3.2: the steady-state / feedforward steering angle, kinematic
part L/R; Snider, "Automatic Steering Methods for Autonomous Automobile Path Tracking", CMU-RI-TR-09-08,
2009, §2). A steering actuator with a first-order lag τ follows a ramp of its command τ late, and the
control loop adds one tick, so the curvature is read ahead by the distance covered in that time:

    κ_ff = κ_plan(s + v (τ + dt + preview))                          [1/m]

The remaining error is corrected by linear feedback on the path-relative state (lateral offset e,
+ = left of the path [m]; heading error θ = yaw − path heading [rad]), the linearised kinematic
path-following law (De Luca, Oriolo & Samson, "Feedback control of a nonholonomic car-like robot",
in *Robot Motion Planning and Control*, Springer 1998, §4: chained form, u₂ = −k₁ z₂ − k₂ z₃ per unit
arc length). Written in arc length it is speed-independent, e'' + k_θ e' + k_e e = 0, with
k_e = 1/d² and k_θ = 2ζ/d for a convergence distance d [m] and damping ζ:

    tan δ = L (κ_ff − k_e e − k_θ sin θ)

Pure pursuit with a look-ahead l_d, the law it replaces on the turns (``headland.tracker``), steers
from the geometry of its goal alone: it starts every curvature ramp about l_d / 2 early and leaves
the slow actuator lagging it (the turn exits 5–8 cm off the row line on the field set's 16°/s actuator).
"""

from __future__ import annotations

import math


def feedforward_steer(kappa_ahead: float, lateral: float, heading_err: float, wheelbase: float, distance: float,
                      damping: float) -> float:
    """Steering angle δ [rad] (+ = left): atan(L (κ_ff − e/d² − 2ζ sin θ / d)); ``kappa_ahead`` κ_ff [1/m],
    ``lateral`` e [m, + left of the path], ``heading_err`` θ [rad, yaw − path heading], ``wheelbase`` L [m]."""
    k = kappa_ahead - lateral / (distance * distance) - 2.0 * damping * math.sin(heading_err) / distance
    return math.atan(wheelbase * k)


def read_ahead(speed: float, lag: float, dt: float, preview: float) -> float:
    """How far ahead [m] the plan's curvature is read: |v| (τ + dt + preview)."""
    return abs(speed) * (lag + dt + preview)


def governed_speed(steer_ahead: float, steer_now: float, preview: float, max_steer_rate: float, lag: float) -> float:
    """The steering-rate speed governor [m/s]: the fastest speed at which the wheels, now at ``steer_now`` [rad]
    (the actuator's modelled angle), reach the plan's angle ``steer_ahead`` = atan(L κ_plan(s + ℓ)) [rad] before
    the rover has driven the ``preview`` distance ℓ [m] to where the plan needs it.

    From the kinematic bicycle (δ = atan(L κ)): a rate-limited actuator with first-order lag τ turns the wheels
    by Δδ in at least |Δδ| / δ̇_max + τ, while the rover covers ℓ in ℓ / v, so

        v ≤ ℓ / (|δ_plan(s + ℓ) − δ̂| / δ̇_max + τ)

    On a ramp planned at the actuator's rate for speed v_p the bound is v_p / (m + τ v_p / ℓ), below the plan's
    speed by the lag, and it falls further as the wheels fall behind (a surge on the ramp, the lock reached
    late). The plan-time profile (:mod:`optnav.planners.speed_profile`) bounds the speed by the rate alone; this
    bound acts on the actuator's state, every tick."""
    return preview / (abs(steer_ahead - steer_now) / max_steer_rate + lag)
