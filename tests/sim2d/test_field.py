"""Field generator: layout, spacing, georeference, plants, gaps, weeds, curved rows, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod
from scipy.spatial import cKDTree

from optnav.config import ConfigError
from optnav.sim2d.field import generate_field
from optnav.sim2d.config import TIFTON_LAT, TIFTON_LON, FieldConfig


def small(**kw) -> FieldConfig:
    base = dict(n_plots=3, rows_per_plot=4, row_length=12.0)
    base.update(kw)
    return FieldConfig(**base)


def test_counts_and_row_spacing():
    cfg = small(plot_gap=0.3, plant_position_sigma=0.0, gap_probability=0.0)
    f = generate_field(cfg, 0)
    assert f.n_rows == 12 and f.n_paths == 11
    assert f.row_lines.shape[0] == 12 and f.row_lines.shape[2] == 2
    gaps = np.diff(f.row_lines[:, 0, 1])  # heading 0: rows stacked along y
    expect = np.full(11, cfg.row_spacing)
    expect[[3, 7]] += 0.3  # between plots
    np.testing.assert_allclose(gaps, expect, atol=1e-12)
    # rows are row_length long, straight along +x
    np.testing.assert_allclose(f.row_lines[:, -1, 0] - f.row_lines[:, 0, 0], cfg.row_length, atol=1e-12)
    np.testing.assert_allclose(f.row_lines[:, :, 1], f.row_lines[:, :1, 1].repeat(f.row_lines.shape[1], 1), atol=1e-12)
    # plants: every plant_spacing from half a spacing, all present
    per_row = np.bincount(f.plant_row, minlength=12)
    n_expect = int(math.floor((cfg.row_length - 0.5 * cfg.plant_spacing) / cfg.plant_spacing + 1e-9)) + 1
    assert (per_row == n_expect).all()
    r0 = f.plants[f.plant_row == 0]
    np.testing.assert_allclose(np.diff(r0[:, 0]), cfg.plant_spacing, atol=1e-9)
    # path centreline halfway between its rows
    np.testing.assert_allclose(f.path_centerline(3)[:, 1], 0.5 * (f.row_lines[3, :, 1] + f.row_lines[4, :, 1]), atol=1e-12)
    assert f.path_width(3) == pytest.approx(cfg.row_spacing + 0.3)


def test_default_paper_field_size():
    f = generate_field(FieldConfig(), 0)
    assert f.n_rows == 192 and f.n_paths == 191
    # ≈ 300 seeds per 30 m row, 2 % missing
    assert 0.97 * 192 * 300 < f.plants.shape[0] < 0.99 * 192 * 300
    assert f.plants.shape == (f.plant_row.size, 2) == (f.plant_s.size, 2)


def test_georeference_origin_and_100m_east():
    f = generate_field(small(), 0)
    x, y = f.geo.to_local(TIFTON_LAT, TIFTON_LON)
    assert abs(x) < 1e-9 and abs(y) < 1e-9
    np.testing.assert_allclose(f.row_start(0), [0.0, 0.0], atol=1e-12)
    lat, lon = f.latlon_of(np.array([100.0, 0.0]))
    lon_g, lat_g, _ = Geod(ellps="WGS84").fwd(TIFTON_LON, TIFTON_LAT, 90.0, 100.0)
    assert abs(lon - lon_g) < 1e-7 and abs(lat - lat_g) < 1e-7
    assert lon - TIFTON_LON == pytest.approx(100.0 / (111320.0 * math.cos(math.radians(TIFTON_LAT))), rel=5e-3)
    ll = f.latlon_of(f.plants[:5])
    assert ll.shape == (5, 2)


def test_rotated_field_frames_roundtrip():
    f = generate_field(small(row_heading_deg=35.0, plant_position_sigma=0.0), 1)
    h = math.radians(35.0)
    np.testing.assert_allclose(f.row_direction, [math.cos(h), math.sin(h)])
    d = f.row_end(5) - f.row_start(5)
    np.testing.assert_allclose(d / np.linalg.norm(d), f.row_direction, atol=1e-12)
    pf = f.to_field_frame(f.row_lines)
    np.testing.assert_allclose(pf[:, :, 1], f.row_offsets[:, None] * np.ones(pf.shape[1]), atol=1e-9)
    np.testing.assert_allclose(pf[:, 0, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(f.to_world(pf), f.row_lines, atol=1e-12)


def test_plants_within_scatter_of_their_row():
    sig = 0.02
    f = generate_field(small(plant_position_sigma=sig, row_heading_deg=-20.0), 3)
    r, off = f.nearest_row(f.plants)
    assert (r == f.plant_row).all()
    assert np.abs(off).max() < 5.0 * sig
    assert np.std(off) == pytest.approx(sig, rel=0.1)
    # no scatter → exactly on the row lines
    f0 = generate_field(small(plant_position_sigma=0.0, row_heading_deg=-20.0), 3)
    _, off0 = f0.nearest_row(f0.plants)
    assert np.abs(off0).max() < 1e-9


def test_gap_probability_statistics():
    p = 0.2
    f = generate_field(FieldConfig(n_plots=10, row_length=30.0, gap_probability=p), 7)
    n_slots = f.n_rows * (int((30.0 - 0.05) / 0.1 + 1e-9) + 1)
    missing = 1.0 - f.plants.shape[0] / n_slots
    sd = math.sqrt(p * (1 - p) / n_slots)
    assert abs(missing - p) < 4 * sd


def test_gap_runs_remove_contiguous_stretches():
    cfg = FieldConfig(n_plots=10, row_length=30.0, gap_probability=0.0, gap_runs=6, gap_run_length=1.0, plant_position_sigma=0.0)
    f = generate_field(cfg, 11)
    slots = int((30.0 - 0.05) / 0.1 + 1e-9) + 1
    missing_total = f.n_rows * slots - f.plants.shape[0]
    assert 10 <= missing_total <= 6 * 10
    runs = 0
    for r in np.unique(f.plant_row):
        s = np.sort(f.plant_s[f.plant_row == r])
        k = np.round((s - 0.05) / 0.1).astype(int)
        full = np.setdiff1d(np.arange(slots), k)
        if full.size:
            breaks = np.flatnonzero(np.diff(full) > 1)
            lengths = np.diff(np.concatenate([[0], breaks + 1, [full.size]]))
            runs += lengths.size
            assert (lengths >= 10).all()  # a 1 m stretch removes ≥ 10 seeds at 0.1 m
    assert 1 <= runs <= 6
    # without runs nothing is missing
    g = generate_field(cfg.model_copy(update={"gap_runs": 0}), 11)
    assert g.plants.shape[0] == f.n_rows * slots


def test_weeds_in_paths_with_density():
    cfg = small(weed_density=4.0, plot_gap=0.2)
    f = generate_field(cfg, 5)
    i, off = f.nearest_path(f.weeds)
    half = np.array([f.path_width(k) for k in i]) / 2
    margin = cfg.plant_radius + 2 * cfg.plant_position_sigma
    assert (np.abs(off) <= half - margin + 1e-9).all()
    x = f.row_coords(f.weeds)[:, 0]
    assert x.min() >= 0 and x.max() <= cfg.row_length
    widths = np.diff(f.row_offsets) - 2 * margin
    expect = cfg.weed_density * widths.sum() * cfg.row_length
    assert abs(f.weeds.shape[0] - expect) < 4 * math.sqrt(expect)
    assert f.weed_radius.shape == (f.weeds.shape[0],) and (f.weed_radius > 0).all()
    assert generate_field(cfg.model_copy(update={"weed_density": 0.0}), 5).weeds.shape == (0, 2)


def test_same_seed_identical_field_other_seed_differs():
    cfg = small(gap_runs=3, curvature_amplitude=0.3)
    a, b, c = generate_field(cfg, 42), generate_field(cfg, 42), generate_field(cfg, 43)
    for name in ("plants", "plant_row", "weeds", "weed_radius", "row_lines"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.plants.shape != c.plants.shape or not np.array_equal(a.plants, c.plants)
    # changing the weed density leaves the plants where they are (independent streams)
    d = generate_field(cfg.model_copy(update={"weed_density": 3.0}), 42)
    np.testing.assert_array_equal(a.plants, d.plants)


def _dense_row(f, r, step=0.004):
    x = np.arange(0.0, f.row_length + step / 2, step)
    return f.curve_point(x, f.row_offsets[r])[0]


@pytest.mark.parametrize("heading", [0.0, 60.0])
def test_curved_rows_parallel_and_centrelines_equidistant(heading):
    cfg = small(curvature_amplitude=0.25, curvature_wavelength=15.0, row_heading_deg=heading, plot_gap=0.25)
    f = generate_field(cfg, 0)
    # the rows really bend
    pf = f.to_field_frame(f.row_lines[0])
    assert np.ptp(pf[:, 1]) > 0.4
    trees = [cKDTree(_dense_row(f, r)) for r in range(f.n_rows)]
    for i in (0, 3, 7, 10):
        c = f.path_centerline(i, spacing=0.2)[5:-5]  # away from the row ends
        d_lo, _ = trees[i].query(c)
        d_hi, _ = trees[i + 1].query(c)
        np.testing.assert_allclose(d_lo, d_hi, atol=2e-4)
        np.testing.assert_allclose(d_lo, f.path_width(i) / 2, atol=2e-4)
    # neighbouring rows keep the row spacing everywhere
    d, _ = trees[1].query(f.row_lines[0][2:-2])
    np.testing.assert_allclose(d, cfg.row_spacing, atol=2e-4)
    # resampled centreline spacing
    c = f.path_centerline(2, spacing=0.1)
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    np.testing.assert_allclose(seg[:-1], 0.1, atol=1e-4)


def test_curvature_too_strong_for_width_is_refused():
    with pytest.raises(ConfigError, match="field.curvature_amplitude"):
        generate_field(FieldConfig(curvature_amplitude=0.5, curvature_wavelength=40.0), 0)


def test_bounds_contain_rows_and_headlands():
    cfg = small(row_heading_deg=15.0, headland_width=4.0)
    f = generate_field(cfg, 0)
    xmin, ymin, xmax, ymax = f.bounds
    p = f.row_lines.reshape(-1, 2)
    assert (p[:, 0] >= xmin).all() and (p[:, 0] <= xmax).all() and (p[:, 1] >= ymin).all() and (p[:, 1] <= ymax).all()
    # 4 m beyond a row end is on the outline's edge, inside the bounds
    tip = f.row_end(0) + 4.0 * f.row_direction
    assert xmin - 1e-9 <= tip[0] <= xmax + 1e-9 and ymin - 1e-9 <= tip[1] <= ymax + 1e-9
    assert f.beyond_row_ends(tip[None])[0] == pytest.approx(4.0)
    assert f.beyond_row_ends(f.path_centerline(2)).max() <= 1e-9
