"""The physical world: a top-down pymunk space with the rover, its tyres and the crop.

Model (top-down, no gravity in the pymunk space; SI units; world = local ENU):

* **Chassis**: one pymunk rigid body of ``vehicle.mass`` with box inertia
  m (length² + width²) / 12 (× ``physics.yaw_inertia_scale``). Its centre of mass sits
  ``physics.com_ahead_of_rear_axle`` × L ahead of the rear axle, on the centreline.
* **Steering servo**: first-order lag (``vehicle.steer_time_constant``) toward the clamped
  set-point (``vehicle.max_steer``) and a rate limit (``vehicle.max_steer_rate``). Both front
  wheels push along the bicycle angle δ (ideal Ackermann steering rolls both about one centre).
  Linkage imperfections (both off by default): play of total width ``physics.steer_backlash_deg``
  between servo and wheels — the wheels follow the servo only once it has taken up the play
  (the classic backlash operator, so a reversal smaller than the play leaves them where they
  are) — and a misalignment ``physics.steer_offset_deg`` added to the wheel angle (a rover
  that drifts to one side with a centred servo). ``TrueState.steer`` is the wheel angle δ,
  ``World.servo`` the servo's.
* **Drive**: all-wheel drive, 4 motors as on the paper's rover. Each wheel's motor is a DC
  motor, F_motor = (motor_force·u − back_emf·v_wheel) / 4 with v_wheel the rim speed. The
  tyre transmits F_x = C_x (v_wheel − v_ground) / max(|v_ground|, v_min) (slip-ratio
  stiffness ``physics.slip_stiffness``), capped by μN. The wheel is massless, so v_wheel is
  the speed at which motor force and tyre force agree: the wheels (and the encoders) run
  faster than the ground under traction, and spin when the friction limit is reached.
* **Rolling resistance**: crr(x, y)·N per wheel from the terrain (N: half the static axle
  load), opposing the wheel's rolling; below breakaway it holds the wheel (Coulomb friction,
  solved per substep so it never reverses the motion).
* **Lateral tyre force**: linear in slip, F_y = −C_α · v_slip / max(|v_roll|, v_min) per
  axle (``physics.cornering_stiffness``), saturated by the friction circle
  √((μN)² − F_x²), so the rover skids when asked too much. The (stiff) lateral / yaw
  dynamics of the two axles are solved implicitly per substep, then applied as forces.
* **Loose soil** (``terrain.loose_soil_fraction`` > 0): each wheel's friction limit uses the
  friction coefficient under it (:meth:`~optnav.sim2d.terrain.Terrain.friction_footprint`),
  so a wheel in a loose patch spins or slides first; the patches' extra rolling resistance
  comes through ``crr``.
* **Terrain**: gravity along the local slope at each wheel, −N ∇h, pushes the rover
  along and sideways and, where it differs between wheels (gullies), in yaw. The terrain is
  sampled at the four wheels once per control tick (the rover moves ~5 cm per tick, much less
  than the roughness correlation length and the gully width).
* **Plants**: static pymunk circles (``field.plants``, ``field.plant_radius``) made sensors —
  real cotton bends instead of stopping the rover — so contacts are counted, not resolved.
  Four wheel boxes and the chassis box are sensor shapes on the body; every contact *begin*
  of a wheel or the chassis with a plant counts (``crop_contacts``; ``contacts_by_kind``;
  the set ``contacted_plants`` of plant indices, and ``plants_by_kind``: the distinct plants
  each part touched, so a plant a wheel ran over is told from one the chassis brushed).
  Chassis choice: the paper's rover carries its frame and Cartesian arm low over the path and
  the crop it drives through is ≤ 40 days old, so by default a chassis overlap with a plant
  column is counted as damage (``physics.chassis_hits_plants = true``). Set it to false for a
  high-clearance frame that passes over the plants; then only wheels count. The front tyre
  footprints turn to their Ackermann angles (updated whenever the steering has moved by 1°).

Outputs (:class:`~optnav.messages.TrueState`) refer to the rear-axle midpoint: body-frame
velocity (vx forward, vy left skid), body-frame acceleration of that point (finite difference
over the tick, includes the centripetal part), accumulated rear-wheel rotation angles from
the wheel rim speeds (slip included), and roll / pitch of the chassis from the ground height
under the four wheels: roll > 0 when the left side is higher, pitch > 0 nose *down*
(right-handed rotation about body y pointing left).

Code: the force code and the ground lookup are written once (:mod:`optnav.sim2d.world_tick`,
:mod:`optnav.sim2d.footprint`) as plain Python that numba compiles unchanged
(:mod:`optnav.sim2d.world_kernels`, ``physics.backend = "numba"``, the default); ``"python"`` runs
them as Python, the oracle, to the last bit the same numbers (see ``optnav bench sim``).
"""

from __future__ import annotations

import array
import math
from typing import Any

import pymunk

from optnav.messages import TrueState, builder
from optnav.models.vehicle import ackermann_wheel_angles
from optnav.sim2d import footprint, world_tick
from optnav.sim2d.terrain import GRAVITY, Terrain
from optnav.sim2d.config import WorldConfig

WHEEL, CHASSIS, PLANT = 1, 2, 3
_W_S = world_tick.K_SIZE + world_tick.T_SIZE  # world_kernels.W_S: the state S, then the tick's outputs
_W_END = _W_S + world_tick.S_SIZE + 10  # ... to world_kernels.W_G
_TRUE_STATE = builder(TrueState)
_SHAPE_STEER_STEP = math.radians(1.0)  # re-turn the front tyre footprints after this much steering


class World:
    """Top-down rigid-body world of one rover on a field.

    ``cfg``: its own sections (:class:`~optnav.sim2d.config.WorldConfig`: vehicle, physics,
    terrain; a scenario's ``world``). ``field`` needs only ``plants`` (P, 2), ``plant_radius`` and
    ``bounds``; ``row_direction`` is used when present (gully orientation).
    """

    def __init__(self, cfg: WorldConfig, field: Any, seed: int, terrain: Terrain | None = None) -> None:
        self.cfg = cfg
        self.field = field
        self.seed = int(seed)
        veh = cfg.vehicle
        phy = cfg.physics
        self.vehicle = veh
        self.physics = phy
        row_dir = getattr(field, "row_direction", (1.0, 0.0))
        self.terrain = terrain if terrain is not None else Terrain(cfg.terrain, field.bounds, seed, row_dir)
        self.mu = cfg.terrain.friction

        L = veh.wheelbase
        self._a = phy.com_ahead_of_rear_axle * L  # rear axle behind the CoM [m]
        self._b = L - self._a  # front axle ahead of the CoM [m]
        m = veh.mass
        inertia = phy.yaw_inertia_scale * m * (veh.length**2 + veh.width**2) / 12.0
        self._m = m
        self._inertia = inertia

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        body = pymunk.Body(m, inertia)
        half_w = veh.track_width / 2.0
        # wheel contact points relative to the CoM, body frame: RL, RR, FL, FR
        self._wheels = (
            (-self._a, half_w),
            (-self._a, -half_w),
            (self._b, half_w),
            (self._b, -half_w),
        )
        self._wheels_from_rear = tuple((wx + self._a, wy) for wx, wy in self._wheels)
        shapes = []
        for wx, wy in self._wheels:
            box = pymunk.Poly(body, self._wheel_box(wx, wy, 0.0))
            box.collision_type = WHEEL
            shapes.append(box)
        self._front_shapes = (shapes[2], shapes[3])
        self._shape_steer = 0.0
        x_rear = -self._a - veh.rear_overhang
        x_front = x_rear + veh.length
        hw = veh.width / 2.0
        chassis = pymunk.Poly(body, [(x_rear, -hw), (x_front, -hw), (x_front, hw), (x_rear, hw)])
        chassis.collision_type = CHASSIS
        shapes.append(chassis)
        for s in shapes:
            s.sensor = True
        self._shape_kind = {id(s): ("wheel" if s.collision_type == WHEEL else "chassis") for s in shapes}
        space.add(body, *shapes)

        plants = []
        self._plant_index: dict[int, int] = {}
        pr = float(field.plant_radius)
        for k, (px, py) in enumerate(getattr(field, "plants", ())):
            c = pymunk.Circle(space.static_body, pr, offset=(float(px), float(py)))
            c.sensor = True
            c.collision_type = PLANT
            plants.append(c)
            self._plant_index[id(c)] = k
        if plants:
            space.add(*plants)
        self._plant_shapes = plants  # keep references: ids above must stay valid
        space.on_collision(WHEEL, PLANT, begin=self._on_contact)
        if phy.chassis_hits_plants:
            space.on_collision(CHASSIS, PLANT, begin=self._on_contact)
        self.space = space
        self.body = body

        self._servo_cache: tuple[float, float, float] = (-1.0, 0.0, 0.0)  # (h, lag factor, max step)
        mu = self.mu
        n_f = m * GRAVITY * self._a / L  # static axle loads [N]
        n_r = m * GRAVITY - n_f
        self._k = (  # per-step constants, unpacked at once in step(); per wheel: half an axle
            phy.substeps, m, inertia, self._a, self._b, half_w, n_r / (2.0 * GRAVITY), n_f / (2.0 * GRAVITY),
            n_r / 2.0, n_f / 2.0, phy.motor_force, phy.motor_back_emf / 4.0, phy.slip_stiffness,
            phy.cornering_stiffness, phy.min_slip_speed, mu, veh.wheel_radius,
            veh.max_steer, veh.steer_time_constant, veh.max_steer_rate,
        )
        self._slopes = not self.terrain.flat
        self._loose = self.terrain.loose is not None  # per-wheel friction (else the scalar mu)
        self._half_play = 0.5 * math.radians(phy.steer_backlash_deg)
        self._steer_offset = math.radians(phy.steer_offset_deg)
        self._linkage = self._half_play > 0.0 or self._steer_offset != 0.0
        self._inv_2w = 0.5 / veh.track_width
        self._inv_2l = 0.5 / L
        self._roll = self._pitch = 0.0
        self._cp: Any = None  # chipmunk's lib, body and space (the compiled tick)
        self._fused: Any = None  # (cpBody view, addresses) for world_kernels.tick, where the struct layout was confirmed
        self._kern: Any = None  # the compiled tick (physics.backend = "numba"); None: the reference, as Python
        self._init_tick(phy.backend == "numba")
        self.reset()

    def _init_tick(self, compiled: bool) -> None:
        """The tick's functions and buffers (:mod:`optnav.sim2d.world_tick`, :mod:`optnav.sim2d.footprint`):
        as Python on ``array.array`` buffers and the terrain's ``memoryview``\\ s (the reference), or
        ``compiled`` (:mod:`optnav.sim2d.world_kernels`, the same functions jitted) on NumPy arrays, with
        direct handles to chipmunk's body and space (pymunk's own ``lib``: its property wrappers
        are most of a call's cost)."""
        ter = self.terrain
        k = world_tick.constants(self._k, self._slopes, self._loose, self._linkage, self._half_play, self._steer_offset)
        ground = list(ter._flat_value) * 4 if ter._flat_value is not None else [0.0] * 16  # flat: constant
        buffers = (k, [0.0] * world_tick.T_SIZE, [0.0] * world_tick.S_SIZE, ground,
                   [float(self.mu)] * 4, [v for xy in self._wheels_from_rear for v in xy])
        self._mu0, self._d_mu = float(ter.cfg.friction), float(ter.cfg.loose_soil_friction - ter.cfg.friction)
        grids: Any = (ter._flat, ter._loose_flat, ter._geom)  # the terrain's grid, loose-soil mask and geometry
        if not compiled:
            arrays: Any = [array.array("d", b) for b in buffers]
            self._tick_fns = (world_tick.begin_tick, world_tick.substep, footprint.sample, footprint.attitude)
        else:
            import numpy as np

            from optnav.sim2d import world_kernels as wk

            # one work buffer (optnav.sim2d.world_kernels.W_*): K, T, S, G, MU and the offsets are views of it
            W = np.zeros(wk.W_SIZE)
            arrays = []
            for b, at in zip(buffers, (wk.W_K, wk.W_T, wk.W_S, wk.W_G, wk.W_MU, wk.W_OFF)):
                view = W[at:at + len(b)]
                view[:] = b
                arrays.append(view)
            W[wk.W_MU0], W[wk.W_DMU] = float(ter.cfg.friction), float(ter.cfg.loose_soil_friction - ter.cfg.friction)
            W[wk.W_INV2W], W[wk.W_INV2L] = self._inv_2w, self._inv_2l
            assert (wk.W_S, wk.W_G) == (_W_S, _W_END)
            self._W = W
            self._tick_fns = (wk.begin_tick, wk.substep, wk.sample, wk.attitude)
            loose = ter.loose.reshape(-1) if ter.loose is not None else np.zeros(1)
            grids = (ter.grid.reshape(-1), loose, np.array(ter._geom, dtype=float))
            self._kern = wk
            try:  # pymunk's cffi layer; the public properties do the same calls
                from pymunk._chipmunk import ffi, lib

                self._cp = (lib, self.body._body, self.space._space)
                self._fused = _body_view(ffi, lib, self.body, self.space)  # the whole tick in one call, where the layout holds
            except (ImportError, AttributeError):  # pragma: no cover - another pymunk layout
                self._cp = None
        self._K, self._T, self._S, self._G, self._MU, self._offsets = arrays
        self._grid, self._loose_grid, self._geom = grids

    # -- contacts -------------------------------------------------------------------------

    def _wheel_box(self, wx: float, wy: float, angle: float) -> list[tuple[float, float]]:
        """Tyre footprint (2r × wheel_width) at body point (wx, wy), turned by ``angle``."""
        r, hw = self.vehicle.wheel_radius, self.vehicle.wheel_width / 2.0
        c, s = math.cos(angle), math.sin(angle)
        return [(wx + c * dx - s * dy, wy + s * dx + c * dy) for dx, dy in ((-r, -hw), (r, -hw), (r, hw), (-r, hw))]

    def _turn_front_shapes(self, steer: float) -> None:
        """Turn the front tyre footprints to their Ackermann angles (for plant contacts)."""
        veh = self.vehicle
        inner, outer = ackermann_wheel_angles(veh.wheelbase, veh.track_width, steer)
        left, right = (inner, outer) if steer > 0.0 else (outer, inner)
        fl, fr = self._front_shapes
        fl.unsafe_set_vertices(self._wheel_box(*self._wheels[2], left))
        fr.unsafe_set_vertices(self._wheel_box(*self._wheels[3], right))
        self._shape_steer = steer

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        robot_shape, plant_shape = arbiter.shapes
        k = self._plant_index.get(id(plant_shape))
        if k is None:  # shapes come in handler order; be safe if they are swapped
            robot_shape, plant_shape = plant_shape, robot_shape
            k = self._plant_index[id(plant_shape)]
        self.crop_contacts += 1
        self.contacts_by_kind[self._shape_kind[id(robot_shape)]] += 1
        self.contacted_plants.add(k)
        self.plants_by_kind[self._shape_kind[id(robot_shape)]].add(k)

    # -- episode --------------------------------------------------------------------------

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0), speed: float = 0.0, steer: float = 0.0) -> TrueState:
        """Place the rear-axle midpoint at ``pose = (x, y, yaw)`` [m, m, rad] moving forward at
        ``speed`` [m/s]; clears time, wheel angles and contact counters."""
        x, y, yaw = (float(p) for p in pose)
        if not all(math.isfinite(v) for v in (x, y, yaw, speed, steer)):
            raise ValueError(f"World.reset: pose {pose!r}, speed {speed!r} and steer {steer!r} must be finite")
        c, s = math.cos(yaw), math.sin(yaw)
        body = self.body
        body.position = (x + self._a * c, y + self._a * s)
        body.angle = yaw
        body.velocity = (speed * c, speed * s)
        body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(body)
        self.t = 0.0
        self.servo = max(-self.vehicle.max_steer, min(self.vehicle.max_steer, float(steer)))
        self._play = self.servo  # wheel angle before the misalignment (inside the play)
        self.steer = self.servo + self._steer_offset if self._linkage else self.servo
        self._turn_front_shapes(self.steer)
        self.wheel_angle_left = 0.0
        self.wheel_angle_right = 0.0
        self.wheel_speeds = [speed, speed, speed, speed]  # rim speeds RL, RR, FL, FR [m/s]
        self.crop_contacts = 0
        self.contacts_by_kind = {"wheel": 0, "chassis": 0}
        self.contacted_plants: set[int] = set()
        self.plants_by_kind: dict[str, set[int]] = {"wheel": set(), "chassis": set()}  # distinct plants per part
        self._sample_ground(x, y, c, s)
        self.state = self._make_state(0.0, 0.0)
        return self.state

    def _sample_ground(self, x: float, y: float, c: float, s: float) -> None:
        """Terrain at the four wheels of a rover with rear axle at (x, y), heading (c, s), into
        ``self._G`` (and ``self._MU`` on loose soil), and the chassis roll and pitch from it."""
        if not self._slopes:  # flat ground: constant G, level chassis
            return
        _, _, sample, attitude = self._tick_fns
        if self._fused is not None:  # only reset() samples here then: the reference functions (the same numbers),
            sample, attitude = footprint.sample, footprint.attitude  # no compiled copy loaded for one call an episode
        G = self._G
        sample(self._grid, self._loose_grid, self._geom, self._offsets, x, y, c, s, self._mu0, self._d_mu, self._loose,
               G, self._MU)
        self._roll, self._pitch = attitude(G, self._inv_2w, self._inv_2l)

    def _make_state(self, ax: float, ay: float) -> TrueState:
        body = self.body
        yaw = body.angle
        px, py = body.position
        vx_w, vy_w = body.velocity
        return self._state_from(yaw, math.cos(yaw), math.sin(yaw), px, py, vx_w, vy_w, body.angular_velocity, ax, ay)

    def _state_from(self, yaw, c, s, px, py, vx_w, vy_w, r, ax, ay) -> TrueState:
        """TrueState of the rear-axle midpoint from the CoM body state (world frame)."""
        a = self._a
        u = c * vx_w + s * vy_w
        v = -s * vx_w + c * vy_w
        return _TRUE_STATE(  # TrueState(...), every field in order (optnav.messages.builder)
            self.t, px - a * c, py - a * s, yaw, u, v - a * r, r, self.steer, ax, ay,
            self.wheel_angle_left, self.wheel_angle_right, self._roll, self._pitch,
        )

    # -- stepping -------------------------------------------------------------------------

    def step(self, motor: float, steer_cmd: float, dt: float) -> TrueState:
        """Advance ``dt`` [s] with motor command ``motor`` ∈ [−1, 1] (clipped) and steering
        set-point ``steer_cmd`` [rad] (clamped to ±max_steer); returns the new true state.

        The simulator's hot loop (``optnav bench sim`` times it): the tick's force code
        (:mod:`optnav.sim2d.world_tick`) once per substep, as Python (``physics.backend = "python"``,
        the body read and pushed through pymunk's properties) or jitted
        (:mod:`optnav.sim2d.world_kernels`, through chipmunk's ``lib``): the same numbers."""
        if not 0.0 < dt < math.inf:
            raise ValueError(f"World.step: dt = {dt!r} must be a positive number of seconds")
        if not (-math.inf < motor < math.inf and -math.inf < steer_cmd < math.inf):
            raise ValueError(f"World.step: motor = {motor!r} and steer_cmd = {steer_cmd!r} must be finite")
        motor, steer_cmd, dt = float(motor), float(steer_cmd), float(dt)
        begin_tick, substep, _, _ = self._tick_fns
        K, T, S = self._K, self._T, self._S
        n_sub = self._k[0]
        h = dt / n_sub
        if self._servo_cache[0] != h:
            tau, max_rate = self._k[18], self._k[19]
            self._servo_cache = (h, 1.0 - math.exp(-h / tau) if tau > 0.0 else 1.0, max_rate * h)
        lag = self._servo_cache[1]
        body, space = self.body, self.space
        cp: Any = self._cp
        if cp is not None and getattr(space, "_bodies_to_check", None):  # pymunk checks a new body's mass on its first step
            cp = None
        S[0], S[1], S[2], S[3], S[4] = self.servo, self._play, self.steer, self.wheel_angle_left, self.wheel_angle_right
        if cp is not None and self._fused is not None:  # the whole tick, ground and state, in one compiled call
            B, P = self._fused
            W = self._W
            self._kern.tick(W, self._grid, self._loose_grid, self._geom, B, P, motor, steer_cmd, dt, lag)
            (servo, play, steer, wl, wr, w_rl, w_rr, w_fl, w_fr, x, y, yaw, vx, vy, r, ax, ay, roll, pitch) = W[_W_S:_W_END].tolist()
            self._store_actuators(servo, play, steer, wl, wr, [w_rl, w_rr, w_fl, w_fr], dt)
            self._roll, self._pitch = roll, pitch
            self.state = _TRUE_STATE(self.t, x, y, yaw, vx, vy, r, steer, ax, ay, wl, wr, roll, pitch)
            return self.state
        if cp is not None:
            lib, bp, sp = cp
            v = lib.cpBodyGetVelocity(bp)
            begin_tick(K, self._G, self._MU, T, motor, steer_cmd, dt, lag, lib.cpBodyGetAngle(bp), v.x, v.y,
                       lib.cpBodyGetAngularVelocity(bp))
            for _ in range(n_sub):
                v = lib.cpBodyGetVelocity(bp)
                fx, fy, mz = substep(K, T, S, lib.cpBodyGetAngle(bp), v.x, v.y, lib.cpBodyGetAngularVelocity(bp))
                lib.cpBodySetForce(bp, (fx, fy))
                lib.cpBodySetTorque(bp, mz)
                lib.cpSpaceStep(sp, h)
            yaw1 = lib.cpBodyGetAngle(bp)
            v = lib.cpBodyGetVelocity(bp)
            vx1, vy1 = v.x, v.y
            r1_ = lib.cpBodyGetAngularVelocity(bp)
            p = lib.cpBodyGetPosition(bp)
            px, py = p.x, p.y
        else:  # the reference: pymunk's public properties
            vx0, vy0 = body.velocity
            begin_tick(K, self._G, self._MU, T, motor, steer_cmd, dt, lag, body.angle, vx0, vy0, body.angular_velocity)
            for _ in range(n_sub):
                vxw, vyw = body.velocity
                fx, fy, mz = substep(K, T, S, body.angle, vxw, vyw, body.angular_velocity)
                body.force = (fx, fy)
                body.torque = mz
                space.step(h)
            yaw1 = body.angle
            vx1, vy1 = body.velocity
            r1_ = body.angular_velocity
            px, py = body.position
        servo, play, steer, wl, wr, w_rl, w_rr, w_fl, w_fr = S.tolist()
        self._store_actuators(servo, play, steer, wl, wr, [w_rl, w_rr, w_fl, w_fr], dt)

        c1, s1 = math.cos(yaw1), math.sin(yaw1)
        return self._finish_tick(yaw1, c1, s1, px, py, vx1, vy1, r1_, float(T[world_tick.T_PVX0]),
                                 float(T[world_tick.T_PVY0]), dt)

    def _store_actuators(self, servo: float, play: float, steer: float, wl: float, wr: float,
                         speeds: list[float], dt: float) -> None:
        """The tick's end state of the steering chain and the wheels (both step paths)."""
        self.servo = servo
        self._play = play
        self.steer = steer
        if abs(steer - self._shape_steer) > _SHAPE_STEER_STEP:
            self._turn_front_shapes(steer)
        self.wheel_angle_left = wl
        self.wheel_angle_right = wr
        self.wheel_speeds = speeds
        self.t += dt

    def _finish_tick(self, yaw1: float, c1: float, s1: float, px: float, py: float, vx1: float, vy1: float, r1_: float,
                     pvx0: float, pvy0: float, dt: float) -> TrueState:
        """Sample the ground under the new pose and build the tick's :class:`TrueState`; the body
        acceleration is the rear-axle point's velocity change over ``dt`` (``pvx0``, ``pvy0``: its
        velocity at the tick's start, world frame)."""
        a = self._a
        self._sample_ground(px - a * c1, py - a * s1, c1, s1)
        axw = (vx1 + r1_ * a * s1 - pvx0) / dt
        ayw = (vy1 - r1_ * a * c1 - pvy0) / dt
        self.state = self._state_from(
            yaw1, c1, s1, px, py, vx1, vy1, r1_, c1 * axw + s1 * ayw, -s1 * axw + c1 * ayw
        )
        return self.state

    # -- helpers --------------------------------------------------------------------------

    def steady_speed(self, motor: float, crr: float | None = None) -> float:
        """Speed [m/s] where the motors balance rolling resistance on flat ground, ignoring
        tyre slip: motor_force·u − back_emf·v = crr·m·g."""
        crr = self.cfg.terrain.rolling_resistance if crr is None else crr
        return (self.physics.motor_force * motor - crr * self._m * GRAVITY) / self.physics.motor_back_emf


def _body_view(ffi: Any, lib: Any, body: pymunk.Body, space: pymunk.Space) -> Any:
    """(float64 view of ``body``'s chipmunk struct, int64 addresses of space, ``cpSpaceStep``, body,
    ``cpBodySetTorque``) for :func:`optnav.sim2d.world_kernels.tick`, or None where a scratch body's
    struct does not hold its position, velocity, force, angle, angular velocity and torque at
    :data:`~optnav.sim2d.world_kernels.BODY_FIELDS` (another chipmunk build)."""
    import numpy as np

    from optnav.sim2d import world_kernels as wk

    def view(b: pymunk.Body) -> Any:
        return np.frombuffer(ffi.buffer(ffi.cast("char *", b._body), 8 * wk.BODY_WORDS), dtype=np.float64)

    probe = pymunk.Body(2.0, 3.0)
    values = {"position": (1.25, -2.5), "velocity": (3.75, -4.125), "force": (5.5, -6.0625), "angle": 0.4375,
              "angular_velocity": -0.8125, "torque": 9.5}
    for name, v in values.items():
        setattr(probe, name, v)
    words = view(probe)
    for name, v in values.items():
        at = wk.BODY_FIELDS[name]
        got = tuple(float(words[i]) for i in at) if isinstance(at, tuple) else float(words[at])
        if got != v:
            return None
    words[wk.B_FX], words[wk.B_FY] = 7.0, -8.0  # and writes land where the getter reads
    if tuple(probe.force) != (7.0, -8.0):
        return None
    addr = lambda p: int(ffi.cast("intptr_t", p))  # noqa: E731
    P = np.array([addr(space._space), addr(ffi.addressof(lib, "cpSpaceStep")), addr(body._body),
                  addr(ffi.addressof(lib, "cpBodySetTorque"))], dtype=np.int64)
    return view(body), P
