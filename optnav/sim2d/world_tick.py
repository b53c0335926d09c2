"""The world's control tick, written once: the servo, tyre, motor and slope force code.

Plain Python on flat float buffers, so that it runs as is in the reference backend
(``physics.backend = "python"``: :class:`~optnav.sim2d.world.World` calls these functions on
``array.array`` buffers, Python floats throughout) and compiled in the default one
(``physics.backend = "numba"``: :mod:`optnav.sim2d.world_kernels` jits these very functions and
calls them on NumPy arrays): one law, two speeds, the same IEEE operations in the same order, so
the same numbers to the last bit (``tests/sim2d/test_world_kernels.py``). The model is
:mod:`optnav.sim2d.world`'s module doc. Both functions are leaves (they call nothing of their
own), which is what lets numba jit them unchanged.

Buffers (float64, SI units):

* ``K`` (:data:`K_SIZE`,): the world's constants (:func:`constants`);
* ``T`` (:data:`T_SIZE`,): the tick's inputs, written by :func:`begin_tick`, and the substep's
  per-wheel scratch;
* ``S`` (:data:`S_SIZE`,): the state carried across substeps and ticks: servo and wheel angles
  [rad], the linkage play, the rear wheels' rotation [rad] and the four rim speeds [m/s];
* ``G`` (16,): the ground under the wheels RL, RR, FL, FR, four values each: (crr, ∂h/∂x, ∂h/∂y, h)
  (:func:`optnav.sim2d.footprint.sample`); ``MU`` (4,): the tyre–ground friction there.

Wheels are indexed 0..3 = RL, RR, FL, FR everywhere.
"""

from __future__ import annotations

import math
from typing import Any

# K: constants of one world (the order of World._k, then the flags)
(K_NSUB, K_M, K_INERTIA, K_A, K_B, K_HW, K_MWR, K_MWF, K_NWR, K_NWF, K_MOTOR, K_BEMF, K_CX, K_CALPHA, K_VMIN,
 K_MU, K_RADIUS, K_MAX_STEER, K_TAU, K_MAX_RATE, K_SLOPES, K_LOOSE, K_LINKAGE, K_HALF_PLAY, K_OFFSET) = range(25)
K_SIZE = 25
# T: the tick's inputs (begin_tick); per wheel RL, RR, FL, FR: friction limit FM, rolling resistance RR,
# slope force (SX, SY) [body frame]; then the substep's per-wheel longitudinal force FL and traction FX
(T_H, T_LAG, T_MAXD, T_TARGET, T_F0, T_MWRH, T_MWFH, T_FYLR, T_FYLF, T_FMRL, T_FMRR, T_FMFL, T_FMFR,
 T_RRRL, T_RRRR, T_RRFL, T_RRFR, T_SXRL, T_SYRL, T_SXRR, T_SYRR, T_SXFL, T_SYFL, T_SXFR, T_SYFR,
 T_SLX, T_SLY, T_SLM, T_PVX0, T_PVY0) = range(30)
T_FL = 30  # (4,) total longitudinal force of each wheel [N]
T_FX = 34  # (4,) its tyre traction force [N]
T_SIZE = 38
# S: state across substeps; S_WRL..S_WFR: the four rim speeds
S_SERVO, S_PLAY, S_STEER, S_WL, S_WR, S_WRL, S_WRR, S_WFL, S_WFR = range(9)
S_SIZE = 9


def constants(k: tuple, slopes: bool, loose: bool, linkage: bool, half_play: float, offset: float) -> list[float]:
    """``K``'s values from the world's ``_k`` tuple (same order) and its flags."""
    return [*(float(v) for v in k), float(slopes), float(loose), float(linkage), float(half_play), float(offset)]


def begin_tick(K: Any, G: Any, MU: Any, T: Any, motor: float, steer_cmd: float, dt: float,
               lag: float, yaw0: float, vx0: float, vy0: float, r0: float) -> None:
    """The tick's set-points, friction limits, rolling resistance and slope forces into ``T``, for
    motor command ``motor`` (clipped to [−1, 1]), steering set-point ``steer_cmd`` [rad] (clamped to
    ±max_steer), tick ``dt`` [s], servo lag factor ``lag`` over a substep, and the body's yaw [rad],
    CoM velocity (vx0, vy0) [m/s, world] and yaw rate r0 [rad/s] at the tick's start. The ground
    ``G`` (and, on loose soil, ``MU``) was sampled at the end of the previous tick."""
    n_sub = K[K_NSUB]
    m_wr, m_wf, n_wr, n_wf = K[K_MWR], K[K_MWF], K[K_NWR], K[K_NWF]
    motor_force, mu = K[K_MOTOR], K[K_MU]
    max_steer, max_rate = K[K_MAX_STEER], K[K_MAX_RATE]
    a = K[K_A]
    h = dt / n_sub
    inv_h = 1.0 / h
    T[T_H] = h
    T[T_LAG] = lag
    T[T_MAXD] = max_rate * h
    T[T_TARGET] = max_steer if steer_cmd > max_steer else (-max_steer if steer_cmd < -max_steer else steer_cmd)
    T[T_F0] = motor_force * (1.0 if motor > 1.0 else (-1.0 if motor < -1.0 else motor)) / 4.0
    T[T_MWRH] = m_wr * inv_h  # wheel masses over the substep [kg/s]
    T[T_MWFH] = m_wf * inv_h
    fmax_wr = mu * n_wr  # friction limits of a rear / front wheel [N]
    fmax_wf = mu * n_wf
    if K[K_LOOSE] != 0.0:  # loose-soil patches: each wheel its own friction limit
        fm_rl, fm_rr, fm_fl, fm_fr = MU[0] * n_wr, MU[1] * n_wr, MU[2] * n_wf, MU[3] * n_wf
        T[T_FYLR], T[T_FYLF] = fm_rl + fm_rr, fm_fl + fm_fr
    else:
        fm_rl = fm_rr = fmax_wr
        fm_fl = fm_fr = fmax_wf
        T[T_FYLR], T[T_FYLF] = 2.0 * fmax_wr, 2.0 * fmax_wf  # per axle
    T[T_FMRL], T[T_FMRR], T[T_FMFL], T[T_FMFR] = fm_rl, fm_rr, fm_fl, fm_fr
    c0, s0 = math.cos(yaw0), math.sin(yaw0)
    T[T_PVX0] = vx0 + r0 * a * s0  # rear-axle point velocity, world
    T[T_PVY0] = vy0 - r0 * a * c0
    T[T_RRRL], T[T_RRRR], T[T_RRFL], T[T_RRFR] = G[0] * n_wr, G[4] * n_wr, G[8] * n_wf, G[12] * n_wf
    if K[K_SLOPES] != 0.0:  # gravity along the slope, −N ∇h, rotated into the body frame at yaw0
        gx_rl, gy_rl, gx_rr, gy_rr = G[1], G[2], G[5], G[6]
        gx_fl, gy_fl, gx_fr, gy_fr = G[9], G[10], G[13], G[14]
        sx_rl = -n_wr * (c0 * gx_rl + s0 * gy_rl)
        sy_rl = -n_wr * (-s0 * gx_rl + c0 * gy_rl)
        sx_rr = -n_wr * (c0 * gx_rr + s0 * gy_rr)
        sy_rr = -n_wr * (-s0 * gx_rr + c0 * gy_rr)
        sx_fl = -n_wf * (c0 * gx_fl + s0 * gy_fl)
        sy_fl = -n_wf * (-s0 * gx_fl + c0 * gy_fl)
        sx_fr = -n_wf * (c0 * gx_fr + s0 * gy_fr)
        sy_fr = -n_wf * (-s0 * gx_fr + c0 * gy_fr)
        b, hw = K[K_B], K[K_HW]
        T[T_SLX] = sx_rl + sx_rr + sx_fl + sx_fr
        T[T_SLY] = sy_rl + sy_rr + sy_fl + sy_fr
        T[T_SLM] = -a * (sy_rl + sy_rr) + b * (sy_fl + sy_fr) - hw * (sx_rl - sx_rr + sx_fl - sx_fr)
    else:
        sx_rl = sy_rl = sx_rr = sy_rr = sx_fl = sy_fl = sx_fr = sy_fr = 0.0
        T[T_SLX] = T[T_SLY] = T[T_SLM] = 0.0
    T[T_SXRL], T[T_SYRL], T[T_SXRR], T[T_SYRR] = sx_rl, sy_rl, sx_rr, sy_rr
    T[T_SXFL], T[T_SYFL], T[T_SXFR], T[T_SYFR] = sx_fl, sy_fl, sx_fr, sy_fr


def substep(K: Any, T: Any, S: Any, yaw: float, vxw: float, vyw: float, r: float) -> tuple[float, float, float]:
    """One substep's servo, tyre and motor forces for a body at yaw [rad] with CoM velocity
    (vxw, vyw) [m/s, world] and yaw rate r [rad/s]: the world-frame force (x, y) [N] and the
    torque [N m] to apply before the pymunk step; advances ``S`` (servo, wheels)."""
    m, inertia, a, b, hw = K[K_M], K[K_INERTIA], K[K_A], K[K_B], K[K_HW]
    cx, c_alpha, vmin, bemf = K[K_CX], K[K_CALPHA], K[K_VMIN], K[K_BEMF]
    h = T[T_H]
    f0 = T[T_F0]
    d = (T[T_TARGET] - S[S_SERVO]) * T[T_LAG]  # first-order lag, rate-limited
    max_dstep = T[T_MAXD]
    servo = S[S_SERVO] + (max_dstep if d > max_dstep else (-max_dstep if d < -max_dstep else d))
    S[S_SERVO] = servo
    if K[K_LINKAGE] != 0.0:  # the wheels move once the servo has taken up the play
        play, half_play = S[S_PLAY], K[K_HALF_PLAY]
        gap = servo - play
        play = servo - half_play if gap > half_play else (servo + half_play if gap < -half_play else play)
        S[S_PLAY] = play
        steer = play + K[K_OFFSET]
    else:
        steer = servo
    S[S_STEER] = steer
    cd = math.cos(steer)
    sd = math.sin(steer)

    c = math.cos(yaw)
    s = math.sin(yaw)
    u = c * vxw + s * vyw  # CoM velocity, body frame
    v = -s * vxw + c * vyw

    # longitudinal: wheels at (-a, ±hw) and (b, ±hw); front ones along the steer angle
    ul_left = u - r * hw
    ul_right = u + r * hw
    v_front = v + r * b
    for k in range(4):  # RL, RR, FL, FR
        ul = ul_left if k % 2 == 0 else ul_right  # contact speed along the wheel
        g_long = T[T_SXRL + 2 * k]  # gravity along it
        mw_h = T[T_MWRH]
        if k >= 2:
            ul = cd * ul + sd * v_front
            g_long = cd * g_long + sd * T[T_SYRL + 2 * k]
            mw_h = T[T_MWFH]
        rr, fmax_w = T[T_RRRL + k], T[T_FMRL + k]
        # DC motor + tyre slip + Coulomb rolling resistance: total longitudinal force, traction, rim speed
        kx = cx / (ul if ul > vmin else (-ul if -ul > vmin else vmin))
        if bemf > 0.0:
            w = (f0 + kx * ul) / (bemf + kx)  # motor force = tyre force
            fx = kx * (w - ul)
            if fx > fmax_w or fx < -fmax_w:  # beyond the friction limit: the wheel slips at it
                fx = fmax_w if fx > 0.0 else -fmax_w
                w = (f0 - fx) / bemf
        else:
            fx = f0 if -fmax_w <= f0 <= fmax_w else (fmax_w if f0 > 0.0 else -fmax_w)
            w = ul + fx / kx
        need = -(fx + g_long + mw_h * ul)  # force that would stop the wheel this substep
        if -rr <= need <= rr:  # rolling resistance holds the wheel: it stands still
            T[T_FL + k] = fx + need
            w = 0.0
        else:
            T[T_FL + k] = fx + (rr if need > 0.0 else -rr)
        T[T_FX + k] = fx
        S[S_WRL + k] = w
    fl_rl, fl_rr, fl_fl, fl_fr = T[T_FL], T[T_FL + 1], T[T_FL + 2], T[T_FL + 3]
    fl_f = fl_fl + fl_fr
    fx_b = fl_rl + fl_rr + cd * fl_f + T[T_SLX]
    fy_b = sd * fl_f + T[T_SLY]
    mz = hw * (fl_rr - fl_rl + cd * (fl_fr - fl_fl)) + b * sd * fl_f + T[T_SLM]

    # lateral slip of the axles, implicit in (v, r) over the substep
    uf = cd * u + sd * v_front
    kr = c_alpha / (u if u > vmin else (-u if -u > vmin else vmin))
    kf = c_alpha / (uf if uf > vmin else (-uf if -uf > vmin else vmin))
    kfc = kf * cd * cd
    a11 = m + h * (kfc + kr)
    a12 = h * (m * u + kfc * b - kr * a)
    a21 = h * (kfc * b - kr * a)
    a22 = inertia + h * (kfc * b * b + kr * a * a)
    q1 = m * v + h * (kf * cd * sd * u + fy_b)
    q2 = inertia * r + h * (kf * b * cd * sd * u + mz)
    det = a11 * a22 - a12 * a21
    v1 = (q1 * a22 - a12 * q2) / det
    r1 = (a11 * q2 - a21 * q1) / det
    fyf = -kf * (cd * (v1 + b * r1) - sd * u)
    fyr = -kr * (v1 - a * r1)
    # friction circle of each axle: |F_y| ≤ √((μN)² − F_x²), 0 when traction takes it all
    fx_f, fx_r = T[T_FX + 2] + T[T_FX + 3], T[T_FX] + T[T_FX + 1]
    lim = T[T_FYLF] * T[T_FYLF] - fx_f * fx_f
    lim = math.sqrt(lim) if lim > 0.0 else 0.0
    fyf = lim if fyf > lim else (-lim if fyf < -lim else fyf)
    lim = T[T_FYLR] * T[T_FYLR] - fx_r * fx_r
    lim = math.sqrt(lim) if lim > 0.0 else 0.0
    fyr = lim if fyr > lim else (-lim if fyr < -lim else fyr)
    fx_b -= sd * fyf
    fy_b += cd * fyf + fyr
    mz += b * cd * fyf - a * fyr

    radius = K[K_RADIUS]
    S[S_WL] += S[S_WRL] * h / radius
    S[S_WR] += S[S_WRR] * h / radius
    return c * fx_b - s * fy_b, s * fx_b + c * fy_b, mz
