"""Compiled (numba) kernels of the EKF's 20 Hz path: predict + the tick's direct observations, and a GPS fix.

The same equations as :class:`optnav.estimation.ekf.EKF` (its module doc), on the filter's own
``x`` (6,) and ``P`` (6, 6) float64 arrays, in place:

* :func:`predict_and_fuse`: the prediction over ``dt`` [s], then each active direct
  observation of one state (odometry v and ω, the IMUs' ω, ψ, a) as a gated scalar update,
  in the reference's order. The scalar updates are the reference's arithmetic element for
  element (so they agree to the bit); the prediction's F P Fᵀ is summed in loop order, not
  BLAS's, so it agrees to round-off.
* :func:`update_position`: a gated position fix of an antenna at (``antenna_x``, ``antenna_y``) [m]
  from the rear axle in the body's ground plane (a tilted mast's lever arm enters as that point;
  2 × 2 innovation covariance inverted in closed form, Joseph-form covariance).
* the heading-bias state (``heading_bias.enabled``: a 7th state b in the global filter): the
  kernels work on any state size; a compass slot of a filter with ``bias`` ≥ 0 observes ψ + b as
  :meth:`EKF.update_compass` does (the general update, Joseph form), to round-off.

Why numba: the tick is ~8 small updates on 6 × 6 arrays; in NumPy each costs a few µs of call
overhead (≈ 100 µs a tick for both filters), compiled the whole tick is ≈ 1 µs plus one call
(``optnav bench episode`` measures both side by side). ``cache=True``: compiled once per machine.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from optnav.estimation import motion

X, Y, YAW, V, W, A = 0, 1, 2, 3, 4, 5
N = 6
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    """(−π, π], exactly as :func:`optnav.geometry.wrap_angle` (fmod, then one exact correction)."""
    r = np.fmod(a, _TWO_PI)  # exact, as math.fmod (which numba lacks)
    if r > math.pi:
        return r - _TWO_PI
    if r <= -math.pi:
        return r + _TWO_PI
    return r


@njit(cache=True)
def _congruence(M: np.ndarray, P: np.ndarray) -> None:
    """P ← M P Mᵀ in place (n × n), skipping M's zeros (F and I − KH are sparse)."""
    n = P.shape[0]
    MP = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            m = M[i, k]
            if m != 0.0:
                for j in range(n):
                    MP[i, j] += m * P[k, j]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += MP[i, k] * M[j, k]
            P[i, j] = acc


_advance = njit(cache=True, inline="always")(motion.advance)  # the reference's motion model, compiled


@njit(cache=True)
def _predict(x: np.ndarray, P: np.ndarray, q2: np.ndarray, dt: float) -> None:
    n = x.shape[0]
    F = np.eye(n)
    _advance(x, F, dt)
    x[YAW] = _wrap(x[YAW])
    _congruence(F, P)
    for i in range(n):
        P[i, i] += q2[i] * dt


@njit(cache=True)
def _compass_with_bias(x: np.ndarray, P: np.ndarray, z: float, sigma: float, gate: float, bias: int) -> bool:
    """A compass reading z [rad] observing ψ + b (b = x[bias]): :meth:`EKF.update` with
    H = e_ψ + e_b, as :meth:`EKF.update_compass` does with the bias state. Returns accepted."""
    n = x.shape[0]
    nu = _wrap(z - x[YAW] - x[bias])
    r = sigma * sigma
    S = (P[YAW, YAW] + P[bias, YAW]) + (P[YAW, bias] + P[bias, bias]) + r
    if S == 0.0 or not math.isfinite(S):
        return False
    s_inv = 1.0 / S
    d = math.sqrt(max(nu * s_inv * nu, 0.0))
    if not math.isfinite(d) or d > gate:
        return False
    K = np.empty(n)
    for a in range(n):
        K[a] = (P[a, YAW] + P[a, bias]) * s_inv
    for a in range(n):
        x[a] += K[a] * nu
    x[YAW] = _wrap(x[YAW])
    IKH = np.eye(n)
    for a in range(n):
        IKH[a, YAW] -= K[a]
        IKH[a, bias] -= K[a]
    _congruence(IKH, P)
    for a in range(n):
        for b in range(n):
            P[a, b] += K[a] * r * K[b]
    return True


SLOT_IDX, SLOT_SIGMA, SLOT_GATE, SLOT_IMU, SLOT_ON = range(5)  # columns of the slot table
ODOMETRY, IMU1, IMU2 = 1, 2, 4  # bits of ``present``: which readings arrived this tick
_SLOT_GROUP = (ODOMETRY, ODOMETRY, IMU1, IMU1, IMU1, IMU2, IMU2, IMU2)


@njit(cache=True)
def predict_and_fuse(
    x: np.ndarray, P: np.ndarray, q2: np.ndarray, dt: float, slots: np.ndarray, z: np.ndarray, present: int, bias: int = -1,
) -> tuple[int, int, int]:
    """Predict over ``dt`` (skipped when ≤ 0), then fuse the tick's direct observations.

    ``slots`` (8, 5): per slot (odometry v, ω; IMU 1 ω, ψ, a; IMU 2 ω, ψ, a) the state index,
    the std, the Mahalanobis gate, whether it is an IMU's and whether it is fused at all;
    ``z`` (8,) the values; ``present`` the bits of the readings that arrived (an IMU value that
    is not finite is skipped, as the reference does; odometry is fused as it comes). The yaw
    is wrapped after each reference ``update_state`` call (odometry v and ω are one call).
    ``bias`` ≥ 0: the index of the compass-bias state, which the heading slots then observe too.
    Returns (accepted, rejected, rejected IMU slots)."""
    n = x.shape[0]
    if dt > 0.0:
        _predict(x, P, q2, dt)
    acc = 0
    rej = 0
    rej_imu = 0
    row = np.empty(n)
    for k in range(slots.shape[0]):
        if slots[k, SLOT_ON] == 0.0 or not (present & _SLOT_GROUP[k]):
            continue
        imu = slots[k, SLOT_IMU] != 0.0
        if imu and not math.isfinite(z[k]):
            continue
        i = int(slots[k, SLOT_IDX])
        if i == YAW and bias >= 0:
            if _compass_with_bias(x, P, z[k], slots[k, SLOT_SIGMA], slots[k, SLOT_GATE], bias):
                acc += 1
            else:
                rej += 1
                rej_imu += 1
            continue
        nu = z[k] - x[i]
        if i == YAW:
            nu = _wrap(nu)
        si = slots[k, SLOT_SIGMA]
        S = P[i, i] + si * si
        d = abs(nu) / math.sqrt(S) if S > 0.0 else math.inf
        if not math.isfinite(d) or d > slots[k, SLOT_GATE]:
            rej += 1
            if imu:
                rej_imu += 1
        else:
            for j in range(n):
                row[j] = P[i, j]
            for a in range(n):
                Ka = P[a, i] / S
                x[a] += Ka * nu
                for b in range(n):
                    P[a, b] -= Ka * row[b]
            for a in range(n):  # P = (P + Pᵀ) · 0.5, as the reference's in-place pair
                for b in range(a + 1, n):
                    m = (P[a, b] + P[b, a]) * 0.5
                    P[a, b] = m
                    P[b, a] = m
            acc += 1
        if k != 0 or slots[1, SLOT_ON] == 0.0:  # not between odometry v and ω
            x[YAW] = _wrap(x[YAW])
    return acc, rej, rej_imu


@njit(cache=True)
def fuse_both(
    x1: np.ndarray, P1: np.ndarray, q1: np.ndarray, dt1: float,
    x2: np.ndarray, P2: np.ndarray, q2: np.ndarray, dt2: float,
    slots: np.ndarray, z: np.ndarray, present: int, bias2: int = -1,
) -> tuple[int, int, int, int, int]:
    """:func:`predict_and_fuse` for the local and the global filter in one call (one dispatch a
    tick; ``bias2``: the global filter's compass-bias state, −1 without): (accepted 1, rejected 1,
    accepted 2, rejected 2, rejected IMU slots of both)."""
    a1, r1, i1 = predict_and_fuse(x1, P1, q1, dt1, slots, z, present, -1)
    a2, r2, i2 = predict_and_fuse(x2, P2, q2, dt2, slots, z, present, bias2)
    return a1, r1, a2, r2, i1 + i2


@njit(cache=True)
def update_position(x: np.ndarray, P: np.ndarray, zx: float, zy: float, sigma: float, antenna_x: float, gate: float,
                    antenna_y: float = 0.0) -> tuple[bool, float]:
    """Fuse a position fix (zx, zy) [m] of std ``sigma`` [m] of the antenna at (``antenna_x``,
    ``antenna_y``) [m, body frame]: (accepted, Mahalanobis distance)."""
    n = x.shape[0]
    c, s = math.cos(x[YAW]), math.sin(x[YAW])
    ax, ay = antenna_x, antenna_y
    n0 = zx - (x[X] + ax * c - ay * s)
    n1 = zy - (x[Y] + ax * s + ay * c)
    h0 = -ax * s - ay * c  # H = [[1, 0, h0, 0, 0, 0], [0, 1, h1, 0, 0, 0]]
    h1 = ax * c - ay * s
    r = sigma * sigma
    # P Hᵀ (n × 2) and S = H P Hᵀ + R
    PH = np.empty((n, 2))
    for a in range(n):
        PH[a, 0] = P[a, X] + P[a, YAW] * h0
        PH[a, 1] = P[a, Y] + P[a, YAW] * h1
    s00 = PH[X, 0] + h0 * PH[YAW, 0] + r
    s01 = PH[X, 1] + h0 * PH[YAW, 1]
    s10 = PH[Y, 0] + h1 * PH[YAW, 0]
    s11 = PH[Y, 1] + h1 * PH[YAW, 1] + r
    det = s00 * s11 - s01 * s10
    if det == 0.0 or not math.isfinite(det):
        return False, math.inf
    i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
    m = n0 * (i00 * n0 + i01 * n1) + n1 * (i10 * n0 + i11 * n1)
    d = math.sqrt(max(m, 0.0))
    if not math.isfinite(d) or d > gate:
        return False, d
    K = np.empty((n, 2))
    for a in range(n):
        K[a, 0] = PH[a, 0] * i00 + PH[a, 1] * i10
        K[a, 1] = PH[a, 0] * i01 + PH[a, 1] * i11
    for a in range(n):
        x[a] += K[a, 0] * n0 + K[a, 1] * n1
    x[YAW] = _wrap(x[YAW])
    # Joseph form: (I − K H) P (I − K H)ᵀ + K R Kᵀ
    IKH = np.eye(n)
    for a in range(n):
        IKH[a, X] -= K[a, 0]
        IKH[a, Y] -= K[a, 1]
        IKH[a, YAW] -= K[a, 0] * h0 + K[a, 1] * h1
    _congruence(IKH, P)
    for a in range(n):
        for b in range(n):
            P[a, b] += r * (K[a, 0] * K[b, 0] + K[a, 1] * K[b, 1])
    return True, d


_IO_OUT = 18  # optnav.estimation.localizer.IO_OUT (a test holds the two equal)


@njit(cache=True)
def fused_fuse(state: np.ndarray, const: np.ndarray, io: np.ndarray) -> None:
    """One localiser tick of the 6-state filters (:data:`optnav.estimation.localizer.FUSED_LAYOUT`):
    :func:`fuse_both` on ``io``'s dt, slot values and present bits, then ``io``'s fix (if any) by
    :func:`update_position` on the global filter — the calls :meth:`Localizer.step` makes, in its order —
    with the counts written into ``io`` from ``IO_OUT``. For a caller's own compiled tick to call first."""
    x1 = state[0:6]
    P1 = state[6:42].reshape((6, 6))
    x2 = state[42:48]
    P2 = state[48:84].reshape((6, 6))
    q1 = const[0:6]
    q2 = const[6:12]
    slots = const[12:52].reshape((8, 5))
    z = io[3:11]
    present = int(io[2])
    a1, r1, i1 = predict_and_fuse(x1, P1, q1, io[0], slots, z, present, -1)
    a2, r2, i2 = predict_and_fuse(x2, P2, q2, io[1], slots, z, present, -1)
    o = _IO_OUT
    io[o] = a1
    io[o + 1] = r1
    io[o + 2] = a2
    io[o + 3] = r2
    io[o + 4] = i1 + i2
    io[o + 5] = io[11]
    io[o + 6] = 0.0
    io[o + 7] = x2[W]
    if io[11] != 0.0:
        io[11] = 0.0  # read: the next tick has no fix unless fused_begin writes one
        ok, _ = update_position(x2, P2, io[12], io[13], io[14], io[15], io[17], io[16])
        io[o + 6] = 1.0 if ok else 0.0

