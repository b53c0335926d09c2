"""The centre lane the robot drives, in a perspective image: one definition for labels and predictions.

The lane is the mid-line of the two path boundaries (col = p(row) polynomials, pixels) over the
lower half of the image — the rows nearest the robot, where the boundaries are seen best and
the lane is nearly straight:

- heading [deg]: the angle from the image vertical of the least-squares straight line
  col = a + b·row through the mid-line sampled every row there; + = the lane leans right going
  up (atan(−b)). A straight fit over many rows averages out the wiggle of the boundary fits,
  which a slope taken at a single row (the old measure) does not.
- offset [fraction of the image width]: the mid-line's column at the bottom row minus the
  image centre, over the width; + = the lane lies right of the centre.

Only rows where both boundaries were observed count (``row_top``: the first such row; the
boundaries are extended below their last observed row to the bottom, as the labels are).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class Lane(NamedTuple):
    heading_deg: float
    offset_frac: float


def lane_from_boundaries(left, right, height: int, width: int, row_top: float = 0.0) -> Lane:
    """:class:`Lane` of the mid-line between boundary polynomials ``left`` and ``right``
    (coefficients of col(row), highest power first) in a ``height`` × ``width`` image."""
    bottom = height - 1
    top = min(max(height / 2.0, float(row_top)), bottom - 2.0)  # at least 3 rows for the line
    rows = np.arange(math.ceil(top), bottom + 1, dtype=float)
    mid = 0.5 * (np.polyval(left, rows) + np.polyval(right, rows))
    slope = np.polyfit(rows, mid, 1)[0]
    off = (0.5 * (np.polyval(left, bottom) + np.polyval(right, bottom)) - (width - 1) / 2.0) / width
    return Lane(math.degrees(math.atan(-slope)), float(off))


def lane_resized(lane: Lane, from_size: tuple[int, int], to_size: tuple[int, int]) -> Lane:
    """The same lane in the image resized from ``from_size`` to ``to_size`` = (width, height) [px]:
    the heading's tangent (columns per row) scales by the change of aspect, the offset (a fraction
    of the width, about the pixel-centre bottom centre) is kept. A prediction at the network's
    input and a label at the image's own size are compared in one geometry this way."""
    k = (to_size[0] * from_size[1]) / (from_size[0] * to_size[1])
    if k == 1.0:
        return lane
    return Lane(math.degrees(math.atan(k * math.tan(math.radians(lane.heading_deg)))), lane.offset_frac)


def lane_line(lane: Lane, height: int, width: int) -> np.ndarray:
    """(2, 2) image pixels (u, v) of ``lane`` drawn over the rows it is measured on: from its
    bottom-row point up to mid-height at its heading (+ leans right going up)."""
    bottom, top = height - 1.0, height / 2.0
    u0 = (width - 1) / 2.0 + lane.offset_frac * width
    return np.array([[u0, bottom], [u0 + np.tan(np.radians(lane.heading_deg)) * (bottom - top), top]])


def lane_from_mask(mask: np.ndarray) -> Lane | None:
    """:class:`Lane` of a boolean perspective path mask (boundaries by Canny + 2nd-order fits,
    :func:`optnav.perception.runtime.boundaries.fit_boundaries`), or None when it holds no path."""
    from optnav.perception.runtime.boundaries import fit_boundaries

    b = fit_boundaries(mask)
    if not b.ok:
        return None
    H, W = mask.shape
    return lane_from_boundaries(b.left, b.right, H, W, b.row_range[0])
