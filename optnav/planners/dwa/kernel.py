"""The DWA's scoring as one compiled (numba) loop nest, float64: ``dwa.backend = "numba"``.

The same computation as :meth:`optnav.planners.dwa.planner.DWA._evaluate` (window, closed-form
arcs, clearance once per (curvature, arc-length sample), stop-before-collision admissibility,
min–max normalised critics; see that module's docstring), written as loops over steering ×
arc samples × obstacle points, then over the candidates. XLA:CPU runs the JAX program as some
forty fused kernels one after the other; here it is one call with no temporaries beyond the
caller's preallocated buffers. Float64 instead of JAX's float32: plans agree with the JAX
planner to float32 round-off and with the NumPy reference (:mod:`optnav.planners.dwa.reference`)
to float64 round-off (``tests/planners/test_dwa_numba.py``).

Robot frame at planning time: x forward, y left, rear-axle midpoint at the origin [m].
The clearance loops run over obstacle points outside and the n_δ·(J+1) poses inside: an
element-wise running minimum over contiguous arrays, which LLVM vectorises without any
fast-math flag (the results are IEEE float64, in a fixed order).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FOOT_RECT, FOOT_CIRCLES, FOOT_FIELD = 0, 1, 2  # clearance model: chassis rectangle, circles to points, circles in a grid

# layout of the float64 parameter vector ``prm`` (:func:`pack_params`)
(P_VMIN, P_VMAX, P_ACC, P_DEC, P_INTERVAL, P_DMAX, P_DDOT, P_L, P_HORIZON, P_DS, P_MARGIN,
 P_W_HEAD, P_W_CLEAR, P_W_VEL, P_CAP, P_CX, P_HX, P_HY, P_CR, P_FX0, P_FY0, P_FRES, N_PARAMS) = range(23)


@njit(cache=True)
def _clip(a: float, lo: float, hi: float) -> float:
    return min(max(a, lo), hi)


@njit(cache=True)
def _rect_sq_all(c: np.ndarray, s: np.ndarray, ox: np.ndarray, oy: np.ndarray, hx: float, hy: float,
                 px: np.ndarray, py: np.ndarray, m: int, best: np.ndarray) -> None:
    """best[p] = min over points of the squared distance to the chassis rectangle at pose p
    (``c``, ``s``: cos / sin of its heading; ``ox``, ``oy``: the rectangle centre's offset, see
    :func:`optnav.planners.dwa.clearance.rect_clearance`). Points outside, poses inside: the inner
    loop is an element-wise minimum over contiguous arrays, which LLVM vectorises."""
    n = best.shape[0]
    best[:] = np.inf
    for k in range(m):
        x, y = px[k], py[k]
        for p in range(n):
            qx = max(abs(c[p] * x + s[p] * y - ox[p]) - hx, 0.0)
            qy = max(abs(c[p] * y - s[p] * x - oy[p]) - hy, 0.0)
            d = qx * qx + qy * qy
            best[p] = d if d < best[p] else best[p]


@njit(cache=True)
def _circle_sq_all(cx: np.ndarray, cy: np.ndarray, px: np.ndarray, py: np.ndarray, m: int, best: np.ndarray) -> None:
    """best[p] = min over points of the squared distance to circle centre p."""
    n = best.shape[0]
    best[:] = np.inf
    for k in range(m):
        x, y = px[k], py[k]
        for p in range(n):
            dx = cx[p] - x
            dy = cy[p] - y
            d = dx * dx + dy * dy
            best[p] = d if d < best[p] else best[p]


@njit(cache=True)
def _bilinear(grid: np.ndarray, x0: float, y0: float, res: float, x: float, y: float) -> float:
    """``grid[iy, ix]`` (node (0, 0) at (x0, y0)) read bilinearly at (x, y), clamped to the box."""
    h, w = grid.shape
    u = _clip((x - x0) / res, 0.0, w - 1.0)
    v = _clip((y - y0) / res, 0.0, h - 1.0)
    i0 = min(max(int(math.floor(u)), 0), w - 2)
    j0 = min(max(int(math.floor(v)), 0), h - 2)
    fu, fv = u - i0, v - j0
    return ((1 - fv) * ((1 - fu) * grid[j0, i0] + fu * grid[j0, i0 + 1])
            + fv * ((1 - fu) * grid[j0 + 1, i0] + fu * grid[j0 + 1, i0 + 1]))


@njit(cache=True)
def _arc(s: float, kappa: float) -> tuple[float, float, float, float, float]:
    """Pose (x, y, θ, cos θ, sin θ) after arc length s [m] on curvature κ [1/m]: x = s·sinc(κs),
    y = s·sin(κs/2)·sinc(κs/2), θ = κs (unnormalised sinc), from one sine and one cosine of θ/2."""
    th = kappa * s
    if th == 0.0:
        return s, 0.0, 0.0, 1.0, 0.0
    h = 0.5 * th
    sh, ch = math.sin(h), math.cos(h)
    sn = 2.0 * sh * ch
    return s * sn / th, s * sh * sh / h, th, 1.0 - 2.0 * sh * sh, sn


@njit(cache=True)
def _wrap(a: float) -> float:
    """a wrapped to [−π, π) [rad]."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True)
def _clearances(xs: np.ndarray, ys: np.ndarray, a: np.ndarray, b: np.ndarray, mode: int, prm: np.ndarray, cxs: np.ndarray,
                px: np.ndarray, py: np.ndarray, m: int, grid: np.ndarray,
                c: np.ndarray, d: np.ndarray, sq: np.ndarray, out: np.ndarray) -> None:
    """out[p]: footprint-to-obstacle distance [m] at pose p = (xs, ys)[p] heading θ_p with cos θ_p
    = ``a[p]``, sin θ_p = ``b[p]``; +inf with no obstacle. ``c``, ``d``, ``sq``: scratch of the poses' length."""
    n = xs.shape[0]
    if mode == FOOT_RECT:
        if m == 0:
            out[:] = np.inf
            return
        for p in range(n):
            c[p] = a[p] * xs[p] + b[p] * ys[p] + prm[P_CX]
            d[p] = a[p] * ys[p] - b[p] * xs[p]
        _rect_sq_all(a, b, c, d, prm[P_HX], prm[P_HY], px, py, m, sq)
        for p in range(n):
            out[p] = math.sqrt(sq[p])
        return
    out[:] = np.inf
    for off in cxs:
        for p in range(n):
            c[p] = xs[p] + a[p] * off
            d[p] = ys[p] + b[p] * off
        if mode == FOOT_CIRCLES:
            if m == 0:
                continue
            _circle_sq_all(c, d, px, py, m, sq)
            for p in range(n):
                out[p] = min(out[p], math.sqrt(sq[p]))
        else:
            for p in range(n):
                out[p] = min(out[p], _bilinear(grid, prm[P_FX0], prm[P_FY0], prm[P_FRES], c[p], d[p]))
    for p in range(n):
        out[p] = max(out[p] - prm[P_CR], 0.0)


@njit(cache=True)
def _footprint_distance(x: float, y: float, mode: int, prm: np.ndarray, cxs: np.ndarray) -> float:
    """Distance [m] of one point to the footprint at the origin (0 inside); rectangle or circles."""
    if mode == FOOT_RECT:
        qx = max(abs(x - prm[P_CX]) - prm[P_HX], 0.0)
        qy = max(abs(y) - prm[P_HY], 0.0)
        return math.sqrt(qx * qx + qy * qy)
    best = math.inf
    for a in cxs:
        best = min(best, math.hypot(x - a, y))
    return max(best - prm[P_CR], 0.0)


@njit(cache=True)
def _normalize_into(raw: np.ndarray, adm: np.ndarray, w: float, total: np.ndarray) -> None:
    """total += w · (raw − lo) / (hi − lo), lo / hi over the admissible candidates (``adm`` 1.0; nothing if they tie)."""
    lo, hi = math.inf, -math.inf
    for i in range(raw.shape[0]):
        if adm[i] > 0.5:
            lo = min(lo, raw[i])
            hi = max(hi, raw[i])
    span = hi - lo
    if not (math.isfinite(span) and span > 0.0):
        return
    for i in range(raw.shape[0]):
        total[i] += w * ((raw[i] - lo) / span)


@njit(cache=True)
def evaluate(v0: float, steer0: float, gx: float, gy: float, obstacles: np.ndarray, n_obs: int, grid: np.ndarray,
             mode: int, ignore_inside: bool, prm: np.ndarray, fv: np.ndarray, fd: np.ndarray, cxs: np.ndarray,
             n_s: int, work: np.ndarray, cand: np.ndarray) -> int:
    """Score every (v, δ) candidate; returns the best candidate's index (v-major), −1 if none is admissible.

    ``obstacles`` (≥ n_obs, 2) robot-frame points, finite; ``grid`` the distance field (mode
    :data:`FOOT_FIELD`, else unused); ``fv`` / ``fd`` the window's grid fractions; ``cxs`` the
    footprint circles' body-x [m]; ``n_s`` arc samples s_j = j·ds. Scratch ``work`` (≥ 2 n_obs + 3 n_δ + 10 n_δ·n_s)
    and output ``cand`` (9, N), rows: v [m/s], δ [rad], ω [rad/s], clearance [m] (inf: no obstacle), free
    distance [m] (inf: no collision), admissible (1.0 / 0.0), the heading and clearance critics' raw terms
    (the velocity critic's is row 0), the total (−inf where inadmissible).
    """
    n_v, n_d = fv.shape[0], fd.shape[0]
    # the dynamic window (planner.window_bounds)
    i_ = prm[P_INTERVAL]
    v_lo = _clip(v0 - prm[P_DEC] * i_, prm[P_VMIN], prm[P_VMAX])
    v_hi = _clip(v0 + prm[P_ACC] * i_, prm[P_VMIN], prm[P_VMAX])
    dd = prm[P_DDOT] * i_
    d_lo = _clip(steer0 - dd, -prm[P_DMAX], prm[P_DMAX])
    d_hi = _clip(steer0 + dd, -prm[P_DMAX], prm[P_DMAX])
    # the obstacle points, minus those already within the margin of the footprint (ignore_inside)
    px = work[:n_obs]
    py = work[n_obs : 2 * n_obs]
    m = 0
    if mode != FOOT_FIELD:
        for k in range(n_obs):
            x, y = obstacles[k, 0], obstacles[k, 1]
            if ignore_inside and _footprint_distance(x, y, mode, prm, cxs) <= prm[P_MARGIN]:
                continue
            px[m] = x
            py[m] = y
            m += 1
    # every (curvature, arc sample) pose at once, then per curvature: prefix minimum of the
    # clearance over the samples, the first hit
    base = 2 * n_obs
    # only the samples the fastest arc of this window covers: a hit or a minimum beyond them is never read
    v_top = 0.0
    for a in range(n_v):
        v_top = max(v_top, v_lo + (v_hi - v_lo) * fv[a])  # the speeds exactly as the candidate loop makes them
    n_s = min(max(int(math.ceil(v_top * prm[P_HORIZON] / prm[P_DS] - 1e-3)), 0), n_s - 1) + 1
    npose = n_d * n_s
    kap = work[base : base + n_d]
    drow = work[base + n_d : base + 2 * n_d]
    first = work[base + 2 * n_d : base + 3 * n_d]
    sc = work[base + 3 * n_d : base + 3 * n_d + 10 * npose].reshape((10, npose))
    xs, ys, cs, sn, pre = sc[0], sc[1], sc[2], sc[3], sc[4]
    ds, margin = prm[P_DS], prm[P_MARGIN]
    for j in range(n_d):
        d = d_lo + (d_hi - d_lo) * fd[j]
        k_j = math.tan(d) / prm[P_L]
        drow[j], kap[j] = d, k_j
        _arc_samples(k_j, ds, n_s, j * n_s, xs, ys, cs, sn)
    _clearances(xs, ys, cs, sn, mode, prm, cxs, px, py, m, grid, sc[5], sc[6], sc[7], sc[9])
    _prefix_and_first_hit(sc[9], n_d, n_s, margin, pre, first)
    # per candidate, v-major as the JAX planner flattens them
    T, a_dec, cap = prm[P_HORIZON], prm[P_DEC], prm[P_CAP]
    for a in range(n_v):
        v = v_lo + (v_hi - v_lo) * fv[a]
        cover = min(max(int(math.ceil(v * T / ds - 1e-3)), 0), n_s - 1)
        for j in range(n_d):
            i = a * n_d + j
            hit = int(first[j])
            free = math.inf
            if hit <= cover:
                free = ds * (hit - 1) if hit > 0 else 0.0
            clear = pre[j * n_s + cover]
            ex, ey, eth, _, _ = _arc(v * T, kap[j])
            dh = _wrap(math.atan2(gy - ey, gx - ex) - eth)
            cand[0, i] = v
            cand[1, i] = drow[j]
            cand[2, i] = v * kap[j]
            cand[3, i] = clear
            cand[4, i] = free
            cand[5, i] = 1.0 if v * v <= 2.0 * a_dec * free else 0.0
            cand[6, i] = math.pi - abs(dh)
            cand[7, i] = min(clear, cap)
    return _total_and_best(cand, prm, n_v * n_d)


@njit(cache=True)
def _arc_samples(k_j: float, ds: float, n_s: int, base: int, xs: np.ndarray, ys: np.ndarray, cs: np.ndarray,
                 sn: np.ndarray) -> None:
    """Poses at s_q = q·ds, q < n_s, on curvature k_j into ``xs`` … ``sn`` [base : base + n_s] (x, y, cos θ, sin θ).
    θ_q/2 = q·(κ ds / 2): its sine and cosine by the angle-addition recurrence from one sin / cos pair
    (≤ J round-offs of 1e-16, against two library calls a sample)."""
    h1 = 0.5 * k_j * ds
    s1, c1 = math.sin(h1), math.cos(h1)
    sh, ch = 0.0, 1.0
    for q in range(n_s):
        p = base + q
        s_q = ds * q
        th = k_j * s_q
        sq2 = 2.0 * sh * ch
        if th == 0.0:
            xs[p], ys[p] = s_q, 0.0
        else:
            xs[p], ys[p] = s_q * sq2 / th, s_q * sh * sh / (0.5 * th)
        cs[p], sn[p] = 1.0 - 2.0 * sh * sh, sq2
        sh, ch = sh * c1 + ch * s1, ch * c1 - sh * s1


@njit(cache=True)
def _prefix_and_first_hit(clear_s: np.ndarray, n_d: int, n_s: int, margin: float, pre: np.ndarray, first: np.ndarray) -> None:
    """Per curvature j: the running minimum of the clearance over its samples into ``pre``, and the first
    sample within ``margin`` into ``first[j]`` (n_s: none)."""
    for j in range(n_d):
        run = math.inf
        hit = n_s
        for q in range(n_s):
            c = clear_s[j * n_s + q]
            if c <= margin and hit == n_s:
                hit = q
            run = min(run, c)
            pre[j * n_s + q] = run
        first[j] = hit


@njit(cache=True)
def _total_and_best(cand: np.ndarray, prm: np.ndarray, n: int) -> int:
    """The weighted sum of the normalised critics into ``cand[8]`` (−inf where inadmissible), in the
    planner's order (heading, clearance, velocity); the first best admissible index, −1 if none."""
    total = cand[8]
    total[:] = 0.0
    adm = cand[5]
    _normalize_into(cand[6], adm, prm[P_W_HEAD], total)
    _normalize_into(cand[7], adm, prm[P_W_CLEAR], total)
    _normalize_into(cand[0], adm, prm[P_W_VEL], total)
    best, top = -1, -math.inf
    for i in range(n):
        if adm[i] > 0.5:
            if total[i] > top:
                best, top = i, total[i]
        else:
            total[i] = -math.inf
    return best
