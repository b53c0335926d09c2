"""The Dynamic Window Approach (Fox et al. 1997) for an Ackermann rover: JAX-vectorised, or one compiled loop nest.

:mod:`~optnav.planners.dwa.planner` the JAX planner (the window, rollouts and admissibility;
``dwa.backend = "jax"``); :mod:`~optnav.planners.dwa.compiled` the same planner on the numba kernel
:mod:`~optnav.planners.dwa.kernel` (``dwa.backend = "numba"``, the default: ≈ 10× less CPU a plan,
``optnav bench dwa``); :mod:`~optnav.planners.dwa.window` and :mod:`~optnav.planners.dwa.footprint`
the parts both share; :mod:`~optnav.planners.dwa.clearance` the JAX footprint-to-obstacle distances;
:mod:`~optnav.planners.dwa.critics` the weighted cost terms; :mod:`~optnav.planners.dwa.config` its
settings; :mod:`~optnav.planners.dwa.reference` a float64 NumPy twin the tests check both against.
"""

from __future__ import annotations

import functools

from optnav.planners.dwa.config import DWAConfig

__all__ = ["DWA", "CompiledDWA", "DWAConfig", "cached_dwa", "make_dwa"]


def make_dwa(cfg: DWAConfig, vehicle):
    """A new planner of ``cfg.backend`` (JAX is imported only for ``"jax"``)."""
    if cfg.backend == "jax":
        from optnav.planners.dwa.planner import DWA

        return DWA(cfg, vehicle)
    from optnav.planners.dwa.compiled import CompiledDWA

    return CompiledDWA(cfg, vehicle)


@functools.lru_cache(maxsize=32)
def cached_dwa(cfg: DWAConfig, vehicle):
    """The process's one planner for (config, vehicle): every episode of a sweep worker reuses
    its compiled functions (the JAX jit, the numba kernel) instead of building them again."""
    return make_dwa(cfg, vehicle)


def __getattr__(name: str):
    """``DWA`` loads JAX, ``CompiledDWA`` numba: imported on first use, so a scenario that only reads
    :class:`DWAConfig` (every scenario does) pays neither import."""
    if name == "DWA":
        from optnav.planners.dwa.planner import DWA

        return DWA
    if name == "CompiledDWA":
        from optnav.planners.dwa.compiled import CompiledDWA

        return CompiledDWA
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
