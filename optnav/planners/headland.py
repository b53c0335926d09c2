"""Headland turns planned for the vehicle: continuous-curvature (G2) clothoid turns between row ends.

An alternative to following the operator's by-eye turns of a recording (scenario section
``headland``, off by default: the paper follows its recording). The rows still come from the
recording: each row's end pose (where the recorded path starts to curve, heading from a line
fitted to the row's last metres) and the next row's start pose are joined by a turn made of
clothoids — curvature linear in arc length, continuous everywhere, zero at both ends — so the
steering never has to jump (Fraichard & Scheuer, "From Reeds and Shepp's to continuous-curvature
paths", IEEE T-RO 20(6), 2004; clothoid headland turns: Backman et al., "Smooth turning path
generation for agricultural vehicles in headlands", Biosystems Engineering 139, 2015).

The turn is two G2 Hermite problems, row end → apex → row start, each solved by the
three-clothoid G2 interpolation of Bertolazzi & Frego ("On the G2 Hermite interpolation
problem with clothoids", J. Comput. Appl. Math. 341, 2018) through ``pyclothoids`` (the
optional extra ``optnav[turns]``). The apex's depth into the headland, its lateral place and
its curvature are chosen (Nelder–Mead, scipy) for the shortest turn whose curvature stays
within |κ| ≤ κ_max = tan(margin · δ_max) / L and whose curvature rate within
|dκ/ds| ≤ σ_max = margin · δ̇_max / (L · v), the actuator's steering rate at the planned speed v
(dκ/dt = δ̇ sec²δ / L ≥ δ̇ / L, so the bound is safe at every δ). A turn that cannot meet both
is refused (ValueError naming the row end and the limits), never silently clipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field
from scipy.optimize import minimize

from optnav.config import Section
from optnav.geometry import wrap_angle


class HeadlandConfig(Section):
    """Planned headland turns (scenario section ``headland``)."""

    enabled: bool = Field(False, description="replace the recording's turns by planned clothoid turns (off: follow the recording, the paper)")
    speed: float = Field(0.4, gt=0.05, le=5.0, description="planned speed through the turn, which sets the curvature-rate limit [m/s]")
    margin: float = Field(0.85, gt=0.1, le=1.0, description="share of the steering angle and steering rate the plan may use (the rest is left to the tracker) [-]")
    turn_curvature: float = Field(0.25, gt=0.0, le=10.0, description="recorded path curvature above which the recording is turning [1/m]")
    row_fit_length: float = Field(3.0, gt=0.3, le=50.0, description="recorded row before its end (and after the next start) that gives the row line [m]")
    max_depth: float = Field(4.0, gt=0.2, le=100.0, description="furthest the turn may reach beyond the row end, along the row [m] (the headland's width less the chassis)")
    resolution: float = Field(0.03, gt=0.001, le=1.0, description="spacing of the sampled turn [m]")
    shape: Literal["shortest", "recorded_apex", "route_arcs"] = Field(
        "shortest", description="'shortest': the shortest turn within the limits; 'recorded_apex': the one whose apex comes "
        "closest to the recorded turn's point deepest into the headland (the operator's turn, made drivable); 'route_arcs': "
        "a coverage route's turn (arcs of 'radius', a straight across the headland or a bulb) with each curvature step spread "
        "over a clothoid ramp as short as the curvature-rate limit at 'speed' allows (plan_arc_turn)")
    merge_gap: float = Field(1.0, gt=0.0, le=50.0, description="a curving stretch that turns less than min_turn_deg is joined with the next one starting within this "
                             "[m] when the two together turn at least that much: a U-turn's quarter turns either side of its straight across the headland "
                             "(set it above the longest such straight, e.g. a coverage route's return turn); 1 or less: never")
    min_turn_deg: float = Field(120.0, gt=0.0, le=180.0, description="a curving stretch of the recording is a headland turn only if the row lines either side differ this much in heading [deg]")
    radius: float | None = Field(None, gt=0.1, le=100.0, description="shape 'route_arcs': radius of the turn's arcs, the coverage plan's headland turn radius [m] (None: the plan's tightest, 1/kappa_max)")
    row_end: Literal["recorded", "turn_mean", "map"] = Field(
        "recorded", description="shape 'route_arcs': where the turn leaves and rejoins the rows: 'recorded' (where the recording starts "
        "and stops turning, each on its row line), 'turn_mean' (both on one row-end line across the headland, the mean of the two, "
        "as a coverage route's turns are) or 'map' (the planting map's row centrelines, the map rows_in_ekf reads: each row's end "
        "and direction, 'entry' beyond it; the recording's last and first 'blend' metres of row are bent onto it)")
    entry: float = Field(1.0, ge=0.0, le=20.0, description="row_end 'map': straight run beyond each row end before the turn's arcs [m] (the coverage plan's)")
    blend: float = Field(2.0, gt=0.0, le=20.0, description="row_end 'map': the recorded row is joined to the map's row line over this length before and after a turn [m]")
    lookahead: float | None = Field(None, gt=0.05, le=10.0, description="pure-pursuit look-ahead on a planned turn [m] (None: the navigator's own)")
    speed_profile: bool = Field(False, description="slow down where the planned path's curvature changes, to the speed at which margin of the "
                                "steering rate keeps up (optnav.planners.speed_profile); off: 'speed' wherever a turn is ahead")
    max_speed: float = Field(0.8, gt=0.05, le=5.0, description="speed_profile: the fastest it plans (the rows' cruise) [m/s]")
    accel: float = Field(0.3, gt=0.01, le=5.0, description="speed_profile: acceleration / braking it plans with [m/s^2]")
    curve_speed: float | None = Field(None, gt=0.05, le=5.0, description="speed_profile: the fastest it plans anywhere in a planned turn [m/s] (None: max_speed; the arcs sit near the steering lock)")
    tracker: Literal["pure_pursuit", "feedforward"] = Field(
        "pure_pursuit", description="steering on a planned turn and the blend after it: 'pure_pursuit' (at 'lookahead') or 'feedforward' "
        "(the plan's curvature read ahead by the actuator's lag, plus feedback on the offset and heading: optnav.planners.feedforward)")
    ff_distance: float = Field(0.6, gt=0.05, le=20.0, description="tracker 'feedforward': the feedback's convergence distance d [m] (k_e = 1/d^2, k_theta = 2 zeta/d)")
    ff_damping: float = Field(0.9, gt=0.0, le=5.0, description="tracker 'feedforward': the feedback's damping zeta [-]")
    ff_preview: float = Field(0.0, ge=0.0, le=2.0, description="tracker 'feedforward': read-ahead time beyond the actuator's lag and one control tick [s]")
    governor: bool = Field(False, description="tracker 'feedforward': cap the speed on the planned turns so that the steering, "
                           "modelled from its commands (rate limit, lag), reaches the plan's angle governor_preview ahead before the "
                           "rover gets there (optnav.planners.feedforward.governed_speed); off: the plan-time profile alone")
    governor_preview: float = Field(0.3, gt=0.01, le=5.0, description="the governor's preview distance [m]")
    settle: bool = Field(False, description="keep the planned turn's tracker until the rover is past the turn's end and the blend after it, before the "
                         "camera's row tracker takes over (settle onto the row line before the first plants)")


@dataclass(frozen=True)
class Turn:
    """A sampled planned turn: points (N, 2) [m], heading (N,) [rad], curvature (N,) [1/m], arc length (N,) [m],
    and the largest |κ| [1/m] and |dκ/ds| [1/m²] of its clothoid pieces (exact: κ is linear on each)."""

    xy: np.ndarray
    yaw: np.ndarray
    curvature: np.ndarray
    s: np.ndarray
    max_curvature: float
    max_curvature_rate: float

    @property
    def length(self) -> float:
        return float(self.s[-1])


def limits(wheelbase: float, max_steer: float, max_steer_rate: float, speed: float, margin: float) -> tuple[float, float]:
    """(κ_max [1/m], σ_max [1/m²]) of a vehicle at ``speed`` [m/s] using ``margin`` of its steering (see module doc)."""
    return math.tan(margin * max_steer) / wheelbase, margin * max_steer_rate / (wheelbase * speed)


def _pieces(a: tuple[float, float, float], b: tuple[float, float, float], apex: tuple[float, float, float], k_apex: float):
    from pyclothoids import SolveG2

    return (SolveG2(*a, 0.0, *apex, k_apex) + SolveG2(*apex, k_apex, *b, 0.0))


def _extremes(pieces) -> tuple[float, float, float]:
    """(max |κ|, max |dκ/ds|, total length) of clothoid pieces (κ linear on each: extremes at the ends)."""
    km = max(max(abs(p.KappaStart), abs(p.KappaEnd)) for p in pieces)
    dk = max(abs(p.dk) for p in pieces)
    return km, dk, sum(p.length for p in pieces)


def plan_turn(start: np.ndarray, end: np.ndarray, kappa_max: float, sigma_max: float, max_depth: float = 4.0,
              resolution: float = 0.03, apex_hint: np.ndarray | None = None) -> Turn:
    """A G2 clothoid turn from pose ``start`` = (x, y, yaw) to pose ``end`` (both with κ = 0), within
    |κ| ≤ ``kappa_max`` and |dκ/ds| ≤ ``sigma_max``, reaching at most ``max_depth`` beyond the further of
    the two ends along the start heading: the shortest such turn, or with ``apex_hint`` (a point (2,) [m])
    the one whose apex comes closest to it (ties: the shorter). ValueError if no such turn is found."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    a, b = tuple(map(float, start)), tuple(map(float, end))
    t = np.array([math.cos(a[2]), math.sin(a[2])])
    n = np.array([-t[1], t[0]])
    d = end[:2] - start[:2]
    side = 1.0 if float(d @ n) >= 0.0 else -1.0  # turning left (+) or right (−)
    base = max(0.0, float(d @ t))  # the further row end, along the start heading
    mid = 0.5 * float(d @ n)

    def apex_of(p: np.ndarray) -> tuple[tuple[float, float, float], float]:
        depth, lat, k = p
        q = start[:2] + (base + depth) * t + (mid + lat) * n
        return (float(q[0]), float(q[1]), float(wrap_angle(a[2] + side * math.pi / 2))), float(k)

    hint = None if apex_hint is None else np.asarray(apex_hint, float)[:2]

    def objective(p: np.ndarray, length: float) -> float:
        """The turn's length, or (with a hint) 100 × the apex's squared miss of it [m²] + 0.05 × the length."""
        if hint is None:
            return length
        miss = start[:2] + (base + p[0]) * t + (mid + p[1]) * n - hint
        return 100.0 * float(miss @ miss) + 0.05 * length

    def cost(p: np.ndarray) -> float:
        if not 0.05 <= p[0] <= max_depth:
            return 1e6 + abs(p[0])
        apex, k = apex_of(p)
        try:
            km, dk, length = _extremes(_pieces(a, b, apex, k))
        except Exception:  # the G2 solver found no solution for this apex
            return 1e6
        if not math.isfinite(length):
            return 1e6
        over = max(0.0, km / kappa_max - 1.0) + max(0.0, dk / sigma_max - 1.0)
        return objective(p, length) + 100.0 * over

    def excess(p: np.ndarray) -> tuple[float, float]:
        """(relative excess over the limits, length); (inf, inf) where there is no turn."""
        if not 0.05 <= p[0] <= max_depth:
            return math.inf, math.inf
        try:
            km, dk, length = _extremes(_pieces(a, b, *apex_of(p)))
        except Exception:  # the G2 solver found no solution for this apex
            return math.inf, math.inf
        if not math.isfinite(length):
            return math.inf, math.inf
        return max(0.0, km / kappa_max - 1.0) + max(0.0, dk / sigma_max - 1.0), length

    best = None
    width = abs(2.0 * mid)
    # starts: apex depths scaled to the row gap, and to the turning radius (a bulb turn, gap < 2 R, reaches ~2 R deep)
    opts = {"xatol": 1e-4, "fatol": 1e-6, "maxiter": 800}
    starts = [np.array([min(d0, max_depth * 0.9), 0.0, side * min(kappa_max, 2.0 / max(width, 1e-3))])
              for d0 in (0.5 * width, width, 1.5 * width, 2.0 / kappa_max)]
    if hint is not None:  # the hint's own place as one more start
        starts.append(np.array([float((hint - start[:2]) @ t) - base, float((hint - start[:2]) @ n) - mid, starts[0][2]]))
    for x0 in starts:
        r = minimize(cost, x0, method="Nelder-Mead", options=opts)
        if best is None or r.fun < best.fun:
            best = r
    if excess(best.x)[0] > 1e-6:
        # the penalty left it just over a limit (Nelder-Mead stalls on the kinks of the max over the pieces):
        # find a feasible apex first (minimise the excess alone), then shorten the turn without leaving the
        # feasible set (an extreme barrier: Nelder-Mead then only accepts feasible points)
        for x0 in [best.x, *starts]:
            r1 = minimize(lambda p: excess(p)[0] if math.isfinite(excess(p)[0]) else 1e6, x0, method="Nelder-Mead",
                          options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 800})
            if excess(r1.x)[0] <= 0.0:
                def barrier(p: np.ndarray) -> float:
                    e, length = excess(p)
                    return objective(p, length) if e <= 0.0 else 1e6 + e

                r2 = minimize(barrier, r1.x, method="Nelder-Mead", options=opts)
                best = r2 if barrier(r2.x) < 1e6 else r1
                break
    apex, k = apex_of(best.x)
    pieces = _pieces(a, b, apex, k)
    km, dk, _ = _extremes(pieces)
    tol = 1e-6
    if km > kappa_max * (1 + tol) or dk > sigma_max * (1 + tol) or best.x[0] > max_depth + tol:
        raise ValueError(
            f"no headland turn from ({a[0]:.2f}, {a[1]:.2f}) to ({b[0]:.2f}, {b[1]:.2f}) within |kappa| <= {kappa_max:.3f} 1/m, "
            f"|dkappa/ds| <= {sigma_max:.3f} 1/m^2 and {max_depth:.1f} m of headland (best: {km:.3f}, {dk:.3f})"
        )
    return _sample(pieces, resolution, km, dk)


def _ramped(jumps: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Knots (s, κ) of a piecewise-constant curvature with steps ``jumps`` (M, 2) = (s_j, Δκ_j), each step
    spread over a linear ramp of slope ``sigma`` [1/m²] (length |Δκ_j| / sigma) centred on it."""
    sj, dj = jumps[:, 0], jumps[:, 1]
    rho = np.abs(dj) / sigma
    knots = np.unique(np.concatenate([sj - 0.5 * rho, sj + 0.5 * rho]))
    k = (dj[None, :] * np.clip((knots[:, None] - sj[None, :] + 0.5 * rho[None, :]) / rho[None, :], 0.0, 1.0)).sum(axis=1)
    return knots, k


def _chain(pose: tuple[float, float, float], knots: np.ndarray, k: np.ndarray) -> list:
    """Clothoid pieces (pyclothoids) from ``pose`` through the linear curvature profile (knots, κ)."""
    from pyclothoids import Clothoid

    x, y, th = pose
    out = []
    for i in range(len(knots) - 1):
        length = float(knots[i + 1] - knots[i])
        if length <= 1e-9:
            continue
        c = Clothoid.StandardParams(x, y, th, float(k[i]), float(k[i + 1] - k[i]) / length, length)
        out.append(c)
        x, y, th = c.XEnd, c.YEnd, c.ThetaEnd
    return out


def _arc_jumps(kind: str, p: np.ndarray, k: float, sweep: float) -> np.ndarray:
    """Curvature steps (s, Δκ) of a coverage turn with arcs of curvature ``k`` (signed: + left) turning ``sweep``
    [rad] in all: 'u' (p = first arc, straight; the second arc closes the sweep) or 'bulb' (p = the two arcs away
    from the turn; the middle arc closes it)."""
    a = abs(k)
    if kind == "u":
        a1, ln = p
        a2 = sweep / a - a1
        return np.array([[0.0, k], [a1, -k], [a1 + ln, k], [a1 + ln + a2, -k]])
    b1, b2 = p
    c = sweep / a + b1 + b2
    return np.array([[0.0, -k], [b1, 2.0 * k], [b1 + c, -2.0 * k], [b1 + c + b2, k]])


def plan_arc_turn(start: np.ndarray, end: np.ndarray, radius: float, kappa_max: float, sigma_max: float,
                  resolution: float = 0.03) -> Turn:
    """A coverage route's headland turn from pose ``start`` = (x, y, yaw) to pose ``end`` made drivable:
    arcs of ``radius`` [m] — a quarter arc, a straight across the headland and a quarter arc where the
    rows are at least 2·radius apart (U), else three arcs: away, round and back (bulb), as
    :mod:`optnav.sim2d.route` builds its turns — with every curvature step spread over a clothoid ramp
    centred on it, as short as |dκ/ds| ≤ ``sigma_max`` [1/m²] allows (the Dubins turn made
    continuous-curvature: Fraichard & Scheuer 2004; a step of Δκ takes |Δκ| / sigma_max of path). The turn
    starts half a ramp (to or from the arc) before ``start`` and ends half one after ``end``, along their headings; the arcs' lengths are solved (scipy least squares) for
    that end pose. ValueError if the arcs are tighter than ``kappa_max`` or no such turn reaches the end."""
    from scipy.optimize import least_squares, minimize_scalar
    from scipy.spatial import cKDTree

    start, end = np.asarray(start, float), np.asarray(end, float)
    k_abs = 1.0 / radius
    if k_abs > kappa_max * (1 + 1e-9):
        raise ValueError(f"headland.radius = {radius:.3f} m is tighter than the plan's steering allows (1/kappa_max = {1.0 / kappa_max:.3f} m)")
    t0 = np.array([math.cos(start[2]), math.sin(start[2])])
    t1 = np.array([math.cos(end[2]), math.sin(end[2])])
    rel = end[:2] - start[:2]
    lateral = float(t0[0] * rel[1] - t0[1] * rel[0])
    side = 1.0 if lateral >= 0.0 else -1.0
    k = side * k_abs
    sweep = float(np.mod(side * (end[2] - start[2]), 2.0 * math.pi))
    d = abs(lateral)
    kinds = ["u", "bulb"] if d >= 2.0 * radius else ["bulb", "u"]

    def solve(lead: float, sigma: float) -> tuple[float, str, np.ndarray, np.ndarray]:
        """(miss [m], kind, arc parameters, start point) of the turn started ``lead`` before ``start`` and
        ended ``lead`` after ``end``, its ramps at slope ``sigma``."""
        a = start[:2] - lead * t0
        b = end[:2] + lead * t1
        best = None
        for kind in kinds:
            def residual(p: np.ndarray, kind: str = kind) -> np.ndarray:
                pieces = _chain((float(a[0]), float(a[1]), float(start[2])), *_ramped(_arc_jumps(kind, p, k, sweep), sigma))
                return np.array([pieces[-1].XEnd - b[0], pieces[-1].YEnd - b[1]])

            x0 = np.array([0.5 * sweep * radius, max(d - 2.0 * radius, 0.0)]) if kind == "u" else np.array([0.2 * radius, 0.2 * radius])
            hi = np.array([sweep * radius, np.inf]) if kind == "u" else np.array([np.inf, np.inf])
            r = least_squares(residual, x0, bounds=(np.zeros(2), hi), xtol=1e-12, ftol=1e-12, gtol=1e-12)
            miss = float(np.hypot(*r.fun))
            if best is None or miss < best[0]:
                best = (miss, kind, r.x, a)
            if miss < 1e-4:
                break
        assert best is not None  # kinds is never empty
        return best

    # the arcs' own turn (steps, no ramps): what the drivable one is fitted to
    miss0, kind0, p0_, a0 = solve(0.0, 1e6)
    ideal = _sample(_chain((float(a0[0]), float(a0[1]), float(start[2])), *_ramped(_arc_jumps(kind0, p0_, k, sweep), 1e6)),
                    0.02, k_abs, 1e6).xy

    def misfit(lead: float) -> float:
        miss, kind, p, a = solve(lead, sigma_max)
        if miss > 1e-3:
            return 1e3 + miss
        xy = _sample(_chain((float(a[0]), float(a[1]), float(start[2])), *_ramped(_arc_jumps(kind, p, k, sweep), sigma_max)),
                     0.02, k_abs, sigma_max).xy
        return float(np.mean(cKDTree(xy).query(ideal)[0]))

    ramp = 2.0 * k_abs / sigma_max  # the longest ramp (a reversal of curvature)
    lead = float(minimize_scalar(misfit, bounds=(0.0, ramp), method="bounded", options={"xatol": 1e-3}).x)
    miss, kind, p, a = solve(lead, sigma_max)
    if miss > 1e-3:
        raise ValueError(f"no headland turn of radius {radius:.2f} m from ({start[0]:.2f}, {start[1]:.2f}) to ({end[0]:.2f}, {end[1]:.2f}) "
                         f"with clothoid ramps at |dkappa/ds| <= {sigma_max:.3f} 1/m^2: ends {miss:.3f} m off")
    knots, kk = _ramped(_arc_jumps(kind, p, k, sweep), sigma_max)
    pieces = _chain((float(a[0]), float(a[1]), float(start[2])), knots, kk)
    km, dk, _ = _extremes(pieces)
    if km > kappa_max * (1 + 1e-6) or dk > sigma_max * (1 + 1e-6):
        raise ValueError(f"headland turn of radius {radius:.2f} m from ({start[0]:.2f}, {start[1]:.2f}): its ramps overlap to "
                         f"|kappa| {km:.3f} > {kappa_max:.3f} 1/m or |dkappa/ds| {dk:.3f} > {sigma_max:.3f} 1/m^2")
    return _sample(pieces, resolution, km, dk)


def _sample(pieces, resolution: float, km: float, dk: float) -> Turn:
    xs, ys, th, ks, ss = [], [], [], [], []
    s0 = 0.0
    for i, p in enumerate(pieces):
        L = p.length
        m = max(2, int(math.ceil(L / resolution)) + 1)
        u = np.linspace(0.0, L, m)[(1 if i else 0):]
        xs.append([p.X(v) for v in u])
        ys.append([p.Y(v) for v in u])
        th.append([p.Theta(v) for v in u])
        ks.append(p.KappaStart + p.dk * u)
        ss.append(s0 + u)
        s0 += L
    return Turn(np.column_stack([np.concatenate(xs), np.concatenate(ys)]), np.unwrap(np.concatenate(th)),
                np.concatenate(ks), np.concatenate(ss), km, dk)


def _row_line(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Centroid and direction (of travel) of the least-squares line through (M, 2) points."""
    c = xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy - c, full_matrices=False)
    u = vt[0]
    if float((xy[-1] - xy[0]) @ u) < 0.0:
        u = -u
    return c, math.atan2(u[1], u[0])


def turn_spans(s: np.ndarray, curvature: np.ndarray, threshold: float, min_turn: float = 1.0, merge: float = 1.0) -> list[tuple[int, int]]:
    """(first, last) sample indices of each turn of a path: runs of |κ| > ``threshold`` at least
    ``min_turn`` [m] long, runs closer than ``merge`` [m] merged (a wobbling by-eye turn; a U-turn's
    two quarter turns either side of its straight across the headland)."""
    hot = np.abs(curvature) > threshold
    edges = np.flatnonzero(np.diff(np.concatenate([[0], hot.astype(int), [0]])))
    runs = [[int(i), int(j) - 1] for i, j in zip(edges[::2], edges[1::2])]
    merged: list[list[int]] = []
    for r in runs:
        if merged and s[r[0]] - s[merged[-1][1]] < merge:
            merged[-1][1] = r[1]
        else:
            merged.append(r)
    return [(i, j) for i, j in merged if s[j] - s[i] >= min_turn]


def map_row_end(rows: list[np.ndarray], p: np.ndarray, entry: float, leaving: bool) -> tuple[np.ndarray, float]:
    """The pose (point (2,) [m], heading [rad]) ``entry`` beyond the end of the map's row centreline nearest to
    ``p``, heading out of the row (``leaving``) or into it. ``rows``: centrelines (M, 2), in ``p``'s frame."""
    ends = [(float(np.hypot(*(c[e] - p))), c, e) for c in rows for e in (0, -1)]
    _, c, e = min(ends, key=lambda x: x[0])
    tail = c[-3:] if e == -1 else c[2::-1]  # the row's last samples, toward the end
    out = tail[-1] - tail[0]
    out = out / np.hypot(*out)
    q = c[e] + entry * out
    h = out if leaving else -out
    return q, math.atan2(h[1], h[0])


def _route_arc_turn(xy: np.ndarray, i: int, j: int, p0: np.ndarray, yaw0: float, t0: np.ndarray, p1: np.ndarray, yaw1: float,
                    t1: np.ndarray, cfg: HeadlandConfig, kappa_max: float, sigma_max: float,
                    rows: list[np.ndarray] | None = None) -> tuple[np.ndarray, Turn, int, int]:
    """:func:`plan_arc_turn` between the row ends ``p0`` and ``p1`` (moved onto one row-end line with
    ``row_end = 'turn_mean'``, taken from the map's centrelines ``rows`` with 'map'), the points that replace the
    recording (the turn; with 'map' also the straight joins to it) and the recorded samples they replace:
    ``xy[i' .. j']``, every sample from where the replacement starts to where it ends."""
    join_a = join_b = np.zeros((0, 2))
    if cfg.row_end == "map":
        if not rows:
            raise ValueError("headland.row_end = 'map' needs the planting map's row centrelines (the episode's field)")
        p0, yaw0 = map_row_end(rows, p0, cfg.entry, leaving=True)
        p1, yaw1 = map_row_end(rows, p1, cfg.entry, leaving=False)
        t0 = np.array([math.cos(yaw0), math.sin(yaw0)])
        t1 = np.array([math.cos(yaw1), math.sin(yaw1)])
    elif cfg.row_end == "turn_mean":  # the line halfway between where the recording starts and stops turning
        u1 = float((p1 - p0) @ t0)
        p0 = p0 + 0.5 * u1 * t0
        c = float(t1 @ t0)
        p1 = p1 - (0.5 * u1 / c) * t1 if abs(c) > 0.5 else p1
    radius = cfg.radius if cfg.radius is not None else 1.0 / kappa_max
    turn = plan_arc_turn(np.array([*p0, yaw0]), np.array([*p1, yaw1]), radius, kappa_max, sigma_max, cfg.resolution)
    # the recording is replaced from where the turn starts (half a ramp before the recording turns, or more;
    # with the map, 'blend' metres before that, joined by a straight line onto the map's row line) ...
    back = cfg.blend if cfg.row_end == "map" else 0.0
    reach = 800  # samples searched either side (metres of row at the recording's resolution)
    lo = max(0, i - reach)
    past = np.flatnonzero((xy[lo:i] - turn.xy[0]) @ t0 >= -cfg.resolution - back)  # the row's last samples, at or past the start
    i_new = lo + int(past[0]) if len(past) else i
    # ... to where it ends (the next row's first samples short of the turn's end are dropped too)
    hi = min(len(xy), j + 1 + reach)
    beyond = np.flatnonzero((xy[j + 1 : hi] - turn.xy[-1]) @ t1 > cfg.resolution + back)
    j_new = j + int(beyond[0]) if len(beyond) else j
    if back > 0.0:
        join_a = _straight(xy[i_new - 1], turn.xy[0], cfg.resolution)
        join_b = _straight(turn.xy[-1], xy[min(j_new + 1, len(xy) - 1)], cfg.resolution)
    return np.vstack([join_a, turn.xy, join_b]), turn, i_new, j_new


def _straight(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """Points strictly between ``a`` and ``b`` every ~``resolution`` [m]."""
    n = max(int(math.ceil(float(np.hypot(*(b - a))) / resolution)), 1)
    u = np.linspace(0.0, 1.0, n + 1)[1:-1]
    return a[None, :] + u[:, None] * (b - a)[None, :]


def _heading_change(xy: np.ndarray, s: np.ndarray, i: int, j: int, fit: float) -> float:
    """|heading change| [rad] between the row lines fitted before sample i and after sample j (0 if too few samples)."""
    before = (s >= s[i] - fit) & (s <= s[i])
    after = (s >= s[j]) & (s <= s[j] + fit)
    if before.sum() < 5 or after.sum() < 5:
        return 0.0
    return abs(float(wrap_angle(_row_line(xy[after])[1] - _row_line(xy[before])[1])))


def _join_quarter_turns(spans: list[tuple[int, int]], xy: np.ndarray, s: np.ndarray, cfg: HeadlandConfig) -> list[tuple[int, int]]:
    """Join a curving stretch that is no headland turn by itself (it turns less than ``min_turn_deg``) with the
    next one when that starts within ``merge_gap`` [m] and the two together are one: a U-turn's two quarter turns
    either side of its straight across the headland (a coverage route's long return turn)."""
    if cfg.merge_gap <= 1.0:
        return spans
    least = cfg.min_turn_deg * math.pi / 180.0
    out: list[tuple[int, int]] = []
    k = 0
    while k < len(spans):
        i, j = spans[k]
        if (k + 1 < len(spans) and _heading_change(xy, s, i, j, cfg.row_fit_length) < least
                and s[spans[k + 1][0]] - s[j] < cfg.merge_gap
                and _heading_change(xy, s, i, spans[k + 1][1], cfg.row_fit_length) >= least):
            out.append((i, spans[k + 1][1]))
            k += 2
        else:
            out.append((i, j))
            k += 1
    return out


def replan_turns(xy: np.ndarray, s: np.ndarray, curvature: np.ndarray, cfg: HeadlandConfig, kappa_max: float,
                 sigma_max: float, rows: list[np.ndarray] | None = None) -> tuple[np.ndarray, list[Turn]]:
    """A recorded path (samples ``xy`` (N, 2) at arc length ``s``, curvature ``curvature``) with each turn
    replaced by a planned one between the row lines fitted to the recorded rows either side (with
    ``row_end = 'map'``: between the ends of the map's row centrelines ``rows``, (M, 2) each, same frame).

    Returns the new points (the rows' recorded samples, the turns' planned ones) and the turns."""
    spans = _join_quarter_turns(turn_spans(s, curvature, cfg.turn_curvature), xy, s, cfg)
    parts, turns, k = [], [], 0
    for i, j in spans:
        before = (s >= s[i] - cfg.row_fit_length) & (s <= s[i])
        after = (s >= s[j]) & (s <= s[j] + cfg.row_fit_length)
        if before.sum() < 5 or after.sum() < 5:
            continue
        c0, yaw0 = _row_line(xy[before])
        c1, yaw1 = _row_line(xy[after])
        if abs(wrap_angle(yaw1 - yaw0)) < cfg.min_turn_deg * math.pi / 180.0:
            continue  # a wobble of the by-eye recording inside a row, not a headland turn: kept as recorded
        t0 = np.array([math.cos(yaw0), math.sin(yaw0)])
        t1 = np.array([math.cos(yaw1), math.sin(yaw1)])
        # the row end: the recorded turn's start projected on the row line; the next start likewise
        p0 = c0 + float((xy[i] - c0) @ t0) * t0
        p1 = c1 + float((xy[j] - c1) @ t1) * t1
        if cfg.shape == "route_arcs":
            points, turn, i, j = _route_arc_turn(xy, i, j, p0, yaw0, t0, p1, yaw1, t1, cfg, kappa_max, sigma_max, rows)
            i = max(i, k)
        else:
            hint = None
            if cfg.shape == "recorded_apex":  # the recorded turn's point deepest into the headland
                hint = xy[i + int(np.argmax((xy[i : j + 1] - p0) @ t0))]
            turn = plan_turn(np.array([*p0, yaw0]), np.array([*p1, yaw1]), kappa_max, sigma_max, cfg.max_depth, cfg.resolution,
                             apex_hint=hint)
            points = turn.xy
        parts.append(xy[k:i])
        parts.append(points)
        turns.append(turn)
        k = j + 1
    parts.append(xy[k:])
    return np.vstack([p for p in parts if len(p)]), turns
