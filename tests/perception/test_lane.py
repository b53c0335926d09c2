"""Centre-lane measure (optnav.perception.runtime.lane): heading of the lower-half mid-line, bottom offset."""

import math

import cv2
import numpy as np
import pytest

from optnav.perception.network.datasets import crdld_lane, path_mask_from_row_lines
from optnav.perception.runtime.lane import lane_from_boundaries, lane_from_mask, lane_line


def _band(H, W, left, right):
    rows = np.arange(H)[:, None]
    cols = np.arange(W)[None, :]
    return (cols >= left(rows)) & (cols <= right(rows))


def test_straight_lane_heading_sign_and_offset():
    H = W = 128
    # mid-line col = 80 - 0.25 (row - 127): moves right going up → leans right, + heading
    left = lambda r: 50 - 0.25 * (r - 127)  # noqa: E731
    right = lambda r: 110 - 0.25 * (r - 127)  # noqa: E731
    lane = lane_from_mask(_band(H, W, left, right))
    assert lane is not None
    assert lane.heading_deg == pytest.approx(math.degrees(math.atan(0.25)), abs=0.5)
    assert lane.offset_frac == pytest.approx((80 - 63.5) / 128, abs=0.01)
    mirrored = lane_from_mask(_band(H, W, left, right)[:, ::-1])
    assert mirrored.heading_deg == pytest.approx(-lane.heading_deg, abs=0.5)
    assert mirrored.offset_frac == pytest.approx(-lane.offset_frac, abs=0.01)


def test_only_the_lower_half_counts():
    """A lane that is straight below mid-height and bends hard above it has the straight part's heading."""
    H, W = 128, 128
    left = np.array([0.0, -0.1, 40.0])  # col(row) = 40 - 0.1 row  (straight)
    right = np.array([0.0, -0.1, 100.0])
    bent_l = lambda r: np.where(r < 64, 40 - 0.1 * r + 0.02 * (64 - r) ** 2, 40 - 0.1 * r)  # noqa: E731
    straight = lane_from_boundaries(left, right, H, W)
    assert straight.heading_deg == pytest.approx(math.degrees(math.atan(0.1)), abs=1e-9)
    lane = lane_from_mask(_band(H, W, bent_l, lambda r: 100 - 0.1 * r))
    assert lane.heading_deg == pytest.approx(straight.heading_deg, abs=1.0)


def test_label_and_prediction_share_the_definition():
    """The lane of the derived label (fitted row lines) and of its own mask agree."""
    size = 256
    lab = np.zeros((size, size), np.uint8)
    for (x0, y0), (x1, y1) in [((40, 255), (150, 30)), ((220, 255), (170, 30))]:
        cv2.line(lab, (x0, y0), (x1, y1), 255, 7)
    mask, info = path_mask_from_row_lines(lab > 127)
    truth = crdld_lane(info, size, size)
    got = lane_from_mask(mask)
    assert truth.heading_deg > 5  # the lane leans right going up
    assert got.heading_deg == pytest.approx(truth.heading_deg, abs=0.5)
    assert got.offset_frac == pytest.approx(truth.offset_frac, abs=0.005)


def test_no_path_is_none():
    assert lane_from_mask(np.zeros((64, 64), bool)) is None


def test_segment_draws_the_lane_where_it_is_measured():
    """`perception segment`'s overlay line: from the lane's bottom-row point (offset) up to
    mid-height, leaning by its heading (+ right going up) — a slanted band's own mid-line."""
    H, W = 120, 160
    left = lambda r: 40 - 0.3 * (r - (H - 1))  # noqa: E731  mid-line col = 70 + 0.3 (H - 1 - row)
    right = lambda r: 100 - 0.3 * (r - (H - 1))  # noqa: E731
    lane = lane_from_mask(_band(H, W, left, right))
    (u0, v0), (u1, v1) = lane_line(lane, H, W)
    assert (v0, v1) == (H - 1, H / 2)
    assert u0 == pytest.approx(70, abs=1.0)  # the mid-line at the bottom row
    assert u1 == pytest.approx(70 + 0.3 * (H - 1 - H / 2), abs=1.5)  # and at mid-height: right of it


def test_a_lane_measured_at_the_network_input_reads_the_same_in_the_image():
    """A 256 x 144 band measured on its 64 x 64 resize and carried back (lane_resized) is the
    band's own lane: the heading's tangent scales with the aspect (0.5625 here), the offset is kept."""
    from optnav.perception.runtime.lane import lane_resized

    H, W = 144, 256
    left = lambda r: 70 - 0.8 * (r - (H - 1))  # noqa: E731  leans right going up, 38.7 deg in these pixels
    right = lambda r: 170 - 0.8 * (r - (H - 1))  # noqa: E731
    band = _band(H, W, left, right)
    own = lane_from_mask(band)
    small = lane_from_mask(cv2.resize(band.astype(np.uint8), (64, 64), interpolation=cv2.INTER_NEAREST) > 0)
    back = lane_resized(small, (64, 64), (W, H))
    assert own.heading_deg == pytest.approx(math.degrees(math.atan(0.8)), abs=0.5)
    assert small.heading_deg == pytest.approx(math.degrees(math.atan(0.8 * 64 / 256 * 144 / 64)), abs=1.0)  # 24.2 deg
    assert back.heading_deg == pytest.approx(own.heading_deg, abs=1.0)
    assert back.offset_frac == small.offset_frac == pytest.approx(own.offset_frac, abs=1.5 / 64)  # a pixel of the 64
    assert lane_resized(own, (W, H), (2 * W, 2 * H)) is own  # one aspect: unchanged
