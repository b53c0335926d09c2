"""Rough ground: flat when roughness = 0, seeded, correlated, with the configured statistics."""

import math

import numpy as np
import pytest

from optnav.sim2d.terrain import Terrain
from optnav.sim2d.config import TerrainConfig

BOUNDS = (0.0, 0.0, 40.0, 12.0)


def _pts(n=2000, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 40.0, n), rng.uniform(0.0, 12.0, n)


def test_roughness_zero_is_exactly_flat_and_uniform():
    cfg = TerrainConfig(roughness=0.0, rolling_resistance=0.05)
    t = Terrain(cfg, BOUNDS, seed=3)
    x, y = _pts()
    s = t.sample(x, y)
    assert t.flat
    assert np.all(s.crr == 0.05)
    assert np.all(s.slope_x == 0.0) and np.all(s.slope_y == 0.0) and np.all(s.height == 0.0)
    assert t.point(12.3, 4.5) == (0.05, 0.0, 0.0, 0.0)


def test_same_seed_same_ground_other_seed_differs():
    cfg = TerrainConfig()
    a, b, c = Terrain(cfg, BOUNDS, 7), Terrain(cfg, BOUNDS, 7), Terrain(cfg, BOUNDS, 8)
    assert np.array_equal(a.grid, b.grid)
    assert not np.allclose(a.grid, c.grid)


def test_statistics_match_config():
    cfg = TerrainConfig(roughness=1.0, rolling_resistance=0.06, rolling_resistance_sigma=0.01,
                        side_slope_sigma_deg=2.0, gullies_per_100m=0.0, correlation_length=1.0)
    t = Terrain(cfg, (0.0, 0.0, 80.0, 80.0), seed=0)
    crr, gx, gy = t.grid[..., 0], t.grid[..., 1], t.grid[..., 2]
    assert crr.mean() == pytest.approx(0.06, abs=0.002)
    assert crr.std() == pytest.approx(0.01, rel=0.15)
    slope_rms = math.sqrt(0.5 * (np.mean(gx**2) + np.mean(gy**2)))
    assert slope_rms == pytest.approx(math.tan(math.radians(2.0)), rel=0.02)
    # roughness scales the field
    t2 = Terrain(cfg.model_copy(update={"roughness": 2.0}), (0.0, 0.0, 80.0, 80.0), seed=0)
    assert t2.grid[..., 0].std() == pytest.approx(2 * crr.std(), rel=0.15)


def test_spatially_correlated_over_the_correlation_length():
    cfg = TerrainConfig(correlation_length=1.5, gullies_per_100m=0.0)
    t = Terrain(cfg, (0.0, 0.0, 60.0, 60.0), seed=2)
    rng = np.random.default_rng(0)
    x = rng.uniform(5, 40, 4000)
    y = rng.uniform(5, 40, 4000)

    def corr(d):
        a = t.sample(x, y).crr
        b = t.sample(x + d, y).crr
        return np.corrcoef(a, b)[0, 1]

    assert corr(0.1) > 0.95
    assert corr(15.0) < 0.2


def test_fast_point_query_equals_vectorized_library_query():
    t = Terrain(TerrainConfig(gullies_per_100m=20.0), BOUNDS, seed=5)
    x, y = _pts(500)
    x = np.concatenate([x, [-100.0, 200.0]])  # outside the grid: nearest edge
    y = np.concatenate([y, [-50.0, 60.0]])
    s = np.column_stack(t.sample(x, y))
    p = np.array([t.point(a, b) for a, b in zip(x, y)])
    np.testing.assert_allclose(p, s, atol=1e-12)
    # body-frame footprint: points (dx, dy) of a body at (3, 4) heading 0.6 rad
    offsets = [(0.0, 0.3), (0.0, -0.3), (0.8, 0.3), (0.8, -0.3)]
    c, sn = np.cos(0.6), np.sin(0.6)
    fx = np.array([3.0 + dx * c - dy * sn for dx, dy in offsets])
    fy = np.array([4.0 + dx * sn + dy * c for dx, dy in offsets])
    np.testing.assert_allclose(np.array(t.footprint(3.0, 4.0, c, sn, offsets)), np.column_stack(t.sample(fx, fy)), atol=1e-12)


def test_slope_channels_are_the_height_gradient():
    t = Terrain(TerrainConfig(gullies_per_100m=10.0, grid_resolution=0.02), (0.0, 0.0, 20.0, 6.0), seed=4)
    x, y = _pts(400)
    x, y = x / 2.0, y / 2.0
    e = 0.01
    s = t.sample(x, y)
    dhx = (t.height(x + e, y) - t.height(x - e, y)) / (2 * e)
    dhy = (t.height(x, y + e) - t.height(x, y - e)) / (2 * e)
    scale = np.sqrt(np.mean(s.slope_x**2 + s.slope_y**2))
    assert np.sqrt(np.mean((dhx - s.slope_x) ** 2 + (dhy - s.slope_y) ** 2)) < 0.1 * scale


def test_gullies_count_depth_and_resistance():
    cfg = TerrainConfig(gullies_per_100m=10.0, gully_depth=0.08, gully_width=0.5, side_slope_sigma_deg=0.0,
                        rolling_resistance_sigma=0.0, gully_rolling_resistance=0.1)
    t = Terrain(cfg, (0.0, 0.0, 100.0, 10.0), seed=9)
    assert len(t.gullies) == 10  # 10 per 100 m of row, 100 m of row
    for gx, gy, ang, _width, depth, _ in t.gullies:
        assert 0.5 * 0.08 <= depth <= 1.5 * 0.08
        assert abs(ang) <= math.radians(cfg.gully_max_angle_deg) + 1e-12
        s = t.sample(np.array([gx]), np.array([gy]))
        assert s.height[0] < -0.3 * depth  # the bed lies below the surroundings
        assert s.crr[0] > cfg.rolling_resistance + 0.05  # loose soil at the bed
    # away from every gully the ground is the base level
    far = t.sample(np.array([t.gullies[:, 0].min() - 3.0]), np.array([5.0]))
    if not np.any(np.abs(t.gullies[:, 0] - (t.gullies[:, 0].min() - 3.0)) < 2.0):
        assert far.height[0] == pytest.approx(0.0, abs=1e-12)


def test_gullies_push_sideways_when_oblique():
    cfg = TerrainConfig(gullies_per_100m=20.0, side_slope_sigma_deg=0.0, rolling_resistance_sigma=0.0,
                        gully_max_angle_deg=40.0)
    t = Terrain(cfg, (0.0, 0.0, 50.0, 6.0), seed=1)
    x = np.linspace(0.0, 50.0, 20001)
    s = t.sample(x, np.full_like(x, 3.0))
    assert np.max(np.abs(s.slope_y)) > 0.05  # cross slope inside gullies
    assert np.max(np.abs(s.slope_x)) > 0.2  # steep gully walls along the row


def test_bad_bounds_are_refused():
    with pytest.raises(ValueError, match="bounds"):
        Terrain(TerrainConfig(), (0.0, 0.0, -1.0, 5.0), 0)
    with pytest.raises(ValueError, match="row_direction"):
        Terrain(TerrainConfig(), BOUNDS, 0, row_direction=(0.0, 0.0))
