"""optnav.geometry: the one angle wrap, the polyline projection and the path type."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.geometry import Path, Polyline, wrap_angle

# ----------------------------------------------------------------------------- wrap_angle


def test_wrap_angle_edges_land_in_the_half_open_interval():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi  # (−π, π]: −π is the same angle as +π
    assert wrap_angle(3.0 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-3.0 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(2.0 * math.pi) == 0.0
    assert wrap_angle(math.pi + 0.25) == pytest.approx(-math.pi + 0.25)
    assert wrap_angle(-math.pi - 0.25) == pytest.approx(math.pi - 0.25)


def test_wrap_angle_float_in_float_out_array_in_array_out():
    assert type(wrap_angle(7.0)) is float
    assert type(wrap_angle(np.float64(7.0))) is float
    a = np.array([[-7.0, -math.pi, 0.0], [math.pi, 4.0, 100.0]])
    w = wrap_angle(a)
    assert isinstance(w, np.ndarray) and w.shape == a.shape
    np.testing.assert_array_equal(w, [[wrap_angle(float(v)) for v in row] for row in a])


def test_wrap_angle_is_exact_inside_and_keeps_the_angle():
    rng = np.random.default_rng(0)
    inside = rng.uniform(-math.pi, math.pi, 10_000)
    np.testing.assert_array_equal(wrap_angle(inside), inside)  # bit for bit: no round-off added
    a = rng.uniform(-50.0, 50.0, 10_000)
    w = wrap_angle(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    # the same as the IEEE remainder (to its sign at ±π)
    assert all(abs(wrap_angle(float(x))) == abs(math.remainder(float(x), 2.0 * math.pi)) for x in a)


# ----------------------------------------------------------------------------- project


def _line(x0: float, x1: float, y: float = 0.0, step: float = 0.03) -> np.ndarray:
    x = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([x, np.full_like(x, y)])


def test_foot_point_on_a_segment_with_signed_lateral_left_positive():
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0]]))
    pr = line.project([3.0, 2.0])
    np.testing.assert_allclose(pr.point, [3.0, 0.0], atol=1e-12)
    assert pr.s == pytest.approx(3.0)
    assert pr.lateral == pytest.approx(2.0)  # left of an eastward line
    assert pr.heading == pytest.approx(0.0)
    assert line.project([3.0, -0.5]).lateral == pytest.approx(-0.5)
    assert line.project([-2.0, 1.0]).s == 0.0  # before the start: the first point


def test_arc_length_and_heading_on_a_corner():
    line = Polyline(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]))
    np.testing.assert_allclose(line.s, [0.0, 4.0, 7.0])
    assert line.length == 7.0
    pr = line.project([5.0, 2.0])  # right of the northward leg
    np.testing.assert_allclose(pr.point, [4.0, 2.0])
    assert pr.s == pytest.approx(6.0)
    assert pr.heading == pytest.approx(math.pi / 2)
    assert pr.lateral == pytest.approx(-1.0)
    assert pr.index == 2  # the sample nearest the point: (4, 3)


def _u_turn(step: float = 0.03) -> np.ndarray:
    out = _line(0.0, 10.0, step=step)
    th = np.linspace(-math.pi / 2, math.pi / 2, 60)[1:-1]
    arc = np.column_stack([10.0 + 0.5 * np.cos(th), 0.5 + 0.5 * np.sin(th)])
    back = _line(0.0, 10.0, y=1.0, step=step)[::-1]
    return np.vstack([out, arc, back])


def test_hint_window_does_not_jump_to_the_parallel_branch():
    line = Polyline(_u_turn())
    q = np.array([2.0, 0.6])  # drifted 60 cm off the outbound leg, 40 cm from the return leg
    assert line.project(q).s > 12.0  # the whole polyline: the return leg is closer
    hint = line.project([1.95, 0.0]).index
    pr = line.project(q, hint=hint)
    assert pr.s == pytest.approx(2.0, abs=1e-9)
    assert pr.lateral == pytest.approx(0.6, abs=1e-9)
    # a window ahead only never goes back, however close the path behind is
    ahead = line.project([1.0, 0.0], hint=hint, window=(0.0, 1.0))
    assert ahead.index >= hint


def test_many_points_at_once_equal_one_at_a_time():
    path = Path(_u_turn(), yaw=np.zeros(len(_u_turn())), curvature=np.zeros(len(_u_turn())))
    line = Polyline(_u_turn())
    rng = np.random.default_rng(1)
    q = rng.uniform([-1.0, -1.0], [11.0, 2.0], (200, 2))
    for obj in (line, path):
        many = obj.project(q)
        for k in range(0, len(q), 17):
            one = obj.project(q[k])
            assert (one.index, one.s, one.lateral, one.heading) == (many.index[k], many.s[k], many.lateral[k], many.heading[k])
            np.testing.assert_array_equal(one.point, many.point[k])
        np.testing.assert_allclose(np.hypot(*(q - many.point).T), obj.distance(q), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=30),
    line=st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=2, max_size=40),
)
def test_many_point_distance_and_foot_equal_brute_force(pts, line):
    q = np.array(pts, float)
    p = np.array(line, float)
    a, b = p[:-1][None], p[1:][None]
    ab = b - a
    den = np.where((ab**2).sum(-1) > 0, (ab**2).sum(-1), 1.0)
    t = np.clip(((q[:, None] - a) * ab).sum(-1) / den, 0, 1)
    brute = np.hypot(*(q[:, None] - (a + t[..., None] * ab)).transpose(2, 0, 1)).min(axis=1)
    poly = Polyline(p)
    np.testing.assert_allclose(poly.distance(q, k=2), brute, atol=1e-9)  # small k: the exactness fallback
    pr = poly.project(q)
    np.testing.assert_allclose(np.hypot(*(q - pr.point).T), brute, atol=1e-9)
    assert np.all((pr.s >= -1e-12) & (pr.s <= poly.length + 1e-9))


def test_polyline_input_is_validated():
    with pytest.raises(ValueError, match="N >= 1"):
        Polyline(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="NaN"):
        Polyline(np.array([[0.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(ValueError, match="one point"):
        Polyline(np.zeros((1, 2))).project([1.0, 1.0])
    with pytest.raises(ValueError, match="hint"):
        Polyline(_line(0.0, 1.0)).project(np.zeros((3, 2)), hint=0)
    assert Polyline(np.zeros((1, 2))).distance([[3.0, 4.0]])[0] == 5.0


# ----------------------------------------------------------------------------- path


def test_path_heading_is_interpolated_without_wrap_jumps_and_used_for_lateral():
    xy = np.array([[0.0, 0.0], [-1.0, 0.0]])
    yaw = np.array([math.pi - 0.1, -math.pi + 0.1])  # both pointing west, across the ±π cut
    path = Path(xy, yaw=yaw, curvature=np.zeros(2))
    assert abs(path.heading_at(0.5)) == pytest.approx(math.pi)
    pr = path.project([-0.5, -0.2])  # south of a westward path is its left
    assert pr.lateral == pytest.approx(0.2, abs=1e-12)
    assert path.heading_error(math.pi - 0.05, 0.5) == pytest.approx(-0.05, abs=1e-12)


def test_path_values_along_arc_length_are_clamped():
    s = np.arange(0.0, 5.0 + 1e-9, 0.5)
    xy = np.column_stack([s, 2.0 * s])
    path = Path(xy, s=np.sqrt(5.0) * s, yaw=np.full(len(s), math.atan2(2, 1)), curvature=np.linspace(0, 1, len(s)))
    np.testing.assert_allclose(path.point_at(np.sqrt(5.0) * 1.25), [1.25, 2.5])
    np.testing.assert_allclose(path.point_at([-3.0, 1e3]), [xy[0], xy[-1]])
    assert path.curvature_at(path.length / 2) == pytest.approx(0.5)
    np.testing.assert_allclose(path.lookahead_point(0.0, 1e3), xy[-1])
    with pytest.raises(ValueError, match="curvature has 3 samples"):
        Path(xy, yaw=np.zeros(len(s)), curvature=np.zeros(3))


def test_nearest_and_advance_track_progress_without_jumping_to_a_parallel_branch():
    # a hairpin: out along y = 0, back along y = 1; a point near the start of the way back
    s = np.linspace(0.0, 10.0, 101)
    out = np.c_[s, np.zeros_like(s)]
    back = np.c_[s[::-1], np.ones_like(s)]
    line = Polyline(np.vstack([out, back]))
    p = (2.0, 0.45)  # nearer the outward branch at x = 2 than the return branch
    i = line.nearest(p, hint=15, window=(1.0, 3.0))
    assert i == 20  # the outward sample at x = 2.0, not the returning one
    assert line.advance(2.0, 0.45, 0) == 20  # walks forward to the same sample
    assert line.advance(2.0, 0.45, 25) == 25  # never goes back
    j = line.nearest((7.0, 0.9), hint=128, window=(1.0, 3.0))  # sample 128 is x = 7.3 on the way back
    assert line.xy[j, 1] == 1.0 and abs(line.xy[j, 0] - 7.0) < 1e-9  # the return branch when tracking it


def test_scalar_path_queries_equal_the_array_branch_bit_for_bit():
    """The control loop's one-arc-length fast path of :meth:`Path.along` (and point_at /
    heading_at / curvature_at on it) gives exactly the array branch's values, clamped ends
    and NaN included; a wrong clamp or segment index would show here."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 20.0, 401)
    xy = np.c_[t, np.sin(t)]
    yaw = np.unwrap(np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0])))
    p = Path(xy=xy, yaw=yaw, curvature=rng.normal(size=len(t)))
    ss = np.r_[rng.uniform(-3.0, p.s[-1] + 3.0, 2000), p.s[::37], p.s[-1], -0.0, np.nan]
    for s in ss:
        for one in (float(s), np.float64(s), np.array(s)):
            assert np.array_equal(p.point_at(one), p.point_at(np.array([s]))[0], equal_nan=True)
            assert np.array_equal(p.heading_at(one), p.heading_at(np.array([s]))[0], equal_nan=True)
            assert np.array_equal(p.curvature_at(one), p.curvature_at(np.array([s]))[0], equal_nan=True)
    assert p.point_at(2.5).shape == (2,) and p.point_at([2.5]).shape == (1, 2)


def test_nearest_equals_the_windowed_argmin():
    """:meth:`Polyline.nearest` (bisect on the arc lengths) = the argmin over the samples
    within (behind, ahead) metres of the hint's arc length."""
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 50.0, 1001)
    line = Polyline(xy=np.c_[t, 2.0 * np.sin(t / 3.0)])
    for _ in range(2000):
        q = np.array([rng.uniform(-2.0, 52.0), rng.normal() * 3.0])
        hint, window = int(rng.integers(0, len(t))), (rng.uniform(0.0, 5.0), rng.uniform(0.0, 10.0))
        s_hint = line.s[hint]
        inside = np.flatnonzero((line.s >= s_hint - window[0]) & (line.s <= s_hint + window[1]))
        if len(inside) == 0:
            continue
        best = inside[np.argmin(np.sum((line.xy[inside] - q) ** 2, axis=1))]
        assert line.nearest(q, hint, window) == best
