"""Camera model, bird's-eye view and mask → ground pipeline geometry."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.perception.runtime.birdseye import BirdsEyeView
from optnav.models.camera import CameraModel
from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig
from optnav.perception.modes.oracle import OraclePerception
from optnav.perception.runtime.pipeline import OBSTACLE_PAD, MaskToPath
from optnav.sim2d.layouts import row_layout
from optnav.sim2d.camera import SyntheticCamera

CAM = CameraModel.from_config(CameraConfig())


def test_intrinsics_from_fov():
    m = CameraModel.from_config(CameraConfig(), 1280, 720)
    assert m.fx == pytest.approx(640 / math.tan(math.radians(55)))
    assert m.fy == pytest.approx(360 / math.tan(math.radians(35)))
    # the outermost pixel edges subtend the full field of view
    d = m.pixel_rays(np.array([[-0.5, m.cy], [m.width - 0.5, m.cy]]))
    assert math.degrees(math.atan(d[1, 0]) - math.atan(d[0, 0])) == pytest.approx(110.0)
    d = m.pixel_rays(np.array([[m.cx, -0.5], [m.cx, m.height - 0.5]]))
    assert math.degrees(math.atan(d[1, 1]) - math.atan(d[0, 1])) == pytest.approx(70.0)


def test_optical_axis_and_ground_origin():
    xy, ok = CAM.unproject(np.array([[CAM.cx, CAM.cy]]))
    assert ok[0]
    # 1.5 m high, 25° from vertical: axis meets the ground h·tan(25°) ahead of the camera foot
    assert xy[0, 0] == pytest.approx(CAM.mount_x + 1.5 * math.tan(math.radians(25)))
    assert xy[0, 1] == pytest.approx(0.0, abs=1e-12)
    # image left is robot left (+y)
    xy, _ = CAM.unproject(np.array([[0.0, CAM.cy], [CAM.width - 1.0, CAM.cy]]))
    assert xy[0, 1] > 0 > xy[1, 1]


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(0.6, 2.4), y=st.floats(-1.2, 1.2),
    roll=st.floats(-0.1, 0.1), pitch=st.floats(-0.1, 0.1),
)
def test_ground_point_round_trip(x, y, roll, pitch):
    p = np.array([[x, y]])
    uv, inside = CAM.project(p, roll, pitch)
    assert inside[0]
    back, ok = CAM.unproject(uv, roll, pitch)
    assert ok[0]
    np.testing.assert_allclose(back, p, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(u=st.floats(0, 319), v=st.floats(0, 179))
def test_pixel_round_trip(u, v):
    uv = np.array([[u, v]])
    xy, ok = CAM.unproject(uv)
    assert ok[0]
    back, _ = CAM.project(xy)
    np.testing.assert_allclose(back, uv, atol=1e-7)


def test_birdseye_homography_from_camera_model():
    bev = BirdsEyeView.from_config(CAM, PerceptionConfig())
    # the raster's corner points are the ground rectangle's corners, via the camera model
    corners = np.array([[-0.5, -0.5], [bev.width - 0.5, -0.5], [bev.width - 0.5, bev.height - 0.5], [-0.5, bev.height - 0.5]])
    np.testing.assert_allclose(bev.to_ground(corners), bev.ground_corners(), atol=1e-9)
    # homography path (raster → image → ray–ground) equals the raster's linear metric grid
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(bev.x_near, bev.x_far, 50), rng.uniform(-1.2, 1.2, 50)], axis=-1)
    np.testing.assert_allclose(bev.to_ground(bev.from_ground(pts)), pts, atol=1e-6)
    with pytest.raises(ValueError, match="expects"):
        bev.warp(np.zeros((10, 10, 3), np.uint8))


@pytest.mark.parametrize("offset,yaw_deg", [(0.0, 0.0), (0.12, 3.0), (-0.18, -6.0), (0.05, 10.0), (-0.08, 8.0)])
def test_straight_rows_offset_and_heading(offset, yaw_deg):
    """Rendered frame of straight rows, robot at a known offset and heading → within 2 cm and 1°."""
    field = row_layout(n_rows=8, row_spacing=0.97, seed=3)
    cfg = CameraConfig(width=640, height=360)
    cam = SyntheticCamera(field, cfg, seed=1)
    yc = 3.5 * 0.97  # centre of the path between rows 4 and 5 (0-based 3 and 4)
    yaw = math.radians(yaw_deg)
    img, mask = cam.render(6.0, yc - offset, yaw)
    r = OraclePerception(cfg).process_mask(mask)
    assert r.ok, r.reason
    # the centreline in the robot frame: y = offset / cos(yaw) at x = 0, direction −yaw
    assert r.lateral_offset == pytest.approx(offset / math.cos(yaw), abs=0.02)
    assert math.degrees(r.heading_error) == pytest.approx(-yaw_deg, abs=1.0)
    assert r.width == pytest.approx(0.97, abs=0.05)
    assert r.goal_xy[0] == pytest.approx(2.0)
    assert r.goal_xy[1] == pytest.approx(offset / math.cos(yaw) - 2.0 * math.tan(yaw), abs=0.03)


def test_obstacles_padded_fixed_size():
    cfg = PerceptionConfig(n_obstacles=10, max_obstacles=40)
    field = row_layout(n_rows=6, seed=0)
    cam = SyntheticCamera(field, seed=0)
    _, mask = cam.render(5.0, 2.5 * 0.97, 0.0)
    r = OraclePerception(CameraConfig(), cfg).process_mask(mask)
    assert r.ok
    assert r.obstacles.shape == (40, 2) and r.n_obstacles == 20
    assert np.all(r.obstacles[20:] == OBSTACLE_PAD)
    left, right = r.obstacles[:10], r.obstacles[10:20]
    assert np.all(left[:, 1] > 0.3) and np.all(right[:, 1] < -0.3)  # the two row lines ≈ ±0.485 m


def _bev_shape():
    p = PerceptionConfig()
    return p.bev_height, p.bev_width


def test_no_path_reasons():
    to_path = MaskToPath()
    H, W = _bev_shape()
    r = to_path(np.zeros((H, W), bool))
    assert not r.ok and "empty" in r.reason and np.isnan(r.goal_xy).all()
    r = to_path(np.ones((H, W), bool))
    assert not r.ok and "all path" in r.reason
    m = np.zeros((H, W), bool)
    m[:, 40:43] = True  # 3 px ≈ 7.5 cm wide: implausible
    r = to_path(m)
    assert not r.ok and "width" in r.reason
    m = np.zeros((H, W), bool)
    m[120:, 30:60] = True  # only a sliver of rows: too few edge pixels
    r = to_path(m)
    assert not r.ok and "edge pixels" in r.reason
    # an hourglass: the path pinches to nothing mid-way
    rows = np.arange(H)[:, None]
    cols = np.arange(W)[None, :]
    left_edge, right_edge = 10 + rows * 0.6, 86 - rows * 0.6
    x = (cols > np.minimum(left_edge, right_edge)) & (cols < np.maximum(left_edge, right_edge))
    r = to_path(x)
    assert not r.ok and "converge" in r.reason


def test_bad_mask_shape():
    with pytest.raises(ValueError, match="expected"):
        MaskToPath()(np.zeros((10, 10), bool))
    with pytest.raises(ValueError, match="mask of shape"):
        OraclePerception().process_mask(np.zeros((5, 5), bool))


def test_oracle_noise_and_dropout_seeded():
    field = row_layout(n_rows=6, seed=0)
    cam = SyntheticCamera(field, seed=0)
    _, mask = cam.render(5.0, 2.5 * 0.97, 0.0)
    cfg = PerceptionConfig(oracle_noise=0.05, oracle_dropout=0.3)
    a = [OraclePerception(CameraConfig(), cfg, seed=7).process_mask(mask) for _ in range(1)]
    o1, o2 = OraclePerception(CameraConfig(), cfg, seed=7), OraclePerception(CameraConfig(), cfg, seed=7)
    r1 = [o1.process_mask(mask) for _ in range(30)]
    r2 = [o2.process_mask(mask) for _ in range(30)]
    assert [r.ok for r in r1] == [r.ok for r in r2]
    offs = np.array([r.lateral_offset for r in r1 if r.ok])
    assert np.allclose(offs, [r.lateral_offset for r in r2 if r.ok])
    drops = sum(not r.ok for r in r1)
    assert 3 <= drops <= 18 and all("dropout" in r.reason for r in r1 if not r.ok)
    assert offs.std() > 0.005  # noise moves the centreline
    clean = OraclePerception(CameraConfig(), PerceptionConfig()).process_mask(mask)
    assert abs(offs.mean() - clean.lateral_offset) < 0.05
    assert a[0] is not None


def test_oracle_does_not_import_torch():
    code = (
        "import sys\n"
        "from optnav.perception.modes.oracle import OraclePerception\n"
        "from optnav.sim2d.layouts import row_layout\n"
        "from optnav.sim2d.camera import SyntheticCamera\n"
        "m = SyntheticCamera(row_layout(n_rows=6)).render(5.0, 2.4, 0.0)[1]\n"
        "assert OraclePerception().process_mask(m).ok\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
