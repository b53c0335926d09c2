"""The mask-only camera (issue 29): a perception that reads the ground-truth mask alone (oracle,
error model) gets frames without the colour render, and the same masks as the full render."""

from __future__ import annotations

import numpy as np

from optnav.messages import TrueState
from optnav.scenario import load_scenario
from optnav.sim2d.camera import make_camera
from optnav.sim2d.field import generate_field

SMALL = ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=2"]


def test_mask_only_render_gives_the_full_renders_mask():
    sc = load_scenario("paper-hybrid", SMALL)
    fld = generate_field(sc.field, 2)
    cam = make_camera(sc.camera, sc.vehicle, fld, 3, sc.field.growth_days)
    rng = np.random.default_rng(0)
    checked = 0
    # in the rows, across them, and tilted far enough that part of the image sees beyond range
    for x, y, yaw, roll, pitch in [(2.0 + 0.7 * k, 0.485 + 0.1 * rng.normal(), 0.2 * rng.normal(), 0.02, -0.03) for k in range(10)] + [
            (3.0, 0.5, 0.0, 0.0, -0.6), (5.0, 1.4, 1.2, 0.3, 0.1)]:
        img, full = cam.render(x, y, yaw, roll, pitch)
        mask = cam.render_mask(x, y, yaw, roll, pitch)
        assert img.shape == (*full.shape, 3)
        assert mask.dtype == bool and np.array_equal(mask, full)
        checked += bool(full.any())
    assert checked >= 8  # the masks were not empty
    cam.images = False
    s = TrueState(0.4, 2.0, 0.485, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    frame = cam.frame(s)
    assert frame.image is None and np.array_equal(frame.mask, cam.render(2.0, 0.485, 0.0)[1])


def test_runner_skips_the_colour_render_for_a_mask_perception_only():
    from optnav.experiments.episode import Episode
    from optnav.navigators import make_controller

    for mode, want in (("error-model", False), ("oracle", False), ("unet", True)):
        sc = load_scenario("paper-hybrid", [*SMALL, f"perception.mode={mode}"])
        ctrl = make_controller("hybrid", sc)
        assert ctrl.needs_image is want
        ep = Episode(sc, 1, needs_camera=True, needs_image=ctrl.needs_image)
        assert ep.camera.images is want
