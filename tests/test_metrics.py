"""The paper's trajectory metric on synthetic paths with known answers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.geometry import Polyline
from optnav.metrics import (
    lateral_errors,
    path_length,
    resample_path,
    trajectory_metrics,
)


def _line(x0, x1, y=0.0, step=0.03):
    x = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([x, np.full_like(x, y)])


def test_known_offset_measured_as_that_offset():
    desired = _line(0.0, 20.0)
    driven = _line(-1.0, 21.0, y=0.1, step=0.04)  # logged at 20 Hz, 0.8 m/s
    m = trajectory_metrics(desired, driven)
    assert m["lateral_error_mean_cm"] == pytest.approx(10.0, abs=0.01)  # 0.1 mm
    assert m["lateral_error_max_cm"] == pytest.approx(10.0, abs=0.01)
    assert m["route_coverage"] == 1.0 and m["route_covered"] is True
    assert "route_completed" not in m  # completion needs the stop reason: the episode's (optnav.experiments.completion)


def test_identical_paths_give_zero():
    desired = _line(0.0, 10.0)
    m = trajectory_metrics(desired, desired.copy())
    assert m["lateral_error_mean_cm"] == pytest.approx(0.0, abs=1e-9)
    assert m["lateral_error_max_cm"] == pytest.approx(0.0, abs=1e-9)


def test_distance_is_to_segments_not_vertices():
    # driven path with sparse vertices 1 m apart, 0.05 m to the side: vertex distance
    # would be up to ~0.5 m, segment distance is exactly 0.05 m everywhere.
    desired = _line(0.0, 10.0)
    driven = np.column_stack([np.arange(-1.0, 12.0, 1.0), np.full(13, -0.05)])
    d = lateral_errors(desired, driven).error
    np.testing.assert_allclose(d, 0.05, atol=1e-12)


def test_sampling_every_5cm():
    samples, s, _ = resample_path(_line(0.0, 2.0, step=0.3))
    assert np.allclose(np.diff(s)[:-1], 0.05)
    assert s[-1] == pytest.approx(path_length(_line(0.0, 2.0, step=0.3)))


def test_rows_and_turns_split_on_labelled_route():
    # row along y=0 for 10 m, quarter-circle turn of radius 1, second row along x=11 up
    row1 = _line(0.0, 10.0)
    th = np.linspace(-np.pi / 2, 0.0, 60)  # starts at (10, 0), ends at (11, 1)
    turn = np.column_stack([10.0 + np.cos(th), 1.0 + np.sin(th)])
    yy = np.arange(1.03, 11.0, 0.03)
    row2 = np.column_stack([np.full_like(yy, 11.0), yy])
    desired = np.vstack([row1, turn, row2])
    is_turn = np.r_[np.zeros(len(row1), bool), np.ones(len(turn), bool), np.zeros(len(row2), bool)]
    # driven: rows exactly on the line (0 error), the turn cut short: chord from (10,0) to (11,1)
    driven = np.vstack([row1, [[10.0, 0.0], [11.0, 1.0]], row2])
    m = trajectory_metrics(desired, driven, is_turn=is_turn)
    assert m["lateral_error_rows_mean_cm"] == pytest.approx(0.0, abs=1e-6)
    # arc midpoint is 1 - 1/sqrt(2) = 0.2929 m from the chord
    assert m["lateral_error_turns_max_cm"] == pytest.approx(100 * (1 - 1 / np.sqrt(2)), abs=0.05)
    assert 5.0 < m["lateral_error_turns_mean_cm"] < 29.3
    n_rows = (~lateral_errors(desired, driven, is_turn).is_turn).sum()
    frac_rows = n_rows / m["samples"]
    assert m["lateral_error_mean_cm"] == pytest.approx((1 - frac_rows) * m["lateral_error_turns_mean_cm"], rel=1e-9)


def test_no_turns_reports_none():
    m = trajectory_metrics(_line(0, 5), _line(0, 5))
    assert m["lateral_error_turns_mean_cm"] is None


def test_coverage_and_completion_for_unfinished_run():
    desired = _line(0.0, 10.0)
    driven = _line(0.0, 6.0)
    m = trajectory_metrics(desired, driven)
    assert m["route_coverage"] == pytest.approx(0.64, abs=0.02)  # 6 m + 0.4 m tolerance of 10 m
    assert m["route_end_reached"] is False and m["route_covered"] is False
    assert m["distance_m"] == pytest.approx(6.0, abs=0.03)


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        Polyline(np.zeros((0, 2))).distance(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        resample_path(np.zeros((4, 3)))


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=30),
    line=st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=40),
)
def test_polyline_distance_matches_brute_force(pts, line):
    q = np.array(pts, float)
    p = np.array(line, float)
    d = Polyline(p).distance(q, k=2)  # small k exercises the exactness fallback
    if len(p) == 1:
        ref = np.hypot(*(q - p[0]).T)
    else:
        a, b = p[:-1][None], p[1:][None]
        ab = b - a
        den = np.where((ab**2).sum(-1) > 0, (ab**2).sum(-1), 1.0)
        t = np.clip(((q[:, None] - a) * ab).sum(-1) / den, 0, 1)
        proj = a + t[..., None] * ab
        ref = np.hypot(*(q[:, None] - proj).transpose(2, 0, 1)).min(axis=1)
    np.testing.assert_allclose(d, ref, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(offset=st.floats(0.0, 0.3), heading=st.floats(-np.pi, np.pi))
def test_offset_line_any_heading(offset, heading):
    c, s = np.cos(heading), np.sin(heading)
    t = np.arange(0.0, 10.0, 0.03)
    desired = np.column_stack([t * c, t * s])
    tt = np.arange(-0.5, 10.5, 0.04)
    driven = np.column_stack([tt * c - offset * s, tt * s + offset * c])
    m = trajectory_metrics(desired, driven)
    assert m["lateral_error_mean_cm"] == pytest.approx(100 * offset, abs=0.01)


def test_offset_on_a_circle():
    th = np.linspace(0.0, 1.5 * np.pi, 400)
    desired = 2.0 * np.column_stack([np.cos(th), np.sin(th)])
    thd = np.arange(-0.1, 1.5 * np.pi + 0.1, 0.04 / 2.1)  # driven logged every 4 cm
    driven = 2.1 * np.column_stack([np.cos(thd), np.sin(thd)])
    m = trajectory_metrics(desired, driven)
    assert m["lateral_error_mean_cm"] == pytest.approx(10.0, abs=0.02)
    assert m["lateral_error_max_cm"] == pytest.approx(10.0, abs=0.02)
