"""Compiled (numba) kernels of the world's control tick (``physics.backend = "numba"``, the default).

The reference's own functions, jitted: the force code of :mod:`optnav.sim2d.world_tick` and the
ground lookup of :mod:`optnav.sim2d.footprint` are written once, as plain Python that numba
compiles unchanged, and run as Python in ``physics.backend = "python"`` (the oracle, and the old
code ``optnav bench episode`` times beside the new). No ``fastmath``, so no reassociation and
no fused multiply-adds: the two backends give the same numbers to the last bit
(``tests/sim2d/test_world_kernels.py`` checks it).

Why: the force code is ~100 float operations a substep and the ground ~60 a wheel; as Python
bytecode that is tens of µs a tick, compiled it is well under one, plus one dispatch a call.
The buffers (``K``, ``T``, ``S``, ``G``, ``MU``) are :mod:`optnav.sim2d.world_tick`'s, as float64
arrays. ``cache=True``: compiled once per machine.

:func:`tick` is the whole control tick in one call: the set-points, every substep's forces and
chipmunk's own ``cpSpaceStep`` (called through its C address, the function pymunk's
``Space.step`` calls), then the ground under the new pose and the tick's true state. The body is
read and written in chipmunk's ``cpBody`` struct itself (a float64 view of its position, velocity,
force, angle, angular velocity and torque: :data:`BODY_FIELDS`, the layout checked against
pymunk's getters when the world is built, else the world steps substep by substep through
pymunk's ``lib``), so a tick costs one dispatch instead of five plus a dozen cffi calls. The force
is written into the struct and the torque set through ``cpBodySetTorque``, which wakes the body as
``cpBodySetForce`` does: the same state before each ``cpSpaceStep``, so the same numbers.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from optnav.provenance import cache_keyed_on
from optnav.sim2d import footprint, world_tick
from optnav.sim2d.world_tick import (
    K_A, K_NSUB, K_SIZE, K_SLOPES, S_SIZE, T_PVX0, T_PVY0, T_SIZE,
)

begin_tick = njit(cache=True)(world_tick.begin_tick)
substep = njit(cache=True)(world_tick.substep)
sample = njit(cache=True)(footprint.sample)
attitude = njit(cache=True)(footprint.attitude)

# chipmunk's cpBody, as float64 words: position (8, 9), velocity (10, 11), force (12, 13), angle 14,
# angular velocity 15, torque 16 (after two function pointers, mass, 1/mass, moment, 1/moment, centre of gravity)
BODY_FIELDS = {"position": (8, 9), "velocity": (10, 11), "force": (12, 13), "angle": 14, "angular_velocity": 15, "torque": 16}
BODY_WORDS = 17
B_PX, B_PY, B_VX, B_VY, B_FX, B_FY, B_A, B_W = 8, 9, 10, 11, 12, 13, 14, 15
# the work buffer W: K, T, S, the tick's outputs (read back with S in one tolist: rear-axle x, y, yaw, body vx, vy,
# yaw rate, ax, ay, roll, pitch, TrueState's order), G (16), MU (4), the wheels' body offsets (8), the ground's scalars
W_K = 0
W_T = W_K + K_SIZE
W_S = W_T + T_SIZE
W_OUT = W_S + S_SIZE
OUT_SIZE = 10
W_G = W_OUT + OUT_SIZE
W_MU = W_G + 16
W_OFF = W_MU + 4
W_MU0, W_DMU, W_INV2W, W_INV2L = W_OFF + 8, W_OFF + 9, W_OFF + 10, W_OFF + 11
W_SIZE = W_OFF + 12
# P (int64): chipmunk's space, cpSpaceStep, the body, cpBodySetTorque (addresses)
P_SPACE, P_STEP, P_BODY, P_TORQUE = range(4)


@intrinsic
def _call_c(typingctx, fn, ptr, x):
    """Call the C function at address ``fn`` (int64) as ``void f(void *ptr, double x)``."""
    if not (isinstance(fn, types.Integer) and isinstance(ptr, types.Integer) and isinstance(x, types.Float)):
        return None
    sig = types.void(fn, ptr, x)

    def codegen(context, builder, signature, args):
        f, p, v = args
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, ir.DoubleType()])
        builder.call(builder.inttoptr(f, fnty.as_pointer()), [builder.inttoptr(p, i8p), v])
        return context.get_dummy_value()

    return sig, codegen


def _tick(W, grid, loose, geom, B, P, motor, steer_cmd, dt, lag):  # pragma: no cover - compiled
    """One control tick of the world in ``W`` (:data:`W_SIZE`,) with the body struct view ``B``
    (:data:`BODY_WORDS`,) and the addresses ``P``: :meth:`World.step`'s compiled substep path and
    its ground sample, the true state's numbers into ``W[W_OUT:]`` (rear-axle x, y [m], yaw [rad],
    body vx, vy [m/s], yaw rate [rad/s], body ax, ay [m/s²], roll, pitch [rad])."""
    K = W[W_K:W_T]
    T = W[W_T:W_S]
    S = W[W_S:W_OUT]
    G = W[W_G:W_MU]
    MU = W[W_MU:W_OFF]
    begin_tick(K, G, MU, T, motor, steer_cmd, dt, lag, B[B_A], B[B_VX], B[B_VY], B[B_W])
    n_sub = int(K[K_NSUB])
    h = dt / n_sub  # World.step's substep, the same division
    space, step, body, torque = P[P_SPACE], P[P_STEP], P[P_BODY], P[P_TORQUE]
    for _ in range(n_sub):
        fx, fy, mz = substep(K, T, S, B[B_A], B[B_VX], B[B_VY], B[B_W])
        B[B_FX] = fx
        B[B_FY] = fy
        _call_c(torque, body, mz)
        _call_c(step, space, h)
    yaw1, vx1, vy1, r1, px, py = B[B_A], B[B_VX], B[B_VY], B[B_W], B[B_PX], B[B_PY]
    c1 = math.cos(yaw1)
    s1 = math.sin(yaw1)
    a = K[K_A]
    # World._finish_tick / _state_from, the same operations
    if K[K_SLOPES] != 0.0:
        sample(grid, loose, geom, W[W_OFF:W_MU0], px - a * c1, py - a * s1, c1, s1, W[W_MU0], W[W_DMU],
               K[world_tick.K_LOOSE] != 0.0, G, MU)
        roll, pitch = attitude(G, W[W_INV2W], W[W_INV2L])
        W[W_OUT + 8] = roll
        W[W_OUT + 9] = pitch
    axw = (vx1 + r1 * a * s1 - T[T_PVX0]) / dt
    ayw = (vy1 - r1 * a * c1 - T[T_PVY0]) / dt
    u = c1 * vx1 + s1 * vy1
    v = -s1 * vx1 + c1 * vy1
    W[W_OUT] = px - a * c1
    W[W_OUT + 1] = py - a * s1
    W[W_OUT + 2] = yaw1
    W[W_OUT + 3] = u
    W[W_OUT + 4] = v - a * r1
    W[W_OUT + 5] = r1
    W[W_OUT + 6] = c1 * axw + s1 * ayw
    W[W_OUT + 7] = -s1 * axw + c1 * ayw


# its callees live in world_tick and footprint: an edit there recompiles it (numba keys a cache on one file)
tick = cache_keyed_on(njit(cache=True)(_tick), world_tick, footprint)
