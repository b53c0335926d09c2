"""Is a GPS recording fit to drive? Its jumps, gaps, low-quality stretches and stops, found
and judged before a path is fitted to it (:meth:`optnav.planners.GlobalPath.from_latlon`).

A recording is what a real receiver gave while the robot was driven along the route once:
RTK noise of a centimetre or two, but also multipath jumps (metres, for a second or so, not
flagged by the receiver), outages (no fix at all), RTK-float stretches (quality 5, offsets of
tens of centimetres) and stops. :func:`screen` works in UTM metres, in four steps:

1. **jumps** — a speed-plausibility filter, applied to whole stretches. A step between fixes
   i and j is plausible if ``|p_j − p_i| ≤ max_speed · (t_j − t_i) + jump_sigma · √(σ_i² + σ_j²)``
   (σ per fix from its quality: ``sigma_rtk`` for RTK fixed or unknown, ``sigma_float``,
   ``sigma_other``). The recording is cut at every implausible step into runs of mutually
   plausible fixes; the runs kept are the chain, in time order, with the most fixes in which
   each run follows plausibly from the one before (a longest-path dynamic programme over
   the runs, linking each to the 64 before it). A multipath jump is a run of a few fixes that
   neither its predecessor nor its successor can reach: rejected, however long, while the
   track on either side links up across it. Without timestamps (GPX, bare arrays) this step
   is skipped: a jump cannot be told from a gap without time.
2. **quality** — fixes whose NMEA quality is not in ``fix_qualities`` (RTK float, by default)
   are dropped where the spline can bridge the hole they leave (step 3's test), and kept,
   down-weighted, where it cannot (a float episode through a headland turn).
3. **gaps** — every hole between consecutive kept fixes longer than ``max_gap`` metres (or
   ``max_fix_interval`` seconds) is judged by how far a smooth bridge could be off: with
   chord c and α the larger angle between the chord and the track's heading either side
   (a principal-axis fit over ``max(bridge_window, c/2)`` of track), the circular arc that
   joins the ends with those headings sags ``c/2 · tan(α/2)`` from the chord. Above
   ``max_bridge_error`` the hole cannot be trusted — a turn, or a change of row, inside it —
   and the recording is refused with a :class:`~optnav.config.ConfigError` naming the hole.
   On a straight row a long hole sags by millimetres and is bridged; in a 1 m-radius turn a
   hole of ~0.6 m still is (the spline reproduces the arc within ~3 cm), one of ~1 m is not.
4. **stops** — stretches of at least ``stop_time`` seconds in which the track moved less
   than ``min_spacing`` are reported (they are harmless to the path: thinning drops them).

Everything found is a :class:`Stretch` (where: fix numbers as given, times, arc length along
the recording; how big), collected in a :class:`RecordingReport`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.config import ConfigError
from optnav.geometry import arc_length, wrap_angle

if TYPE_CHECKING:
    from optnav.planners.global_path import GlobalPathConfig

LINK_BACK = 64  # a run may follow any of the 64 runs before it (bounds the programme to O(64 n))
FIX_RTK, FIX_FLOAT = 4, 5


@dataclass(frozen=True)
class Stretch:
    """One finding in a recording. ``first``/``last``: fix numbers as given (0-based);
    ``t0``/``t1`` [s] (None without timestamps); ``s`` [m] arc length along the recording where
    it starts; ``size``: jump — its largest offset from the track [m], gap — its chord [m],
    float — its length [m], stop — its duration [s]; ``action``: what was done with it."""

    kind: str  # "jump" | "gap" | "float" | "stop"
    first: int
    last: int
    t0: float | None
    t1: float | None
    s: float
    size: float
    action: str  # "rejected" | "bridged" | "dropped" | "kept" | "refused" | "reported"
    detail: str = ""

    def where(self) -> str:
        timed = self.t0 is not None and self.t1 is not None
        if self.kind == "gap":  # first, last: the usable fixes either side of the hole
            t0, t1 = (f" (t = {self.t0:.1f} s)", f" (t = {self.t1:.1f} s)") if timed else ("", "")
            span = f"between fix {self.first}{t0} and fix {self.last}{t1}"
        else:
            span = f"at fixes {self.first}–{self.last}" + (f" (t = {self.t0:.1f} … {self.t1:.1f} s)" if timed else "")
        return f"{span}, {self.s:.1f} m along the recording"

    def describe(self) -> str:
        """One line: what, where, how big, and what was done."""
        what = {
            "jump": f"jump of {self.size:.2f} m",
            "gap": f"gap of {self.size:.2f} m",
            "float": f"low-quality stretch of {self.size:.2f} m",
            "stop": f"stop of {self.size:.1f} s",
        }[self.kind]
        tail = f": {self.detail}" if self.detail else ""
        return f"{what} {self.where()}, {self.action}{tail}"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class RecordingReport:
    """What :func:`screen` found: ``n_fixes`` given, ``n_used`` kept for the spline, the
    findings in recording order, and whether the recording had timestamps."""

    n_fixes: int
    n_used: int
    stretches: tuple[Stretch, ...]
    timed: bool

    def of_kind(self, kind: str) -> list[Stretch]:
        return [s for s in self.stretches if s.kind == kind]

    def summary(self) -> str:
        """One line, e.g. ``2 jumps rejected, 1 gap bridged (4.1 m), ...`` or ``clean``."""
        parts = []
        for kind, label in (("jump", "jump"), ("gap", "gap"), ("float", "low-quality stretch"), ("stop", "stop")):
            found = self.of_kind(kind)
            if found:
                acts = sorted({s.action for s in found})
                parts.append(f"{len(found)} {label}{'es' if label.endswith('ch') and len(found) > 1 else 's' if len(found) > 1 else ''} {'/'.join(acts)}")
        timed = "" if self.timed else " (no timestamps: jump test skipped)"
        return (", ".join(parts) if parts else "clean") + f"; {self.n_used} of {self.n_fixes} fixes used{timed}"

    def to_json(self) -> dict[str, Any]:
        return {
            "n_fixes": self.n_fixes,
            "n_used": self.n_used,
            "timed": self.timed,
            "summary": self.summary(),
            "stretches": [s.to_json() for s in self.stretches],
        }


# ----------------------------------------------------------------------------- steps


def _sigmas(q: np.ndarray, cfg: GlobalPathConfig) -> np.ndarray:
    """Per-fix std [m] from the NMEA quality (unknown, -1, counts as RTK fixed)."""
    return np.where((q == FIX_RTK) | (q < 0), cfg.sigma_rtk, np.where(q == FIX_FLOAT, cfg.sigma_float, cfg.sigma_other))


def _plausible(p: np.ndarray, t: np.ndarray, sig: np.ndarray, i, j, cfg: GlobalPathConfig):
    """Can the robot have gone from fix(es) i to j? (elementwise)"""
    d = np.hypot(*(p[j] - p[i]).T)
    return d <= cfg.max_speed * (t[j] - t[i]) + cfg.jump_sigma * np.hypot(sig[i], sig[j])


def _reject_jumps(p: np.ndarray, t: np.ndarray, sig: np.ndarray, cfg: GlobalPathConfig) -> np.ndarray:
    """Inlier mask: the best-supported chain of plausible runs (module doc, step 1)."""
    n = len(p)
    if n < 2:
        return np.ones(n, bool)
    ok = _plausible(p, t, sig, np.arange(n - 1), np.arange(1, n), cfg)
    cuts = np.flatnonzero(~ok) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [n]])  # run r is fixes starts[r] … ends[r] - 1
    if len(starts) == 1:
        return np.ones(n, bool)
    size = ends - starts
    best = size.astype(float)
    prev = np.full(len(starts), -1)
    for r in range(1, len(starts)):  # sequential by nature; one pass over the runs
        lo = max(0, r - LINK_BACK)
        cand = np.arange(lo, r)
        link = _plausible(p, t, sig, ends[cand] - 1, np.full(len(cand), starts[r]), cfg)
        if link.any():
            c = cand[link]
            k = c[np.argmax(best[c])]  # first of the best: deterministic
            best[r] = size[r] + best[k]
            prev[r] = k
    keep = np.zeros(n, bool)
    r = int(np.argmax(best))
    while r >= 0:
        keep[starts[r] : ends[r]] = True
        r = int(prev[r])
    return keep


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(int)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def _heading(p: np.ndarray, s: np.ndarray, k: int, side: int, window: float) -> float | None:
    """Track heading [rad] at kept fix k from the fixes within ``window`` m behind (side −1)
    or ahead (+1) of it: principal axis, oriented along travel; None with fewer than 2 fixes."""
    sel = (s <= s[k]) & (s >= s[k] - window) if side < 0 else (s >= s[k]) & (s <= s[k] + window)
    q = p[sel]
    if len(q) < 2:
        return None
    d = q - q.mean(axis=0)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    v = vt[0]
    if v @ (q[-1] - q[0]) < 0:
        v = -v
    return math.atan2(v[1], v[0])


def bridge_error(p: np.ndarray, s: np.ndarray, a: int, b: int, cfg: GlobalPathConfig) -> tuple[float, float]:
    """(sag [m], α [rad]) of the hole between kept fixes a and b (module doc, step 3)."""
    chord = p[b] - p[a]
    c = float(np.hypot(*chord))
    phi = math.atan2(chord[1], chord[0])
    w = max(cfg.bridge_window, 0.5 * c)
    angles = []
    for k, side in ((a, -1), (b, 1)):
        h = _heading(p, s, k, side, w)
        if h is not None:
            angles.append(abs(wrap_angle(phi - h)))
    alpha = max(angles) if angles else 0.0
    return 0.5 * c * math.tan(min(alpha, 0.49 * math.pi) / 2.0), alpha


def _offsets(p: np.ndarray, t: np.ndarray, inlier: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Distance [m] of fixes ``idx`` from the inlier track interpolated at their times."""
    ti, pi = t[inlier], p[inlier]
    ex = np.interp(t[idx], ti, pi[:, 0])
    ey = np.interp(t[idx], ti, pi[:, 1])
    return np.hypot(p[idx, 0] - ex, p[idx, 1] - ey)


def screen(
    utm: np.ndarray, q: np.ndarray, t: np.ndarray | None, number: np.ndarray, cfg: GlobalPathConfig, what: str
) -> tuple[np.ndarray, RecordingReport]:
    """Which of the (M, 2) UTM fixes [m] the spline may use, and what was found (module doc).

    ``q`` (M,) NMEA qualities (-1 unknown), ``t`` (M,) times [s] or None, ``number`` (M,) each
    fix's number in the recording as given (for the report). Raises ConfigError, one line
    naming the stretch, for a hole that no spline can be trusted across, or for time running
    backwards.
    """
    m = len(utm)
    timed = t is not None
    if timed:
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0])
            raise ConfigError(
                f"{what}: time runs backwards from fix {int(number[i])} (t = {t[i]:.3f} s) to fix {int(number[i + 1])} "
                f"(t = {t[i + 1]:.3f} s); a recording must be in time order"
            )
    sig = _sigmas(q, cfg)
    stretches: list[Stretch] = []
    inlier = _reject_jumps(utm, t, sig, cfg) if timed else np.ones(m, bool)
    # arc length along the track the jumps left (a rejected fix gets its neighbours' value)
    s_all = np.interp(np.arange(m), np.flatnonzero(inlier), arc_length(utm[inlier]))

    def stretch(kind, i0, i1, size, action, detail="") -> Stretch:
        return Stretch(kind, int(number[i0]), int(number[i1]), float(t[i0]) if timed else None,
                       float(t[i1]) if timed else None, float(s_all[i0]), float(size), action, detail)

    # 1. jumps
    for i0, i1 in _runs(~inlier):
        off = _offsets(utm, t, inlier, np.arange(i0, i1 + 1))
        stretches.append(stretch("jump", i0, i1, off.max(), "rejected",
                                 f"{i1 - i0 + 1} fix(es) that the track either side cannot reach at ≤ {cfg.max_speed:g} m/s"))

    # 2. quality: drop lower-quality fixes where the hole they leave can be bridged
    accepted = inlier & ((q < 0) | np.isin(q, [float(c) for c in cfg.fix_qualities]))
    if not accepted.any():
        raise ConfigError(
            f"{what}: none of the {m} fixes has a fix_quality in {tuple(cfg.fix_qualities)} "
            "(set navigation.path.fix_qualities to accept others)"
        )
    low = inlier & ~accepted
    idx = np.flatnonzero(accepted)
    s_acc = arc_length(utm[idx]) if len(idx) > 1 else np.zeros(len(idx))
    for i0, i1 in _runs(low):
        k = np.searchsorted(idx, i0)  # accepted fixes idx[k-1] … idx[k] around the stretch
        length = float(s_all[i1] - s_all[i0])
        if k == 0 or k == len(idx):
            stretches.append(stretch("float", i0, i1, length, "dropped", "at an end of the recording"))
            continue
        c = float(np.hypot(*(utm[idx[k]] - utm[idx[k - 1]])))
        sag, alpha = bridge_error(utm[idx], s_acc, k - 1, k, cfg) if c > cfg.max_gap else (0.0, 0.0)
        if sag > cfg.max_bridge_error:
            accepted[i0 : i1 + 1] = True
            stretches.append(stretch("float", i0, i1, length, "kept",
                                     f"down-weighted: a spline across its {c:.2f} m hole could be off by {sag:.2f} m"))
        else:
            stretches.append(stretch("float", i0, i1, length, "dropped", "bridged from the fixes either side"))

    # 3. gaps between the fixes the spline will use
    idx = np.flatnonzero(accepted)
    p, s_used = utm[idx], (arc_length(utm[idx]) if len(idx) > 1 else np.zeros(len(idx)))
    refused: list[Stretch] = []
    if len(idx) > 1:
        chord = np.hypot(*np.diff(p, axis=0).T)
        dt = np.diff(t[idx]) if timed else np.zeros(len(idx) - 1)
        for k in np.flatnonzero((chord > cfg.max_gap) | (dt > cfg.max_fix_interval)):
            a, b = int(idx[k]), int(idx[k + 1])
            sag, alpha = bridge_error(p, s_used, int(k), int(k) + 1, cfg)
            dur = f", {dt[k]:.1f} s without a usable fix" if timed else ""
            if sag > cfg.max_bridge_error:
                g = stretch("gap", a, b, chord[k], "refused",
                            f"the track either side meets it at up to {math.degrees(alpha):.0f}°{dur}: a spline across it could be off by "
                            f"{sag:.2f} m (navigation.path.max_bridge_error = {cfg.max_bridge_error:g} m)")
                refused.append(g)
            else:
                g = stretch("gap", a, b, chord[k], "bridged", f"the track runs straight through it (within {math.degrees(alpha):.0f}°){dur}")
            stretches.append(g)
    if refused:
        more = f" (and {len(refused) - 1} more)" if len(refused) > 1 else ""
        raise ConfigError(f"{what}: cannot be trusted: {refused[0].describe()}{more}; re-record that stretch")

    # 4. stops
    if timed and len(idx) > 1:
        k0 = 0
        for k in range(1, len(idx) + 1):  # sequential: a stop ends where the track leaves its first fix
            if k == len(idx) or np.hypot(*(p[k] - p[k0])) >= max(cfg.min_spacing, 1e-9):
                if t[idx[k - 1]] - t[idx[k0]] >= cfg.stop_time:
                    stretches.append(stretch("stop", int(idx[k0]), int(idx[k - 1]), t[idx[k - 1]] - t[idx[k0]], "reported",
                                             "the recording stood still (stationary fixes are dropped)"))
                k0 = k
    stretches.sort(key=lambda x: (x.first, x.kind))
    return accepted, RecordingReport(n_fixes=m, n_used=int(accepted.sum()), stretches=tuple(stretches), timed=timed)
