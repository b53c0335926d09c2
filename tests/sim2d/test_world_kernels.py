"""The compiled world tick (``physics.backend = "numba"``) against the Python reference, bit for bit.

:mod:`optnav.sim2d.world_kernels` writes the reference's force code and ground sampling as the
same IEEE operations in the same order, so the two backends must give *equal* states (not
close ones) on rough ground with gullies, side slopes, loose soil and a steering linkage with
play and misalignment, and count the same plant contacts.
"""

from __future__ import annotations

import math

import pytest

from world_backends import ROUGH, backend_worlds



BASE = ["field.n_plots=1", "field.row_length=12.0", "route.n_paths=2"]
# wheels that spin at the friction limit, and exactly level ground with motors without back-EMF:
# with "rough" and "default" every branch of optnav.sim2d.world_tick and footprint runs
SPIN = ROUGH + ["terrain.friction=0.15", "terrain.loose_soil_friction=0.1", "physics.motor_force=3000"]
LEVEL = BASE + ["terrain.roughness=0.0", "physics.motor_back_emf=0.0", "physics.steer_backlash_deg=3.0"]


@pytest.mark.parametrize("overrides", [ROUGH, BASE, SPIN, LEVEL], ids=["rough", "default", "spin", "level"])
def test_compiled_world_equals_reference_bit_for_bit(overrides):
    ref, fast = backend_worlds(overrides)
    assert fast._kern is not None and ref._kern is None
    rolls = 0
    for k in range(1500):
        motor = 0.7 + 0.6 * math.sin(0.004 * k)  # beyond 1 at times: clipped
        steer = 0.5 * math.sin(0.013 * k)  # beyond max_steer at times: clamped
        a, b = ref.step(motor, steer, 0.05), fast.step(motor, steer, 0.05)
        assert a == b, (k, a, b)
        assert ref.wheel_speeds == fast.wheel_speeds and ref.servo == fast.servo
        rolls += a.roll != 0.0
    assert ref.crop_contacts > 0 and ref.crop_contacts == fast.crop_contacts
    assert ref.contacted_plants == fast.contacted_plants and ref.plants_by_kind == fast.plants_by_kind
    if overrides is ROUGH:  # the slopes, the loose soil and the linkage were exercised
        assert rolls > 1000 and ref._loose and ref._linkage


def test_compiled_world_feels_the_ground():
    """Guard against a kernel that ignores its inputs: loose soil and slopes change the path."""
    rough, _ = backend_worlds(ROUGH)
    flat, _ = backend_worlds(["field.n_plots=1", "field.row_length=12.0", "route.n_paths=2", "physics.steer_backlash_deg=2.0", "physics.steer_offset_deg=0.7"])
    _, rough_fast = backend_worlds(ROUGH)
    _, flat_fast = backend_worlds(["field.n_plots=1", "field.row_length=12.0", "route.n_paths=2", "physics.steer_backlash_deg=2.0", "physics.steer_offset_deg=0.7"])
    for _ in range(400):
        for w in (rough, flat, rough_fast, flat_fast):
            w.step(0.8, 0.1, 0.05)
    assert rough_fast.state == rough.state and flat_fast.state == flat.state
    assert abs(rough.state.y - flat.state.y) > 1e-3 or abs(rough.state.x - flat.state.x) > 1e-3
