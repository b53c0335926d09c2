"""The EKF's motion model, written once: constant turn rate and acceleration, Euler over ``dt``.

Plain Python on NumPy arrays, so that it runs as is in the reference filter
(:meth:`optnav.estimation.ekf.EKF.predict`, the tests' oracle) and compiled in the numba kernel
(:mod:`optnav.estimation.kernels` jits this very function): one law, two speeds.

    x⁺ = x + v cos ψ dt,  y⁺ = y + v sin ψ dt,  ψ⁺ = ψ + ω dt,  v⁺ = v + a dt,  ω⁺ = ω,  a⁺ = a

State (world frame, rear-axle midpoint): [x, y, ψ, v, ω, a (, b)] in m, rad, m/s, rad/s, m/s².
"""

from __future__ import annotations

import math

import numpy as np

X, Y, YAW, V, W, A = 0, 1, 2, 3, 4, 5


def advance(x: np.ndarray, F: np.ndarray, dt: float) -> None:
    """Step the state ``x`` over ``dt`` [s] in place (ψ left unwrapped: the caller wraps it with
    its own, equal, wrap) and write the transition's Jacobian into ``F``, which comes in as the
    identity (n × n; a bias state, if any, is carried unchanged)."""
    c, s = math.cos(x[YAW]), math.sin(x[YAW])
    F[X, YAW] = -x[V] * s * dt
    F[X, V] = c * dt
    F[Y, YAW] = x[V] * c * dt
    F[Y, V] = s * dt
    F[YAW, W] = dt
    F[V, A] = dt
    x[X] += x[V] * c * dt
    x[Y] += x[V] * s * dt
    x[YAW] += x[W] * dt
    x[V] += x[A] * dt
