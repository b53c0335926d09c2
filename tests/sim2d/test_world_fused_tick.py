"""The world's whole control tick in one compiled call (:func:`optnav.sim2d.world_kernels.tick`).

It reads and writes chipmunk's body struct and calls ``cpSpaceStep`` through its C address; it
must give the reference's states (``physics.backend = "python"``) bit for bit, count the same plant
contacts (pymunk's Python callbacks run from inside the compiled call), and the substep-by-substep
compiled path it replaces (the fallback where the struct layout is not confirmed) must too.
"""

from __future__ import annotations

import math

import numpy as np

from optnav.sim2d import world_kernels as wk
from optnav.sim2d.world import _body_view
from world_backends import ROUGH, backend_worlds



def _drive(worlds, n=1200):
    for k in range(n):
        motor = 0.7 + 0.6 * math.sin(0.004 * k)
        steer = 0.5 * math.sin(0.013 * k)
        states = [w.step(motor, steer, 0.05) for w in worlds]
        assert all(s == states[0] for s in states[1:]), (k, states)
    return states[0]


def test_fused_tick_equals_reference_and_the_substep_path():
    ref, fused = backend_worlds(ROUGH)
    _, substeps = backend_worlds(ROUGH)
    substeps._fused = None  # the fallback: one compiled substep at a time through pymunk's lib
    assert fused._fused is not None and ref._kern is None
    _drive([ref, fused, substeps])
    assert ref.crop_contacts > 0
    for w in (fused, substeps):
        assert w.crop_contacts == ref.crop_contacts and w.contacted_plants == ref.contacted_plants
        assert w.plants_by_kind == ref.plants_by_kind and w.wheel_speeds == ref.wheel_speeds
    # the struct view is the body: what the kernel wrote, pymunk reads
    B, _ = fused._fused
    assert tuple(fused.body.velocity) == (B[wk.B_VX], B[wk.B_VY]) and fused.body.angle == B[wk.B_A]


def test_fused_tick_moves_the_body():
    """Guard against a kernel that skips chipmunk's step: the rover drives off."""
    _, fused = backend_worlds(ROUGH)
    x0 = fused.state.x
    for _ in range(100):
        fused.step(0.8, 0.0, 0.05)
    assert fused.state.x - x0 > 0.5 and fused.body.position.x - x0 > 0.5


def test_body_layout_is_checked():
    """A struct that does not hold the fields where world_kernels expects them gives no view (the fallback)."""
    import pymunk
    from pymunk._chipmunk import ffi, lib

    space = pymunk.Space()
    body = pymunk.Body(1.0, 1.0)
    space.add(body)
    view = _body_view(ffi, lib, body, space)
    assert view is not None and view[0].shape == (wk.BODY_WORDS,) and view[1].dtype == np.int64
    saved = dict(wk.BODY_FIELDS)
    try:
        wk.BODY_FIELDS["velocity"] = (12, 13)  # a wrong layout
        assert _body_view(ffi, lib, body, space) is None
    finally:
        wk.BODY_FIELDS.clear()
        wk.BODY_FIELDS.update(saved)
