"""Synthetic ZED2 camera: determinism, ground truth, conditions, attitude."""

import math

import numpy as np
import pytest

from optnav.messages import TrueState
from optnav.models.camera import CameraModel
from optnav.models.camera import CameraConfig
from optnav.sim2d.layouts import row_layout
from optnav.sim2d.camera import Conditions, SyntheticCamera, canopy_radius

SP = 0.97
FIELD = row_layout(n_rows=8, row_spacing=SP, weed_density=1.0, seed=2)
Y_PATH = 3.5 * SP  # centre of the path between rows 3 and 4 (0-based)


def test_shapes_and_determinism():
    a = SyntheticCamera(FIELD, seed=5).render(5.0, Y_PATH, 0.1, 0.02, -0.01)
    b = SyntheticCamera(FIELD, seed=5).render(5.0, Y_PATH, 0.1, 0.02, -0.01)
    c = SyntheticCamera(FIELD, seed=6).render(5.0, Y_PATH, 0.1, 0.02, -0.01)
    assert a[0].shape == (180, 320, 3) and a[0].dtype == np.uint8
    assert a[1].shape == (180, 320) and a[1].dtype == bool
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert np.array_equal(a[1], c[1])  # the mask is geometry only


def test_mask_is_path_between_centre_rows():
    cam = SyntheticCamera(FIELD, seed=0)
    model = cam.model
    for dy, yaw in [(0.0, 0.0), (0.2, 0.1), (-0.25, -0.15)]:
        img, mask = cam.render(5.0, Y_PATH + dy, yaw)
        # ground points in the robot frame at 1.5 m ahead: path centre, and the neighbouring paths' centres
        for lat, expect in [(0.0, True), (SP, False), (-SP, False)]:
            wx, wy = 6.5, Y_PATH + lat
            c, s = math.cos(yaw), math.sin(yaw)
            d = np.array([wx - 5.0, wy - (Y_PATH + dy)])
            pr = np.array([[c * d[0] + s * d[1], -s * d[0] + c * d[1]]])
            uv, inside = model.project(pr)
            assert inside[0]
            u, v = np.round(uv[0]).astype(int)
            assert mask[v, u] == expect
        # mask fraction: one 0.97 m path of a wide view
        assert 0.1 < mask.mean() < 0.45


def test_plants_sit_on_row_lines():
    cam = SyntheticCamera(FIELD, seed=0, conditions=Conditions(growth_days=35, plant_shadow=0.0, noise=0.0))
    img, _ = cam.render(5.0, Y_PATH, 0.0)
    green = (img[..., 1].astype(int) - img[..., 0].astype(int)) > 25
    # pixels that see the row lines ±0.485 m are mostly canopy; the path centre is soil
    xy, _ = cam.model.ground_grid()
    on_row = np.abs(np.abs(xy[..., 1]) - SP / 2) < 0.03
    mid = np.abs(xy[..., 1]) < 0.15
    assert green[on_row].mean() > 0.6
    assert green[mid].mean() < 0.1


def test_growth_and_weeds_change_the_image():
    def green_frac(**kw):
        f = row_layout(n_rows=8, row_spacing=SP, weed_density=kw.pop("weeds", 0.0), seed=2)
        img, _ = SyntheticCamera(f, seed=0, conditions=Conditions(noise=0.0, **kw)).render(5.0, Y_PATH, 0.0)
        return float(((img[..., 1].astype(int) - img[..., 0]) > 25).mean())

    assert canopy_radius(40) > 3 * canopy_radius(5)
    assert green_frac(growth_days=40) > 1.8 * green_frac(growth_days=8)
    assert green_frac(growth_days=20, weeds=15.0) > green_frac(growth_days=20, weeds=0.0) + 0.008


def test_shadows_and_lighting_darken():
    base = SyntheticCamera(FIELD, seed=0, conditions=Conditions(noise=0.0, plant_shadow=0.0))
    img0, _ = base.render(5.0, Y_PATH, 0.0)
    dark, _ = base.with_conditions(band_shadow=0.7).render(5.0, Y_PATH, 0.0)
    robot, _ = base.with_conditions(robot_shadow=0.8, sun_azimuth=math.pi, sun_elevation=0.5).render(5.0, Y_PATH, 0.0)
    dim, _ = base.with_conditions(brightness=0.6).render(5.0, Y_PATH, 0.0)
    assert dark.mean() < img0.mean() - 5
    assert robot.mean() < img0.mean() - 2  # sun behind the robot (west, robot facing east): shadow ahead
    assert dim.mean() == pytest.approx(0.6 * img0.mean(), rel=0.05)
    warm, _ = base.with_conditions(white_balance=(1.1, 1.0, 0.85)).render(5.0, Y_PATH, 0.0)
    assert warm[..., 0].mean() > img0[..., 0].mean() and warm[..., 2].mean() < img0[..., 2].mean()


def test_headland_beyond_row_end():
    cam = SyntheticCamera(FIELD, seed=0)
    _, inside = cam.render(10.0, Y_PATH, 0.0)
    _, near_end = cam.render(19.0, Y_PATH, 0.0)  # rows end at x = 20 m, ~1 m ahead of the camera foot
    _, beyond = cam.render(21.5, Y_PATH, 0.0)  # in the headland, rows behind
    assert near_end.mean() < 0.7 * inside.mean()
    assert beyond.sum() == 0


def test_roll_and_pitch_move_the_view():
    cam = SyntheticCamera(FIELD, seed=0)
    _, m0 = cam.render(5.0, Y_PATH, 0.0)
    _, mr = cam.render(5.0, Y_PATH, 0.0, roll=math.radians(5))
    _, mp = cam.render(5.0, Y_PATH, 0.0, pitch=math.radians(5))
    # the ground truth under attitude agrees with the camera model: project the path centre
    for roll, pitch, m in [(math.radians(5), 0.0, mr), (0.0, math.radians(5), mp)]:
        uv, inside = cam.model.project(np.array([[1.8, 0.0]]), roll, pitch)
        assert inside[0] and m[int(round(uv[0, 1])), int(round(uv[0, 0]))]
    # (rolling about the ground line moves the camera sideways and turns it back: the shift is small)
    assert (mr != m0).mean() > 0.002 and (mp != m0).mean() > 0.01
    # nose down: the far edge comes closer, so the path occupies more of the top rows
    assert mp[:20].mean() > m0[:20].mean()


def test_resolution_keeps_geometry():
    big = SyntheticCamera(FIELD, CameraConfig(width=1280, height=720), seed=0).render(5.0, Y_PATH, 0.05)[1]
    small = SyntheticCamera(FIELD, seed=0).render(5.0, Y_PATH, 0.05)[1]
    down = big.reshape(180, 4, 320, 4).mean(axis=(1, 3)) > 0.5
    assert (down == small).mean() > 0.985
    assert CameraModel.from_config(CameraConfig(width=1280, height=720)).fx == pytest.approx(
        4 * CameraModel.from_config(CameraConfig()).fx
    )


def test_frame_from_true_state():
    cam = SyntheticCamera(FIELD, seed=0)
    st = TrueState(t=1.5, x=5.0, y=Y_PATH, yaw=0.0, vx=0.5, vy=0.0, yaw_rate=0.0, steer=0.0, roll=0.01, pitch=0.02)
    f = cam.frame(st)
    assert f.t == 1.5 and f.image.shape == (180, 320, 3) and f.mask is not None
    np.testing.assert_allclose(f.pose, [5.0, Y_PATH, 0.0])
    img, mask = cam.render(5.0, Y_PATH, 0.0, 0.01, 0.02)
    assert np.array_equal(mask, f.mask)


def test_camera_config_rejects_horizon():
    from optnav.config import ConfigError, validate

    with pytest.raises(ConfigError, match="horizon"):
        validate(CameraConfig, {"tilt_deg": 60.0, "vfov_deg": 70.0}, "camera")


def test_make_camera_for_a_scenario_field():
    from optnav.scenario import load_scenario
    from optnav.sim2d.camera import make_camera
    from optnav.sim2d.field import generate_field

    sc = load_scenario("default", ["field.growth_days=12", "camera.rate_hz=5"])
    fld = generate_field(sc.field, sc.seed)
    cam = make_camera(sc.camera, sc.vehicle, fld, 1, sc.field.growth_days)
    assert cam.rate_hz == 5.0 and cam.conditions.growth_days == 12
    c = fld.path_centerline(1)
    i = len(c) // 3
    d = c[i + 1] - c[i]
    img, mask = cam.render(c[i, 0], c[i, 1], math.atan2(d[1], d[0]))
    assert 0.1 < mask.mean() < 0.45
    # the mask's bottom-centre pixel is on the path the robot stands on
    assert mask[-1, cam.model.width // 2]


# ---------------------------------------------------------------- the tiled renderer vs its reference

LOOKS = [
    dict(),
    dict(plant_shadow=0.7, robot_shadow=0.6, sun_azimuth=3.0, sun_elevation=0.6, growth_days=12.0),
    dict(band_shadow=0.6, brightness=0.75, white_balance=(1.1, 1.0, 0.9), soil_tone=0.8, weed_scale=1.6),
]


@pytest.mark.parametrize("look", LOOKS)
def test_tiled_camera_looks_like_the_reference_renderer(look):
    """Same field, seed and conditions: the per-frame window renderer (the one the tiled camera
    replaced) and the tiled one agree in colour, canopy cover and mask, frame by frame."""
    from optnav.sim2d.camera_reference import WindowCamera

    f = row_layout(n_rows=8, row_spacing=SP, weed_density=6.0, curvature_amplitude=0.2, seed=4)
    cond = Conditions(**look)
    new, old = SyntheticCamera(f, seed=3, conditions=cond), WindowCamera(f, seed=3, conditions=cond)
    for x, dy, yaw, roll, pitch in [(5.0, 0.0, 0.0, 0.0, 0.0), (9.0, 0.15, 0.2, 0.03, -0.02), (17.5, -0.1, -0.1, -0.02, 0.03)]:
        a, ma = old.render(x, Y_PATH + dy, yaw, roll, pitch)
        b, mb = new.render(x, Y_PATH + dy, yaw, roll, pitch)
        assert np.abs(a.mean(axis=(0, 1)) - b.mean(axis=(0, 1))).max() < 2.0  # grey levels (of ≈ 40–130)
        assert abs(a.std() - b.std()) < 1.5
        green = lambda im: ((im[..., 1].astype(int) - im[..., 0]) > 25).mean()  # noqa: E731
        assert abs(green(a) - green(b)) < 0.01
        assert (ma & mb).sum() / max((ma | mb).sum(), 1) > 0.97  # edges move by at most a raster pixel
        # pixel by pixel the two differ by the sensor noise and the soil resampling, not by content
        assert np.median(np.abs(a.astype(int) - b.astype(int))) <= 5


def test_tiles_are_the_same_whatever_the_cache_held():
    """A tile dropped from the cache and drawn again is identical, so a frame does not depend on
    which frames came before it (nor on tile seams: views here straddle several tiles)."""
    poses = [(x, Y_PATH + 0.1 * math.sin(x), 0.05 * math.cos(x)) for x in np.linspace(2.0, 18.0, 9)]
    big = SyntheticCamera(FIELD, seed=1, conditions=Conditions(noise=0.0))
    small = SyntheticCamera(FIELD, seed=1, conditions=Conditions(noise=0.0))
    small.texture.max_tiles = 2
    for p in poses + poses[::-1]:
        a, ma = big.render(*p)
        b, mb = small.render(*p)
        assert np.array_equal(a, b) and np.array_equal(ma, mb)
    assert small.texture.tiles_drawn > big.texture.tiles_drawn  # the small cache did redraw


def test_ground_homography_is_the_camera_projection():
    model = CameraModel.from_config(CameraConfig())
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(0.3, 3.0, 50), rng.uniform(-2.0, 2.0, 50)])
    for roll, pitch in [(0.0, 0.0), (0.04, -0.03), (-0.06, 0.05)]:
        uv, _ = model.project(xy, roll, pitch)
        h = model.ground_homography(roll, pitch) @ np.column_stack([xy, np.ones(50)]).T
        assert np.all(h[2] > 0)
        np.testing.assert_allclose((h[:2] / h[2]).T, uv, atol=1e-9)
