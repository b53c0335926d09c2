"""Compiled (numba) kernels of the world's control tick (``physics.backend = "numba"``, the default).

The reference's own functions, jitted: the force code of :mod:`optnav.sim2d.world_tick` and the
ground lookup of :mod:`optnav.sim2d.footprint` are written once, as plain Python that numba
compiles unchanged, and run as Python in ``physics.backend = "python"`` (the oracle, and the old
code ``optnav bench episode`` times beside the new). No ``fastmath``, so no reassociation and
no fused multiply-adds: the two backends give the same numbers to the last bit
(``tests/sim2d/test_world_kernels.py`` checks it).

Why: the force code is ~100 float operations a substep and the ground ~60 a wheel; as Python
bytecode that is tens of µs a tick, compiled it is well under one, plus one dispatch a call.
The buffers (``K``, ``T``, ``S``, ``G``, ``MU``) are :mod:`optnav.sim2d.world_tick`'s, as float64
arrays. ``cache=True``: compiled once per machine.
"""

from __future__ import annotations

from numba import njit

from optnav.sim2d import footprint, world_tick

begin_tick = njit(cache=True)(world_tick.begin_tick)
substep = njit(cache=True)(world_tick.substep)
sample = njit(cache=True)(footprint.sample)
attitude = njit(cache=True)(footprint.attitude)
