"""The simulator's world without a generated field: a stand-in field (plants where a test puts
them) and a fixed command held for a number of ticks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

DT = 0.05  # s, the control tick the world tests drive at


def stub_field(plants=None, bounds=(-10.0, -10.0, 60.0, 10.0), radius=0.06) -> SimpleNamespace:
    """What :class:`optnav.sim2d.world.World` reads of a field: plant centres (m, field frame), their radius (m), the bounds."""
    plants = np.zeros((0, 2)) if plants is None else np.asarray(plants, dtype=float)
    return SimpleNamespace(plants=plants, plant_radius=radius, bounds=bounds)


def drive(world, motor: float, steer: float, ticks: int) -> list:
    """``ticks`` world steps of DT under one motor and steering command: the states."""
    return [world.step(motor, steer, DT) for _ in range(ticks)]
