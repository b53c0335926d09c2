"""The kinematic bicycle model, written once and evaluated by NumPy, JAX or CasADi.

Reference point: rear-axle midpoint; world frame ENU; yaw θ counter-clockwise from x (east).

    ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = v tan δ / L                       (kinematic)
    extended state [x, y, θ, v, δ], input [a, δ̇]: adds v̇ = a, δ̇ = u₂     (for MPC)

The math below uses only ``ops.sin/cos/tan/stack``; ``ops`` comes from :data:`BACKENDS`
(a small table in the spirit of Brax's backends), so the three evaluations cannot drift.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, Callable

import numpy as np


def _numpy_ops() -> SimpleNamespace:
    return SimpleNamespace(sin=np.sin, cos=np.cos, tan=np.tan, stack=lambda xs: np.stack(xs, axis=-1))


def _jax_ops() -> SimpleNamespace:
    import jax.numpy as jnp

    return SimpleNamespace(sin=jnp.sin, cos=jnp.cos, tan=jnp.tan, stack=lambda xs: jnp.stack(xs, axis=-1))


def _casadi_ops() -> SimpleNamespace:
    import casadi as ca

    return SimpleNamespace(sin=ca.sin, cos=ca.cos, tan=ca.tan, stack=lambda xs: ca.vertcat(*xs))


BACKENDS: dict[str, Callable[[], SimpleNamespace]] = {
    "numpy": _numpy_ops,
    "jax": _jax_ops,
    "casadi": _casadi_ops,
}
_CACHE: dict[str, SimpleNamespace] = {}


def ops_for(backend: str) -> SimpleNamespace:
    """The math namespace of ``backend`` ('numpy', 'jax' or 'casadi')."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend '{backend}'; choose one of {sorted(BACKENDS)}")
    if backend not in _CACHE:
        _CACHE[backend] = BACKENDS[backend]()
    return _CACHE[backend]


def _split(z: Any, n: int, backend: str) -> list[Any]:
    if backend == "casadi":
        return [z[i] for i in range(n)]
    return [z[..., i] for i in range(n)]


def kinematic_rhs(state: Any, control: Any, wheelbase: float, backend: str = "numpy") -> Any:
    """d/dt [x, y, θ] for control [v, δ]. Batched over leading axes (NumPy/JAX)."""
    o = ops_for(backend)
    _, _, th = _split(state, 3, backend)
    v, d = _split(control, 2, backend)
    return o.stack([v * o.cos(th), v * o.sin(th), v * o.tan(d) / wheelbase])


def extended_rhs(state: Any, control: Any, wheelbase: float, backend: str = "numpy") -> Any:
    """d/dt [x, y, θ, v, δ] for control [a, δ̇]."""
    o = ops_for(backend)
    _, _, th, v, d = _split(state, 5, backend)
    a, dd = _split(control, 2, backend)
    return o.stack([v * o.cos(th), v * o.sin(th), v * o.tan(d) / wheelbase, a, dd])


def rk4_step(rhs: Callable[..., Any], state: Any, control: Any, dt: float, wheelbase: float, backend: str = "numpy") -> Any:
    """One classical Runge–Kutta step of ``rhs`` with control held over ``dt`` [s]."""
    k1 = rhs(state, control, wheelbase, backend)
    k2 = rhs(state + 0.5 * dt * k1, control, wheelbase, backend)
    k3 = rhs(state + 0.5 * dt * k2, control, wheelbase, backend)
    k4 = rhs(state + dt * k3, control, wheelbase, backend)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rollout(state0: np.ndarray, controls: np.ndarray, dt: float, wheelbase: float) -> np.ndarray:
    """Integrate the kinematic model (NumPy, RK4) over a (T, 2) control sequence → (T+1, 3)."""
    out = np.empty((len(controls) + 1, 3))
    out[0] = state0
    for k, u in enumerate(controls):
        out[k + 1] = rk4_step(kinematic_rhs, out[k], u, dt, wheelbase)
    return out
