"""Path boundaries from a binary path mask: Canny edges → left/right pixels → 2nd-order fits.

Works in any pixel domain (bird's-eye raster or perspective image): each boundary is a
polynomial col = p(row). Left/right split uses the sign of the mask's horizontal gradient at
each edge pixel (left boundary: 0 → 1 going right); edge pixels whose gradient is mostly
vertical (the path's near/far ends) are dropped. Failures are reported, not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Boundaries:
    ok: bool
    reason: str
    left: np.ndarray  # (3,) polynomial coefficients col(row), highest power first
    right: np.ndarray
    row_range: tuple[float, float]  # rows where both boundaries are observed
    n_left: int
    n_right: int

    def cols(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return horner2(self.left, rows), horner2(self.right, rows)


def horner2(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``np.polyval(c, x)`` of a parabola (highest power first), the same Horner steps without its
    checks: np.polyval's first step 0·x + c₀ is c₀ exactly (finite x), then (c₀x + c₁)x + c₂."""
    return (c[0] * x + c[1]) * x + c[2]


def polyfit2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``np.polyfit(x, y, 2)`` without its argument checks (three a frame on the 5 Hz path): the
    same column-scaled Vandermonde matrix and the same ``np.linalg.lstsq`` call, so the same
    coefficients bit for bit (``tests/perception/test_perception_compiled.py``); highest power first."""
    x = np.asarray(x, dtype=float)
    lhs = np.empty((x.shape[0], 3))
    lhs[:, 0] = x * x  # np.vander's multiply.accumulate
    lhs[:, 1] = x
    lhs[:, 2] = 1.0
    scale = np.sqrt((lhs * lhs).sum(axis=0))
    lhs /= scale
    c = np.linalg.lstsq(lhs, np.asarray(y, dtype=float) + 0.0, x.shape[0] * np.finfo(float).eps)[0]
    return c / scale


def _median32(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array without NaN: the mean of the middle pair (or the middle value)
    of the sorted values, as np.median computes it."""
    s = np.sort(a)
    n = s.shape[0]
    return s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2.0


def _fail(reason: str, nl: int = 0, nr: int = 0) -> Boundaries:
    nan = np.full(3, np.nan)
    return Boundaries(False, reason, nan, nan, (np.nan, np.nan), nl, nr)


def path_component(mask: np.ndarray) -> np.ndarray:
    """The connected mask component the robot stands in: most pixels in the bottom-centre region."""
    n, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    if n <= 2:
        return mask.astype(bool)
    H, W = mask.shape
    roi = lab[H * 2 // 3 :, W // 4 : 3 * W // 4]
    counts = np.bincount(roi.ravel(), minlength=n)
    counts[0] = 0
    if counts.max() == 0:  # nothing near the bottom centre: the largest component
        counts = np.bincount(lab.ravel(), minlength=n)
        counts[0] = 0
    return lab == int(np.argmax(counts))


def fit_boundaries(mask: np.ndarray, canny_low: int = 50, canny_high: int = 150, min_edge_pixels: int = 20,
                   min_overlap: float = 0.15, min_width_ratio: float = 0.0, compiled: bool = False) -> Boundaries:
    """Fit left/right path boundaries to a (H, W) boolean mask (see module docstring).

    ``min_width_ratio``: the path may not narrow below this fraction of its median width
    anywhere (use > 0 in the bird's-eye view, where a real path keeps its width; 0 in a
    perspective image, where it converges toward the vanishing point). ``compiled``
    (``perception.fit_backend = "compiled"``): the left / right pixels and the fits by
    :mod:`optnav.perception.runtime.boundary_kernels` (the same pixels, the same LAPACK fit);
    False: Sobel images, ``np.nonzero`` and :func:`polyfit2`.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask of shape {m.shape}: expected a 2-D (H, W) array")
    m = m > 0 if m.dtype != bool else m
    H, W = m.shape
    if not m.any():
        return _fail("no path: the mask is empty")
    if m.all():
        return _fail("no path: the mask is all path (no boundaries)")
    comp = path_component(m).astype(np.uint8) * 255
    edges = cv2.Canny(comp, canny_low, canny_high)
    if compiled:
        from optnav.perception.runtime import boundary_kernels as bk

        buf = np.empty((4, H * W), np.int64)
        nl, nr = bk.side_pixels(comp, edges, buf)
        rl, cl, rr, cr = buf[0, :nl], buf[1, :nl], buf[2, :nr], buf[3, :nr]
    else:
        gx = cv2.Sobel(comp, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(comp, cv2.CV_32F, 0, 1, ksize=3)
        side = (edges > 0) & (np.abs(gx) > np.abs(gy))
        # Canny does not fire on the raster border: drop edge pixels touching it
        side[:, :2] = side[:, -2:] = False
        rl, cl = np.nonzero(side & (gx > 0))
        rr, cr = np.nonzero(side & (gx < 0))
    if rl.size < min_edge_pixels or rr.size < min_edge_pixels:
        return _fail(f"no path: too few edge pixels (left {rl.size}, right {rr.size}; need {min_edge_pixels})", rl.size, rr.size)
    # OpenCV's Canny marks the pixel left of a horizontal step (outside on the left boundary,
    # inside on the right one): the step itself is half a pixel to the right on both sides
    fit = bk.polyfit2 if compiled else polyfit2
    pl = fit(rl.astype(float), cl + 0.5)
    pr = fit(rr.astype(float), cr + 0.5)
    r0, r1 = max(rl.min(), rr.min()), min(rl.max(), rr.max())
    if r1 - r0 < min_overlap * H:
        return _fail(f"no path: left and right boundaries overlap over only {max(r1 - r0, 0)} of {H} rows", rl.size, rr.size)
    rows = np.linspace(r0, r1, 32)
    width = horner2(pr, rows) - horner2(pl, rows)
    if np.any(width <= 0):
        return _fail("no path: boundaries cross", rl.size, rr.size)
    narrowest = width.min()
    if min_width_ratio > 0.0 and narrowest < min_width_ratio * _median32(width):
        return _fail(f"no path: boundaries converge (narrowest {narrowest:.1f} px vs median {_median32(width):.1f} px)",
                     rl.size, rr.size)
    return Boundaries(True, "", pl, pr, (float(r0), float(r1)), int(rl.size), int(rr.size))
