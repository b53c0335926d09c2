"""The camera's compiled row query (``SyntheticCamera.compiled``) against its NumPy reference."""

from __future__ import annotations

import numpy as np

from optnav.scenario import load_scenario
from optnav.sim2d.camera import make_camera
from optnav.sim2d.field import generate_field

SMALL = ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=2"]


def test_compiled_centre_rows_are_the_reference_rows():
    sc = load_scenario("paper-hybrid", SMALL)
    fld = generate_field(sc.field, 2)
    cam = make_camera(sc.camera, sc.vehicle, fld, 3, sc.field.growth_days)
    rng = np.random.default_rng(1)
    poses = [(rng.uniform(-3.0, 14.0), rng.uniform(-1.5, 3.5), rng.uniform(-np.pi, np.pi)) for _ in range(300)]
    got, want = [], []
    for p in poses:
        cam.compiled = True
        got.append(cam.centre_rows(*p))
        cam.compiled = False
        want.append(cam.centre_rows(*p))
    assert got == want
    sides = {r for r in want if r is not None}
    assert len(sides) >= 3 and None in want  # several row pairs, and poses with no row on one side
    # and the mask follows: the same frame either way
    cam.compiled = True
    a = cam.render_mask(2.0, 0.485, 0.05)
    cam.compiled = False
    assert np.array_equal(a, cam.render_mask(2.0, 0.485, 0.05)) and a.any()
