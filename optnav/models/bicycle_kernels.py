"""Compiled (numba) kinematic-bicycle rollout: :func:`optnav.models.bicycle.rollout`'s last state.

The remote-control operator carries his delayed view of the rover forward over the commands he
gave since (:class:`optnav.navigators.operator.Operator`, every correction): a few RK4 steps of
the kinematic bicycle, d/dt [x, y, θ] = [v cos θ, v sin θ, v tan δ / L] with (v, δ) held over each
step. :func:`rollout_end` is :func:`~optnav.models.bicycle.rollout` (NumPy, the reference the
tests compare against) written with its operations in its order on scalars: the same numbers
where NumPy's sin, cos and tan are the C library's (x86-64 without AVX-512 here).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _rhs(th: float, v: float, d: float, wheelbase: float) -> tuple[float, float, float]:
    return v * math.cos(th), v * math.sin(th), v * math.tan(d) / wheelbase


@njit(cache=True)
def rollout_end(x: float, y: float, th: float, controls: np.ndarray, dt: float, wheelbase: float) -> tuple[float, float, float]:
    """The state (x [m], y [m], θ [rad]) after the (T, 2) controls (v [m/s], δ [rad]), each held ``dt`` [s] (RK4)."""
    h = 0.5 * dt
    sixth = dt / 6.0
    for k in range(controls.shape[0]):
        v, d = controls[k, 0], controls[k, 1]
        a0, a1, a2 = _rhs(th, v, d, wheelbase)
        b0, b1, b2 = _rhs(th + h * a2, v, d, wheelbase)
        c0, c1, c2 = _rhs(th + h * b2, v, d, wheelbase)
        e0, e1, e2 = _rhs(th + dt * c2, v, d, wheelbase)
        x = x + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + e0)
        y = y + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + e1)
        th = th + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + e2)
    return x, y, th
