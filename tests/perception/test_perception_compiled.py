"""The compiled mask → path fit (``perception.fit_backend = "compiled"``) against the NumPy reference.

The reference (Sobel images, ``np.nonzero``, ``np.polyfit``-exact least squares, the ray–ground
intersection point by point) is the oracle: the compiled side pixels are the same pixels, the
compiled fit is the same LAPACK fit, and the bird's-eye → ground homography the same map to
round-off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig
from optnav.perception.runtime import boundary_kernels as bk
from optnav.perception.runtime.boundaries import fit_boundaries, polyfit2
from optnav.perception.runtime.pipeline import MaskToPath


def _path_mask(rng: np.random.Generator, h: int = 128, w: int = 96) -> np.ndarray:
    """A bird's-eye path mask: a curved band of random width and offset, a ragged edge and a blob or two."""
    rows = np.arange(h)[:, None]
    cols = np.arange(w)[None, :]
    centre = w / 2 + rng.uniform(-15, 15) + rng.uniform(-3e-3, 3e-3) * (rows - h) ** 2 + rng.uniform(-0.2, 0.2) * (rows - h)
    half = rng.uniform(12, 30) + rng.normal(0.0, 0.8, (h, 1))
    m = np.abs(cols - centre) < half
    for _ in range(int(rng.integers(0, 3))):  # weeds: blobs the path component must ignore
        r, c = rng.integers(0, h), rng.integers(0, w)
        m[max(r - 3, 0) : r + 3, max(c - 3, 0) : c + 3] = True
    return m


def test_side_pixels_and_fits_equal_the_reference():
    rng = np.random.default_rng(3)
    fitted = 0
    for _ in range(60):
        m = _path_mask(rng)
        a = fit_boundaries(m, min_width_ratio=0.5)
        b = fit_boundaries(m, min_width_ratio=0.5, compiled=True)
        assert (a.ok, a.reason, a.n_left, a.n_right, a.row_range) == (b.ok, b.reason, b.n_left, b.n_right, b.row_range)
        if a.ok:
            fitted += 1
            np.testing.assert_allclose(b.left, a.left, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(b.right, a.right, rtol=1e-12, atol=1e-15)
    assert fitted > 40


def test_side_pixels_at_the_top_and_bottom_rows_use_the_reflected_border():
    """A path that touches the raster's first and last rows: the Sobel sums there reflect the border."""
    import cv2

    m = np.zeros((40, 30), np.uint8)
    m[:, 8:20] = 255
    m[0, 7] = m[-1, 20] = 255  # a step on the border rows
    edges = cv2.Canny(m, 50, 150)
    gx = cv2.Sobel(m, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(m, cv2.CV_32F, 0, 1, ksize=3)
    side = (edges > 0) & (np.abs(gx) > np.abs(gy))
    side[:, :2] = side[:, -2:] = False
    buf = np.empty((4, m.size), np.int64)
    nl, nr = bk.side_pixels(m, edges, buf)
    rl, cl = np.nonzero(side & (gx > 0))
    rr, cr = np.nonzero(side & (gx < 0))
    np.testing.assert_array_equal(buf[0, :nl], rl)
    np.testing.assert_array_equal(buf[1, :nl], cl)
    np.testing.assert_array_equal(buf[2, :nr], rr)
    np.testing.assert_array_equal(buf[3, :nr], cr)
    assert 0 in rl and 39 in rr  # the border rows were exercised


@pytest.mark.parametrize("n", [3, 32, 400])
def test_compiled_polyfit2_is_numpys(n):
    rng = np.random.default_rng(n)
    x = rng.uniform(0.0, 128.0, n)
    y = 1e-3 * x * x - 0.4 * x + 30.0 + rng.normal(0.0, 1.0, n)
    np.testing.assert_allclose(bk.polyfit2(x, y), np.polyfit(x, y, 2), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bk.polyfit2(x, y), polyfit2(x, y), rtol=1e-12, atol=1e-14)


def test_mask_to_path_compiled_matches_reference():
    ref = MaskToPath(CameraConfig(), PerceptionConfig(fit_backend="numpy"))
    fast = MaskToPath(CameraConfig(), PerceptionConfig(fit_backend="compiled"))
    rng = np.random.default_rng(5)
    ok = 0
    for _ in range(40):
        m = _path_mask(rng)
        a, b = ref(m), fast(m)
        assert (a.ok, a.reason, a.n_obstacles) == (b.ok, b.reason, b.n_obstacles)
        if not a.ok:
            continue
        ok += 1
        for key in ("goal_xy", "centerline", "obstacles"):
            np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-12)
        for key in ("lateral_offset", "heading_error", "width"):
            assert math.isclose(getattr(b, key), getattr(a, key), rel_tol=0, abs_tol=1e-12), key
    assert ok > 20


def test_birdseye_homography_is_the_ray_ground_intersection():
    bev = MaskToPath().bev
    rc = np.column_stack([np.linspace(-20.0, 120.0, 50), np.linspace(0.0, 127.0, 50)])
    np.testing.assert_allclose(bev.ground_of(rc), bev.to_ground(rc), rtol=0, atol=1e-12)
