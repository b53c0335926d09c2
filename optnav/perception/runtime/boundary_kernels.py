"""Compiled (numba) boundary pixels and fits of a path mask: :func:`optnav.perception.runtime.boundaries.fit_boundaries`'s
left / right split without its two full-image Sobel passes, and its least-squares parabolas in one call.

The split needs the mask's horizontal and vertical gradient only at Canny's edge pixels, a few
hundred of the 12,288 in a 96 × 128 bird's-eye view. :func:`side_pixels` evaluates the same 3 × 3
Sobel sums there (``ksize = 3``, OpenCV's default border ``BORDER_REFLECT_101``) in integers —
``cv2.Sobel`` into ``CV_32F`` holds the same integers exactly — and keeps the pixels the
reference keeps, in the same row-major order ``np.nonzero`` returns them. :func:`polyfit2` is
:func:`optnav.perception.runtime.boundaries.polyfit2` (``np.polyfit(x, y, 2)``) compiled: the same
column-scaled Vandermonde matrix and the same LAPACK least-squares driver (``gelsd``, which numba calls
for ``np.linalg.lstsq``), without NumPy's per-call checks (``tests/perception/test_perception_compiled.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def side_pixels(comp: np.ndarray, edges: np.ndarray, out: np.ndarray) -> tuple[int, int]:
    """Edge pixels of a (H, W) uint8 mask ``comp`` (0 / 255) whose gradient is mostly horizontal,
    split by its sign: ``out[0, :nl]``, ``out[1, :nl]`` rows and columns of the left boundary
    (gx > 0: 0 → 255 going right), ``out[2, :nr]``, ``out[3, :nr]`` of the right one. ``edges`` the
    Canny image of ``comp``; the two columns at either border are skipped (Canny does not fire
    there). ``out`` (4, ≥ H·W) int64; returns (nl, nr)."""
    H, W = comp.shape
    nl = 0
    nr = 0
    for r in range(H):
        ra = r - 1 if r > 0 else 1  # BORDER_REFLECT_101: row −1 is row 1, row H is row H − 2
        rb = r + 1 if r < H - 1 else H - 2
        for c in range(2, W - 2):
            if edges[r, c] == 0:
                continue
            a0, a1, a2 = np.int32(comp[ra, c - 1]), np.int32(comp[ra, c]), np.int32(comp[ra, c + 1])
            m0, m2 = np.int32(comp[r, c - 1]), np.int32(comp[r, c + 1])
            b0, b1, b2 = np.int32(comp[rb, c - 1]), np.int32(comp[rb, c]), np.int32(comp[rb, c + 1])
            gx = (a2 - a0) + 2 * (m2 - m0) + (b2 - b0)
            gy = (b0 + 2 * b1 + b2) - (a0 + 2 * a1 + a2)
            if abs(gx) <= abs(gy):
                continue
            if gx > 0:
                out[0, nl] = r
                out[1, nl] = c
                nl += 1
            else:
                out[2, nr] = r
                out[3, nr] = c
                nr += 1
    return nl, nr


EPS = float(np.finfo(np.float64).eps)


@njit(cache=True)
def polyfit2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares parabola through (x, y), coefficients highest power first, as ``np.polyfit(x, y, 2)``
    computes it: Vandermonde columns scaled to unit norm, ``lstsq`` with rcond = n·eps, scaled back."""
    n = x.shape[0]
    a = np.empty((n, 3))
    for i in range(n):
        a[i, 0] = x[i] * x[i]
        a[i, 1] = x[i]
        a[i, 2] = 1.0
    scale = np.empty(3)
    for j in range(3):
        acc = 0.0
        for i in range(n):
            acc += a[i, j] * a[i, j]
        scale[j] = np.sqrt(acc)
    for i in range(n):
        for j in range(3):
            a[i, j] /= scale[j]
    c = np.linalg.lstsq(a, y.astype(np.float64), n * EPS)[0]
    return c / scale
