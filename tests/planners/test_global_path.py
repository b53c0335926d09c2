"""GlobalPath: lat/lon → UTM → local frame → cubic spline every 3 cm, and its queries."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.config import ConfigError
from optnav.geo import GeoReference, utm_crs_for
from optnav.messages import FIX_FLOAT, FIX_RTK, GPSFix
from optnav.planners import GlobalPath, GlobalPathConfig
from optnav.io import write_waypoints_csv
from field_geo import GEO, latlon_of

EXACT = GlobalPathConfig(smoothing=0.0)


def sine_xy(n=400, step=0.08):
    x = np.arange(n) * step
    return np.column_stack([x, 0.5 * np.sin(x / 5.0)])


def circle_xy(r=5.0, step=0.08):
    a = np.arange(0.0, 1.5 * math.pi, step / r)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def test_resampled_every_3cm_and_on_the_curve():
    xy = sine_xy()
    p = GlobalPath.from_latlon(latlon_of(xy), GEO, EXACT)
    ds = np.diff(p.s)
    assert np.allclose(ds[:-1], 0.03, atol=1e-9)
    assert np.allclose(np.hypot(*np.diff(p.xy, axis=0).T)[:-1], 0.03, rtol=1e-3)
    y_true = 0.5 * np.sin(p.xy[:, 0] / 5.0)
    assert np.max(np.abs(p.xy[:, 1] - y_true)) < 1e-3
    assert p.length == pytest.approx(np.sum(np.hypot(*np.diff(xy, axis=0).T)), rel=1e-3)


def test_curvature_and_heading_of_a_circle():
    p = GlobalPath.from_latlon(latlon_of(circle_xy(5.0)), GEO, EXACT)
    inner = slice(50, -50)
    assert np.allclose(p.curvature[inner], 0.2, rtol=0.01)
    a = np.arctan2(p.xy[inner, 1], p.xy[inner, 0])
    assert np.allclose(np.remainder(p.yaw[inner] - (a + math.pi / 2) + math.pi, 2 * math.pi) - math.pi, 0.0, atol=2e-3)


def test_meridian_convergence_does_not_rotate_the_field():
    # a row running due east in the field frame must stay due east, although UTM grid north
    # is 1.32° off true north at Tifton (a bare UTM offset would tilt it by 0.7 m over 30 m)
    xy = np.column_stack([np.arange(0, 30, 0.1), np.full(300, 2.0)])
    p = GlobalPath.from_latlon(latlon_of(xy), GEO, EXACT)
    assert np.max(np.abs(p.xy[:, 1] - 2.0)) < 1e-3
    assert np.max(np.abs(p.yaw)) < 1e-4
    assert p.utm_crs.to_epsg() == 32617


def test_field_across_a_utm_zone_boundary_is_one_continuous_frame():
    geo = GeoReference(31.47, -84.0)  # the 16/17 zone boundary
    xy = np.column_stack([np.arange(-40, 40, 0.1), np.zeros(800)])
    ll = latlon_of(xy, geo)
    assert (ll[:, 1] < -84.0).any() and (ll[:, 1] > -84.0).any()
    p = GlobalPath.from_latlon(ll, geo, EXACT)
    assert p.length == pytest.approx(79.9, abs=2e-3)
    assert np.max(np.abs(p.xy[:, 1])) < 1e-3
    assert np.allclose(np.diff(p.s)[:-1], 0.03)


def test_utm_zone_choice():
    assert utm_crs_for(31.47, -83.53).to_epsg() == 32617
    assert utm_crs_for(-33.9, 151.2).to_epsg() == 32756  # southern hemisphere
    assert utm_crs_for(52.5, 13.4).to_epsg() == 32633


def test_duplicate_and_stationary_fixes_are_dropped():
    xy = sine_xy(200)
    jitter = np.random.default_rng(0).normal(0, 0.005, (30, 2))
    stationary = np.vstack([xy[:1] + jitter, xy, np.repeat(xy[-1:], 20, axis=0)])
    p_clean = GlobalPath.from_latlon(latlon_of(xy), GEO, EXACT)
    p = GlobalPath.from_latlon(latlon_of(stationary), GEO, EXACT)
    assert len(p.fixes_xy) <= len(xy) + 1
    assert p.length == pytest.approx(p_clean.length, abs=0.05)


def test_float_fixes_are_dropped_in_rows_and_kept_across_turns():
    xy = np.column_stack([np.arange(0, 20, 0.08), np.zeros(250)])
    q = np.full(len(xy), FIX_RTK)
    q[100:140] = FIX_FLOAT  # a 3.2 m float stretch in a straight row
    noisy = xy.copy()
    noisy[100:140, 1] += 0.3  # float offset
    p = GlobalPath.from_latlon(latlon_of(noisy), GEO, GlobalPathConfig(), quality=q)
    assert np.max(np.abs(p.xy[:, 1])) < 0.01  # bridged from the RTK fixes either side
    # across a U-turn the spline cannot guess: the float fixes are kept there
    a = np.linspace(-math.pi / 2, math.pi / 2, 40)
    turn = np.column_stack([10 + np.cos(a), np.sin(a)])
    u = np.vstack([np.column_stack([np.arange(0, 10, 0.08), np.full(125, -1.0)]), turn, np.column_stack([np.arange(10, 0, -0.08), np.full(125, 1.0)])])
    qu = np.full(len(u), FIX_RTK)
    qu[125:165] = FIX_FLOAT
    pu = GlobalPath.from_latlon(latlon_of(u), GEO, GlobalPathConfig(), quality=qu)
    bridged = GlobalPath.from_latlon(latlon_of(u), GEO, GlobalPathConfig(max_bridge_error=100.0), quality=qu)
    assert bridged.xy[:, 0].max() < 10.5  # a spline across the hole cuts the turn by > 0.5 m
    assert pu.xy[:, 0].max() > 10.8  # the kept (down-weighted) float fixes go round the apex


def test_csv_and_gpx_readers(tmp_path):
    xy = sine_xy(100)
    ll = latlon_of(xy)
    fixes = [GPSFix(0.1 * i, float(a), float(b), FIX_RTK, 0.015) for i, (a, b) in enumerate(ll)]
    csv_path = write_waypoints_csv(tmp_path / "w.csv", fixes)
    p1 = GlobalPath.from_waypoints_csv(csv_path, GEO, EXACT)
    gpx = tmp_path / "w.gpx"
    pts = "".join(f'<trkpt lat="{a:.10f}" lon="{b:.10f}"><ele>0</ele></trkpt>' for a, b in ll)
    gpx.write_text(f'<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>{pts}</trkseg></trk></gpx>')
    p2 = GlobalPath.from_gpx(gpx, GEO, EXACT)
    p3 = GlobalPath.from_waypoints(fixes, GEO, EXACT)
    for p in (p2, p3):
        assert len(p) == len(p1)
        assert np.max(np.abs(p.xy - p1.xy)) < 1e-4


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda ll: np.vstack([ll, [[np.nan, -83.5]]]), "NaN"),
        (lambda ll: ll[:3], "need at least 4"),
        (lambda ll: np.vstack([ll, [[95.0, -83.5]]]), "latitude 95.0 is outside"),
        (lambda ll: np.vstack([ll, [[31.0, -200.0]]]), "longitude -200.0 is outside"),
        (lambda ll: np.vstack([ll, [[85.0, -83.5]]]), "UTM range"),
        (lambda ll: np.repeat(ll[:1], 10, axis=0), "identical"),
    ],
)
def test_bad_waypoints_are_refused_with_one_line(make, needle):
    ll = latlon_of(sine_xy(50))
    with pytest.raises(ConfigError) as exc:
        GlobalPath.from_latlon(make(ll), GEO)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_bad_files_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        GlobalPath.from_waypoints_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("time,lat,lon,fix_quality\n0,31.4,abc,4\n")
    with pytest.raises(ConfigError, match="not a finite number"):
        GlobalPath.from_waypoints_csv(bad)
    nanf = tmp_path / "nan.csv"
    nanf.write_text("time,lat,lon,fix_quality\n0,31.4,-83.5,4\n0.1,nan,-83.5,4\n")
    with pytest.raises(ConfigError):
        GlobalPath.from_waypoints_csv(nanf)
    gpx = tmp_path / "bad.gpx"
    gpx.write_text("<gpx><trk><trkpt lat='1'")
    with pytest.raises(ConfigError, match="not valid XML"):
        GlobalPath.from_gpx(gpx)
    empty = tmp_path / "empty.gpx"
    empty.write_text("<gpx></gpx>")
    with pytest.raises(ConfigError, match="no trkpt"):
        GlobalPath.from_gpx(empty)


def test_signed_lateral_error_heading_error_and_lookahead():
    xy = np.column_stack([np.arange(0, 20, 0.1), np.zeros(200)])
    p = GlobalPath.from_xy(xy, EXACT)
    pr = p.project([5.0, 0.4])
    assert pr.lateral == pytest.approx(0.4, abs=1e-6)  # left of an eastward path is +
    assert p.project([5.0, -0.3]).lateral == pytest.approx(-0.3, abs=1e-6)
    assert pr.s == pytest.approx(5.0, abs=1e-6)
    assert p.heading_error(0.1, pr.s) == pytest.approx(0.1, abs=1e-6)
    assert np.allclose(p.lookahead_point(pr.s, 1.2), [6.2, 0.0], atol=1e-6)
    assert np.allclose(p.lookahead_point(pr.s, 100.0), p.xy[-1])


def test_windowed_nearest_does_not_jump_to_the_parallel_row():
    leg1 = np.column_stack([np.arange(0, 10, 0.08), np.zeros(125)])
    a = np.linspace(-math.pi / 2, math.pi / 2, 30)[1:-1]
    turn = np.column_stack([10 + 0.485 * np.cos(a), 0.485 + 0.485 * np.sin(a)])
    leg2 = np.column_stack([np.arange(10, 0, -0.08), np.full(125, 0.97)])
    p = GlobalPath.from_xy(np.vstack([leg1, turn, leg2]), EXACT)
    q = np.array([5.0, 0.55])  # drifted 55 cm towards the return leg while on leg 1
    hint = p.project([4.9, 0.0]).index
    assert p.project(q).s > 10.0  # global search: matched to the return leg
    pr = p.project(q, hint=hint)
    assert pr.s == pytest.approx(5.0, abs=0.01)
    assert pr.lateral == pytest.approx(0.55, abs=1e-3)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.5, 19.5), y=st.floats(-1.0, 1.0), heading=st.floats(-math.pi, math.pi))
def test_lateral_error_on_a_rotated_line_is_the_offset(x, y, heading):
    c, s = math.cos(heading), math.sin(heading)
    base = np.column_stack([np.arange(0, 20, 0.1), np.zeros(200)])
    rot = base @ np.array([[c, s], [-s, c]])
    p = GlobalPath.from_xy(rot, EXACT)
    q = np.array([x * c - y * s, x * s + y * c])
    pr = p.project(q)
    assert pr.lateral == pytest.approx(y, abs=1e-6)
    assert pr.s == pytest.approx(x, abs=1e-6)
    assert p.distance(q[None])[0] == pytest.approx(abs(y), abs=1e-6)
