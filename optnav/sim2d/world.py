"""The physical world: a top-down pymunk space with the rover, its tyres and the crop.

Model (top-down, no gravity in the pymunk space; SI units; world = local ENU):

* **Chassis**: one pymunk rigid body of ``vehicle.mass`` with box inertia
  m (length² + width²) / 12 (× ``physics.yaw_inertia_scale``). Its centre of mass sits
  ``physics.com_ahead_of_rear_axle`` × L ahead of the rear axle, on the centreline.
* **Steering servo**: first-order lag (``vehicle.steer_time_constant``) toward the clamped
  set-point (``vehicle.max_steer``) and a rate limit (``vehicle.max_steer_rate``). Both front
  wheels push along the bicycle angle δ (ideal Ackermann steering rolls both about one centre).
* **Drive**: all-wheel drive, 4 motors as on the paper's rover. Each wheel's motor is a DC
  motor, F_motor = (motor_force·u − back_emf·v_wheel) / 4 with v_wheel the rim speed. The
  tyre transmits F_x = C_x (v_wheel − v_ground) / max(|v_ground|, v_min) (slip-ratio
  stiffness ``physics.slip_stiffness``), capped by μN. The wheel is massless, so v_wheel is
  the speed at which motor force and tyre force agree: the wheels (and the encoders) run
  faster than the ground under traction, and spin when the friction limit is reached.
* **Rolling resistance**: crr(x, y)·N per wheel from the terrain, opposing the wheel's
  rolling; below breakaway it holds the wheel (Coulomb friction, solved per substep so it
  never reverses the motion).
* **Lateral tyre force**: linear in slip, F_y = −C_α · v_slip / max(|v_roll|, v_min) per
  axle (``physics.cornering_stiffness``), saturated by the friction circle
  √((μN)² − F_x²), so the rover skids when asked too much. The (stiff) lateral / yaw
  dynamics of the two axles are solved implicitly per substep, then applied as forces.
* **Terrain**: gravity along the local slope at each wheel, −(m/4) g ∇h, pushes the rover
  along and sideways and, where it differs between wheels (gullies), in yaw. The terrain is
  sampled at the four wheels once per control tick (the rover moves ~5 cm per tick, much less
  than the roughness correlation length and the gully width).
* **Plants**: static pymunk circles (``field.plants``, ``field.plant_radius``) made sensors —
  real cotton bends instead of stopping the rover — so contacts are counted, not resolved.
  Four wheel boxes and the chassis box are sensor shapes on the body; every contact *begin*
  of a wheel or the chassis with a plant counts (``crop_contacts``; ``contacts_by_kind``;
  the set ``contacted_plants`` of plant indices).
  Chassis choice: the paper's rover carries its frame and Cartesian arm low over the path and
  the crop it drives through is ≤ 40 days old, so by default a chassis overlap with a plant
  column is counted as damage (``physics.chassis_hits_plants = true``). Set it to false for a
  high-clearance frame that passes over the plants; then only wheels count. The wheel boxes
  do not turn with the steering (their swept area differs by < 1 cm at the paper's angles).

Outputs (:class:`~optnav.messages.TrueState`) refer to the rear-axle midpoint: body-frame
velocity (vx forward, vy left skid), body-frame acceleration of that point (finite difference
over the tick, includes the centripetal part), accumulated rear-wheel rotation angles from
the wheel rim speeds (slip included), and roll / pitch of the chassis from the ground height
under the four wheels: roll > 0 when the left side is higher, pitch > 0 nose *down*
(right-handed rotation about body y pointing left).

Performance: the per-substep force code uses plain Python floats; one control tick with the
default 2 substeps costs a few tens of µs (see ``optnav bench sim``).
"""

from __future__ import annotations

import math
from typing import Any

import pymunk

from optnav.messages import TrueState
from optnav.sim2d.terrain import GRAVITY, Terrain

WHEEL, CHASSIS, PLANT = 1, 2, 3
WHEEL_NAMES = ("rear_left", "rear_right", "front_left", "front_right")


class World:
    """Top-down rigid-body world of one rover on a field.

    ``field`` needs only ``plants`` (P, 2), ``plant_radius`` and ``bounds``; ``row_direction``
    is used when present (gully orientation).
    """

    def __init__(self, scenario: Any, field: Any, seed: int, terrain: Terrain | None = None) -> None:
        self.scenario = scenario
        self.field = field
        self.seed = int(seed)
        veh = scenario.vehicle
        phy = scenario.physics
        self.vehicle = veh
        self.physics = phy
        row_dir = getattr(field, "row_direction", (1.0, 0.0))
        self.terrain = terrain if terrain is not None else Terrain(scenario.terrain, field.bounds, seed, row_dir)
        self.mu = scenario.terrain.friction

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
        shapes = []
        r, ww = veh.wheel_radius, veh.wheel_width
        for wx, wy in self._wheels:
            box = pymunk.Poly(
                body,
                [(wx - r, wy - ww / 2), (wx + r, wy - ww / 2), (wx + r, wy + ww / 2), (wx - r, wy + ww / 2)],
            )
            box.collision_type = WHEEL
            shapes.append(box)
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
        self.reset()

    # -- contacts -------------------------------------------------------------------------

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        robot_shape, plant_shape = arbiter.shapes
        k = self._plant_index.get(id(plant_shape))
        if k is None:  # shapes come in handler order; be safe if they are swapped
            robot_shape, plant_shape = plant_shape, robot_shape
            k = self._plant_index[id(plant_shape)]
        self.crop_contacts += 1
        self.contacts_by_kind[self._shape_kind[id(robot_shape)]] += 1
        self.contacted_plants.add(k)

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
        self.steer = max(-self.vehicle.max_steer, min(self.vehicle.max_steer, float(steer)))
        self.wheel_angle_left = 0.0
        self.wheel_angle_right = 0.0
        self.wheel_speeds = [speed, speed, speed, speed]  # rim speeds RL, RR, FL, FR [m/s]
        self.crop_contacts = 0
        self.contacts_by_kind = {"wheel": 0, "chassis": 0}
        self.contacted_plants: set[int] = set()
        self._sample_ground(x, y, c, s)
        self.state = self._make_state(0.0, 0.0)
        return self.state

    def _sample_ground(self, x: float, y: float, c: float, s: float) -> None:
        """Terrain at the four wheels of a rover with rear axle at (x, y), heading (c, s)."""
        if self.terrain.flat:
            crr = self.scenario.terrain.rolling_resistance
            self._ground = ((crr, 0.0, 0.0, 0.0),) * 4
            self._roll = self._pitch = 0.0
            return
        point = self.terrain.point
        a = self._a
        g = []
        for wx, wy in self._wheels:
            bx = wx + a  # from the rear axle
            g.append(point(x + bx * c - wy * s, y + bx * s + wy * c))
        self._ground = g
        (_, _, _, h_rl), (_, _, _, h_rr), (_, _, _, h_fl), (_, _, _, h_fr) = g
        self._roll = math.atan((h_rl + h_fl - h_rr - h_fr) / (2.0 * self.vehicle.track_width))
        self._pitch = -math.atan((h_fl + h_fr - h_rl - h_rr) / (2.0 * self.vehicle.wheelbase))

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
        return TrueState(
            self.t, px - a * c, py - a * s, yaw, u, v - a * r, r, self.steer, ax, ay,
            self.wheel_angle_left, self.wheel_angle_right, self._roll, self._pitch,
        )

    # -- stepping -------------------------------------------------------------------------

    def step(self, motor: float, steer_cmd: float, dt: float) -> TrueState:
        """Advance ``dt`` [s] with motor command ``motor`` ∈ [−1, 1] (clipped) and steering
        set-point ``steer_cmd`` [rad] (clamped to ±max_steer); returns the new true state."""
        if not dt > 0.0 or not math.isfinite(dt):
            raise ValueError(f"World.step: dt = {dt!r} must be a positive number of seconds")
        if not (math.isfinite(motor) and math.isfinite(steer_cmd)):
            raise ValueError(f"World.step: motor = {motor!r} and steer_cmd = {steer_cmd!r} must be finite")
        veh = self.vehicle
        phy = self.physics
        n_sub = phy.substeps
        h = dt / n_sub
        if self._servo_cache[0] != h:
            tau = veh.steer_time_constant
            lag = 1.0 - math.exp(-h / tau) if tau > 0.0 else 1.0
            self._servo_cache = (h, lag, veh.max_steer_rate * h)
        _, lag, max_dstep = self._servo_cache
        max_steer = veh.max_steer
        target = max(-max_steer, min(max_steer, steer_cmd))
        cmd = max(-1.0, min(1.0, motor))

        body = self.body
        space = self.space
        m = self._m
        inertia = self._inertia
        a = self._a
        b = self._b
        half_w = veh.track_width / 2.0
        mw = m / 4.0  # mass carried by one wheel [kg]
        nw = mw * GRAVITY  # normal load of one wheel [N]
        mu = self.mu
        fmax_w = mu * nw  # friction limit of one wheel [N]
        f0 = phy.motor_force * cmd / 4.0
        bemf = phy.motor_back_emf / 4.0
        cx = phy.slip_stiffness
        c_alpha = phy.cornering_stiffness
        vmin = phy.min_slip_speed
        n_f = m * GRAVITY * a / (a + b)  # axle loads [N]
        n_r = m * GRAVITY - n_f
        fy_lim_f = mu * n_f
        fy_lim_r = mu * n_r
        radius = veh.wheel_radius
        ground = self._ground
        wheels = self._wheels
        speeds = self.wheel_speeds
        wl = self.wheel_angle_left
        wr = self.wheel_angle_right
        steer = self.steer

        yaw0 = body.angle
        vx0, vy0 = body.velocity
        r0 = body.angular_velocity
        c0, s0 = math.cos(yaw0), math.sin(yaw0)
        pvx0 = vx0 + r0 * a * s0  # rear-axle point velocity, world
        pvy0 = vy0 - r0 * a * c0

        for _ in range(n_sub):
            d = (target - steer) * lag
            if d > max_dstep:
                d = max_dstep
            elif d < -max_dstep:
                d = -max_dstep
            steer += d
            cd = math.cos(steer)
            sd = math.sin(steer)

            yaw = body.angle
            vxw, vyw = body.velocity
            r = body.angular_velocity
            c = math.cos(yaw)
            s = math.sin(yaw)
            u = c * vxw + s * vyw
            v = -s * vxw + c * vyw

            fx_b = 0.0  # body-frame force and yaw moment, all but the lateral tyre forces
            fy_b = 0.0
            mz = 0.0
            fx_front = 0.0  # longitudinal tyre force per axle (for the friction circle)
            fx_rear = 0.0
            for i in range(4):
                wx, wy = wheels[i]
                crr, gx, gy, _ = ground[i]
                # gravity along the slope, world → body frame
                gsx = -nw * (c * gx + s * gy)
                gsy = -nw * (-s * gx + c * gy)
                cvx = u - r * wy  # contact point velocity, body frame
                cvy = v + r * wx
                if i < 2:
                    cw, sw = 1.0, 0.0
                else:
                    cw, sw = cd, sd
                ul = cw * cvx + sw * cvy  # rolling speed along the wheel
                kx = cx / (ul if ul > vmin else (-ul if -ul > vmin else vmin))
                if bemf > 0.0:
                    w = (f0 + kx * ul) / (bemf + kx)
                    fx = kx * (w - ul)
                    if fx > fmax_w:
                        fx = fmax_w
                        w = (f0 - fx) / bemf
                    elif fx < -fmax_w:
                        fx = -fmax_w
                        w = (f0 - fx) / bemf
                else:
                    fx = f0 if -fmax_w <= f0 <= fmax_w else math.copysign(fmax_w, f0)
                    w = ul + fx / kx
                speeds[i] = w
                # rolling resistance: Coulomb, holds the wheel below breakaway
                g_long = cw * gsx + sw * gsy
                need = -(fx + g_long + mw * ul / h)
                rr = crr * nw
                frr = need if -rr <= need <= rr else (rr if need > 0.0 else -rr)
                fl = fx + frr
                fbx = cw * fl + gsx
                fby = sw * fl + gsy
                fx_b += fbx
                fy_b += fby
                mz += wx * fby - wy * fbx
                if i < 2:
                    fx_rear += fx
                else:
                    fx_front += fx

            # lateral slip of the axles, implicit in (v, r) over the substep
            uf = cd * u + sd * (v + b * r)
            au = u if u > vmin else (-u if -u > vmin else vmin)
            auf = uf if uf > vmin else (-uf if -uf > vmin else vmin)
            kr = c_alpha / au
            kf = c_alpha / auf
            kfc = kf * cd * cd
            a11 = m + h * (kfc + kr)
            a12 = h * (m * u + kfc * b - kr * a)
            a21 = h * (kfc * b - kr * a)
            a22 = inertia + h * (kfc * b * b + kr * a * a)
            r1 = m * v + h * (kf * cd * sd * u + fy_b)
            r2 = inertia * r + h * (kf * b * cd * sd * u + mz)
            det = a11 * a22 - a12 * a21
            v1 = (r1 * a22 - a12 * r2) / det
            rr1 = (a11 * r2 - a21 * r1) / det
            fyf = -kf * (-sd * u + cd * (v1 + b * rr1))
            fyr = -kr * (v1 - a * rr1)
            lim = fy_lim_f * fy_lim_f - fx_front * fx_front
            lim = math.sqrt(lim) if lim > 0.0 else 0.0
            if fyf > lim:
                fyf = lim
            elif fyf < -lim:
                fyf = -lim
            lim = fy_lim_r * fy_lim_r - fx_rear * fx_rear
            lim = math.sqrt(lim) if lim > 0.0 else 0.0
            if fyr > lim:
                fyr = lim
            elif fyr < -lim:
                fyr = -lim
            fx_b -= sd * fyf
            fy_b += cd * fyf + fyr
            mz += b * cd * fyf - a * fyr

            body.force = (c * fx_b - s * fy_b, s * fx_b + c * fy_b)
            body.torque = mz
            space.step(h)
            wl += speeds[0] * h / radius
            wr += speeds[1] * h / radius

        self.steer = steer
        self.wheel_angle_left = wl
        self.wheel_angle_right = wr
        self.t += dt

        yaw1 = body.angle
        vx1, vy1 = body.velocity
        r1_ = body.angular_velocity
        c1, s1 = math.cos(yaw1), math.sin(yaw1)
        px, py = body.position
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
        crr = self.scenario.terrain.rolling_resistance if crr is None else crr
        return (self.physics.motor_force * motor - crr * self._m * GRAVITY) / self.physics.motor_back_emf
