"""Two-stage localisation as in the paper's robot_localization set-up (its Figure 2).

* local EKF — wheel odometry (/enc_odom) + IMU 1 + IMU 2 → /odometry/filtered/local:
  smooth, continuous, drifts;
* navsat transform — GPS fix + compass heading + the local estimate at the first fix → the
  transform from UTM to the world frame; every later fix → /odometry/gps (the heading is
  the local EKF's compass-fused yaw at that fix);
* global EKF — the same odometry and IMU inputs plus the GPS positions → /odometry/filtered/global.

The world frame is the odometry frame: origin where the robot stood at start-up; since
both filters fuse absolute compass headings it is local ENU translated there (the navsat
transform absorbs the UTM meridian convergence and scale). Both filters start at
(0, 0, ψ₀), ψ₀ the weighted circular mean of both compasses over ``init_time`` of standstill.

A GPS fix with NaN (or no-fix quality) is dropped and counted, never fused. A fix whose
innovation fails the Mahalanobis gate is rejected and counted; if fixes keep failing for
``gps.gate_reset_after`` seconds the next one re-anchors the position (so a filter that
became overconfident cannot lock itself out forever).

Field-ready options (each off by default: the paper's set-up):

* ``heading_bias.enabled``: the global EKF carries the compass bias b; GPS course over ground
  (two fixes ``course_baseline`` apart, driving straight) observes the yaw, the compasses ψ + b.
  The navsat datum is then tied to true ENU (θ = −γ), not to the compass, so b is observable.
* ``gps.lever_arm_compensation``: the fix is of the mast top, tilted by the IMUs' roll/pitch.
* ``gps.latency_compensation`` = L: a fix is moved forward by the antenna's motion over the last
  L seconds in the local (odometry) filter, rotated into the global frame.
* :meth:`fuse_row`: a camera's view of a mapped row centreline (row-relative measurement).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from collections import deque

from optnav.estimation.config import EKFConfig, IMUFusion
from optnav.estimation.ekf import EKF, A, B, V, W, X, Y, YAW
from optnav.estimation.navsat import NavSatTransform
from optnav.estimation.odometry import OdometryReading, WheelOdometry
from optnav.geometry import wrap_angle
from optnav.messages import FIX_FLOAT, EncoderReading, GPSFix, IMUReading
from optnav.models.camera import attitude_matrix

# The fused tick (:meth:`Localizer.fused_begin`, :func:`optnav.estimation.kernels.fused_fuse`,
# :meth:`Localizer.fused_end`): the 6-state filters' x (6,) and P (6, 6) of the local then the global filter
# in one (84,) state array; constants (52,): the local then the global q² (6 each) and the slot table (8 × 5,
# :meth:`Localizer._init_slots`); the io array: inputs dt local, dt global [s], the present bits, the 8 slot
# values (odometry v, ω; IMU 1 ω, ψ, a; IMU 2 ω, ψ, a; only the present readings' are read), fix to fuse (1/0),
# its world x, y [m], std [m], antenna x, y [m, body], gate; outputs from IO_OUT: accepted 1, rejected 1,
# accepted 2, rejected 2 (without the fix), rejected IMU slots, fix tried, fix accepted, global ω ahead of the
# GPS update [rad/s]; from IO_CALLER, IO_CALLER_SIZE slots for the caller's own kernel.
N_FUSED = 6
IO_OUT = 18
IO_CALLER = IO_OUT + 8
IO_CALLER_SIZE = 16
IO_SIZE = IO_CALLER + IO_CALLER_SIZE
FUSED_LAYOUT = "state (84,) = x1, P1, x2, P2; constants (52,) = q1², q2², slots (8, 5); io (IO_SIZE,)"

HISTORY_S = 3.0  # local poses kept for latency compensation (GPS age, camera age) [s]


@dataclass
class LocalizerCounters:
    gps_fused: int = 0
    gps_rejected: int = 0  # Mahalanobis gate
    gps_dropped_nan: int = 0
    gps_dropped_quality: int = 0
    gps_reanchored: int = 0
    imu_rejected: int = 0
    course_fused: int = 0
    course_rejected: int = 0
    row_fused: int = 0
    row_rejected: int = 0


class Localizer:
    """Feeds sensor messages into the local and global EKFs; call :meth:`step` every tick."""

    def __init__(self, cfg: EKFConfig, odometry: WheelOdometry, antenna_x: float = 0.0, antenna_z: float = 0.0) -> None:
        self.cfg = cfg
        self.odometry = odometry
        self.antenna_x = float(antenna_x)
        self.antenna_z = float(antenna_z)  # mast height, used only with gps.lever_arm_compensation [m]
        self._attitude = (0.0, 0.0)  # last finite IMU (roll, pitch) [rad]
        self._history: deque[tuple[float, float, float, float]] = deque()  # (t, local x, y, yaw)
        self._course_anchor: tuple[float, float, float] | None = None  # (t, x, y) of the fix a course starts at
        self._course_max_w = 0.0
        self.navsat = NavSatTransform()
        self.counters = LocalizerCounters()
        self.local: EKF | None = None
        self.global_: EKF | None = None
        self._t0: float | None = None
        self._heading_sum = np.zeros(2)  # Σ w·(cos, sin) of compass readings before init
        self._yaw0: float | None = None
        self._reject_since: float | None = None  # first fix of the current run of gated-out fixes
        self.last_odom: OdometryReading | None = None
        # the compiled kernels (any state size: the heading-bias state too; any ground-plane antenna
        # point: the tilted mast's lever arm too); the NumPy reference with backend = "numpy"
        self._fast = cfg.backend == "numba"
        self._fusable = False
        if self._fast:
            self._init_slots()

    # ------------------------------------------------------------------ state

    @property
    def initialized(self) -> bool:
        return self.global_ is not None

    @property
    def ready(self) -> bool:
        """Initialised and the navsat datum is set (the world frame is tied to the earth)."""
        return self.initialized and self.navsat.ready

    @property
    def pose(self) -> np.ndarray:
        """Global estimate (x, y, yaw) in the world frame."""
        assert self.global_ is not None, "localizer not initialised yet"
        return self.global_.pose

    @property
    def speed(self) -> float:
        assert self.global_ is not None
        return float(self.global_.x[V])

    # ------------------------------------------------------------------ the tick

    def step(
        self,
        t: float,
        gps: GPSFix | None = None,
        imu1: IMUReading | None = None,
        imu2: IMUReading | None = None,
        encoders: EncoderReading | None = None,
    ) -> None:
        """Fuse whatever readings arrived at time ``t`` [s]."""
        odo = self.odometry.update(encoders) if encoders is not None else None
        if odo is not None:
            self.last_odom = odo
        if self._t0 is None:
            self._t0 = t
        if not self.initialized:
            for imu, fus in ((imu1, self.cfg.imu1), (imu2, self.cfg.imu2)):
                if imu is not None and fus.enabled and fus.fuse_heading and math.isfinite(imu.heading):
                    w = 1.0 / fus.heading_sigma**2
                    self._heading_sum += w * np.array([math.cos(imu.heading), math.sin(imu.heading)])
            if t - self._t0 + 1e-9 >= self.cfg.init_time and np.any(self._heading_sum != 0.0):
                self._initialize(t)
            else:
                return
        if self._fast:
            self._predict_and_fuse(t, odo, imu1, imu2)
        else:
            for f in (self.local, self.global_):
                f.predict(t)
                self._fuse_odometry(f, odo)
                for imu, fus in ((imu1, self.cfg.imu1), (imu2, self.cfg.imu2)):
                    self._fuse_imu(f, imu, fus)
        self._deviation_noise()
        for imu in (imu2, imu1):  # imu1's attitude wins when both have one
            if imu is not None and math.isfinite(imu.roll) and math.isfinite(imu.pitch):
                self._attitude = (imu.roll, imu.pitch)
        c = self.cfg
        if c.gps.latency_compensation > 0.0 or c.heading_bias.enabled or self.keep_history:
            h = self._history
            lx = self.local.x
            h.append((t, float(lx[X]), float(lx[Y]), float(lx[YAW])))
            while len(h) > 2 and h[0][0] < t - HISTORY_S:
                h.popleft()
            self._course_max_w = max(self._course_max_w, abs(float(self.global_.x[W])))
        if gps is not None:
            self._fuse_gps(t, gps)

    keep_history = False  # set by a navigator that calls fuse_row (camera latency)

    def local_pose_at(self, t: float) -> np.ndarray:
        """The local filter's pose (x, y, yaw) at time ``t`` [s], linear between the kept ticks
        (the oldest / newest one outside them)."""
        h = self._history
        if not h:
            return self.local.pose
        ts = np.fromiter((e[0] for e in h), float, len(h))
        if t >= ts[-1]:
            return np.array(h[-1][1:])
        if t <= ts[0]:
            return np.array(h[0][1:])
        i = int(np.searchsorted(ts, t))
        w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        a, b = h[i - 1], h[i]
        return np.array([a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]), a[3] + w * wrap_angle(b[3] - a[3])])

    def _initialize(self, t: float) -> None:
        c = self.cfg
        self._yaw0 = math.atan2(self._heading_sum[1], self._heading_sum[0])
        x0 = [0.0, 0.0, self._yaw0, 0.0, 0.0, 0.0]
        sig = [c.initial_sigma_xy, c.initial_sigma_xy, math.radians(c.initial_sigma_yaw_deg), c.initial_sigma_v, 0.05, 0.2]
        self.local = EKF(c.process_noise, x0, sig, t0=t)
        hb = c.heading_bias
        self.global_ = EKF(c.process_noise, x0, sig, t0=t,
                           heading_bias_sigma0=math.radians(hb.initial_sigma_deg) if hb.enabled else None,
                           heading_bias_q=math.radians(hb.random_walk_deg),
                           gps_bias_sigma0=c.gps.bias_sigma if c.gps.bias_state else None,
                           gps_bias_q=c.gps.bias_sigma * math.sqrt(2.0 / c.gps.bias_tau))

    # ------------------------------------------------------------------ the compiled path (ekf.backend = "numba")

    def _init_slots(self) -> None:
        """The tick's direct observations as fixed slots, in the reference's order: odometry
        v, ω; IMU 1 ω, ψ, a; IMU 2 ω, ψ, a (:func:`optnav.estimation.kernels.predict_and_fuse`)."""
        from optnav.estimation import kernels

        self._kernels = kernels
        c = self.cfg
        o, i1, i2 = c.odometry, c.imu1, c.imu2
        on = [o.enabled and o.fuse_speed, o.enabled and o.fuse_yaw_rate]
        for f in (i1, i2):
            on += [f.enabled and f.fuse_yaw_rate, f.enabled and f.fuse_heading, f.enabled and f.fuse_accel]
        self._slots = np.column_stack([
            [V, W, W, YAW, A, W, YAW, A],
            [o.speed_sigma, o.yaw_rate_sigma, i1.yaw_rate_sigma, i1.heading_sigma, i1.accel_sigma,
             i2.yaw_rate_sigma, i2.heading_sigma, i2.accel_sigma],
            [o.gate, o.gate, i1.gate, i1.gate, i1.gate, i2.gate, i2.gate, i2.gate],
            [0, 0, 1, 1, 1, 1, 1, 1],
            on,
        ]).astype(float)
        self._z = np.zeros(8)
        self._io = np.zeros(IO_SIZE)  # the fused tick's in/out array (FUSED_LAYOUT)
        self._fused_state: np.ndarray | None = None  # (84,): both filters' x and P (fused_arrays)
        self._fusable = c.gps.latency_compensation <= 0.0 and not c.heading_bias.enabled and not c.gps.bias_state
        self._lever_arm = c.gps.lever_arm_compensation and self.antenna_z > 0.0  # antenna_offset's own test

    def _predict_and_fuse(self, t: float, odo: OdometryReading | None, imu1: IMUReading | None, imu2: IMUReading | None) -> None:
        present = 0
        z = self._z
        z.fill(math.nan)
        if odo is not None:
            present = 1
            z[0], z[1] = odo.speed, odo.yaw_rate
        if imu1 is not None:
            present |= 2
            z[2], z[3], z[4] = imu1.gyro_z, imu1.heading, imu1.accel_x
        if imu2 is not None:
            present |= 4
            z[5], z[6], z[7] = imu2.gyro_z, imu2.heading, imu2.accel_x
        t = float(t)
        lf, gf = self.local, self.global_
        dl, dg = t - lf.t, t - gf.t
        al, rl, ag, rg, ri = self._kernels.fuse_both(lf.x, lf.P, lf.q2, dl, gf.x, gf.P, gf.q2, dg, self._slots, z, present,
                                                     B if gf.has_bias else -1)
        if dl > 0.0:
            lf.t = t
        if dg > 0.0:
            gf.t = t
        lf.accepted += al
        lf.rejected += rl
        gf.accepted += ag
        gf.rejected += rg
        self.counters.imu_rejected += ri

    # ------------------------------------------------------------------ the fused tick (one compiled call with the caller's own work)

    @property
    def fusable(self) -> bool:
        """Can a tick run as one compiled call (:meth:`fused_begin` → a kernel that calls
        :func:`optnav.estimation.kernels.fused_fuse` → :meth:`fused_end`)? The compiled backend, initialised,
        the navsat datum set, and no option that reads the filters between their fusion and the GPS fix
        (``gps.latency_compensation``, ``heading_bias``: the 6-state filters only)."""
        return self._fusable and self.global_ is not None and self.navsat._fwd is not None

    def fused_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(state, constants, io) of the fused tick (:data:`FUSED_LAYOUT`): ``state`` (84,) holds both filters'
        x and P, which the :class:`EKF` objects then read as views of it; a filter whose arrays were replaced
        since (a NumPy update rebinds them) is copied back in first."""
        st = self._fused_state
        if st is None:
            st = self._fused_state = np.empty(2 * (N_FUSED + N_FUSED * N_FUSED))
            q = np.concatenate([self.local.q2, self.global_.q2, self._slots.ravel()])
            self._fused_const = q
            self._fused_views: tuple[np.ndarray, ...] = ()
            io = self._io
            io[11] = 0.0  # no fix yet
            io[15], io[16] = self.antenna_x, 0.0  # antenna_offset without the lever arm (fused_begin sets it with)
            io[17] = self.cfg.gps.gate
        lf, gf = self.local, self.global_
        v = self._fused_views
        if not v or lf.x is not v[0] or lf.P is not v[1] or gf.x is not v[2] or gf.P is not v[3]:
            views = []
            for f, o in ((lf, 0), (gf, N_FUSED + N_FUSED * N_FUSED)):
                st[o:o + N_FUSED] = f.x
                st[o + N_FUSED:o + N_FUSED + N_FUSED * N_FUSED] = f.P.ravel()
                f.x = st[o:o + N_FUSED]
                f.P = st[o + N_FUSED:o + N_FUSED + N_FUSED * N_FUSED].reshape(N_FUSED, N_FUSED)
                views += [f.x, f.P]
            self._fused_views = tuple(views)
        return st, self._fused_const, self._io

    def fused_begin(self, t: float, gps: GPSFix | None, imu1: IMUReading | None, imu2: IMUReading | None,
                    encoders: EncoderReading | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The first half of :meth:`step` on the fused path (only while :attr:`fusable`): the odometry, the
        attitude, the fix's checks and its world position (pyproj), into the io array; returns
        :meth:`fused_arrays` for the kernel (inputs of :data:`FUSED_LAYOUT` filled)."""
        arrays = self.fused_arrays()
        io = arrays[2]
        odo = self.odometry.update(encoders) if encoders is not None else None
        present = 0
        if odo is not None:
            self.last_odom = odo
            present = 1
            io[3] = odo.speed
            io[4] = odo.yaw_rate
        if imu1 is not None:
            present |= 2
            io[5] = imu1.gyro_z
            io[6] = imu1.heading
            io[7] = imu1.accel_x
        if imu2 is not None:
            present |= 4
            io[8] = imu2.gyro_z
            io[9] = imu2.heading
            io[10] = imu2.accel_x
        if self._lever_arm:  # the attitude tilts the mast (antenna_offset); read by nothing else
            self._deviation_noise()
        for imu in (imu2, imu1):  # imu1's attitude wins when both have one
                if imu is not None and math.isfinite(imu.roll) and math.isfinite(imu.pitch):
                    self._attitude = (imu.roll, imu.pitch)
        io[2] = present  # the kernel reads only the slots of the readings present
        lf, gf = self.local, self.global_
        dl = t - lf.t
        dg = t - gf.t
        io[0] = dl
        io[1] = dg
        if dl > 0.0:
            lf.t = float(t)
        if dg > 0.0:
            gf.t = float(t)
        if gps is not None:  # the fix slots (the kernel clears the flag): the antenna and the gate are set once, in fused_arrays
            g = self.cfg.gps
            lat, lon = gps.lat, gps.lon
            if not (math.isfinite(lat) and math.isfinite(lon)):
                self.counters.gps_dropped_nan += 1
            elif gps.quality not in g.fix_qualities or gps.quality == 0:
                self.counters.gps_dropped_quality += 1
            elif g.enabled:
                x, y = self.navsat.to_world(lat, lon)
                sigma = gps.sigma
                sigma = sigma if (g.use_reported_sigma and math.isfinite(sigma) and sigma > 0) else g.sigma
                io[11] = 1.0
                io[12] = x
                io[13] = y
                io[14] = max(sigma * g.sigma_scale, g.sigma_floor)
                if self._lever_arm:
                    io[15], io[16] = self.antenna_offset()
        return arrays

    def fused_end(self, t: float, out: list[float]) -> bool:
        """The second half of :meth:`step` after the kernel ran: ``out`` the io array's outputs from
        ``IO_OUT`` (a list: accepted 1, rejected 1, accepted 2, rejected 2, rejected IMU, fix tried, fix
        accepted, ω ahead of the GPS update, …). The counters, the kept history, a re-anchoring after a run of
        gated-out fixes. Returns whether the global state changed after the kernel read it (re-anchored)."""
        acc1, rej1, acc2, rej2, rej_imu, fix, ok, w = out[:8]
        lf, gf = self.local, self.global_
        lf.accepted += int(acc1)
        lf.rejected += int(rej1)
        if rej_imu:
            self.counters.imu_rejected += int(rej_imu)
        if self.keep_history:
            h = self._history
            lx = lf.x
            h.append((t, float(lx[X]), float(lx[Y]), float(lx[YAW])))
            while len(h) > 2 and h[0][0] < t - HISTORY_S:
                h.popleft()
            self._course_max_w = max(self._course_max_w, abs(w))
        if not fix:
            gf.accepted += int(acc2)
            gf.rejected += int(rej2)
            return False
        if ok:
            gf.accepted += int(acc2) + 1
            gf.rejected += int(rej2)
            self.counters.gps_fused += 1
            self._reject_since = None
            return False
        gf.accepted += int(acc2)
        gf.rejected += int(rej2) + 1
        self.counters.gps_rejected += 1
        if self._reject_since is None:
            self._reject_since = t
        elif t - self._reject_since >= self.cfg.gps.gate_reset_after:
            io = self._io
            gf.reset_position((float(io[12]), float(io[13])), float(io[14]), float(io[15]))
            self.counters.gps_reanchored += 1
            self._reject_since = None
            return True
        return False

    def _update_position(self, xy: tuple[float, float], sigma: float, gate: float, ax: float, ay: float) -> bool:
        f = self.global_
        if not self._fast or f.gps_bias_index is not None:  # the compiled update has no GNSS error states
            return f.update_position(xy, sigma, ax, gate=gate, antenna_y=ay)[0]
        ok, _ = self._kernels.update_position(f.x, f.P, float(xy[0]), float(xy[1]), float(sigma), float(ax), float(gate), float(ay))
        if ok:
            f.accepted += 1
        else:
            f.rejected += 1
        return ok

    # ------------------------------------------------------------------ the reference path (ekf.backend = "numpy")

    def _fuse_odometry(self, f: EKF, odo: OdometryReading | None) -> None:
        o = self.cfg.odometry
        if odo is None or not o.enabled:
            return
        idx, z, sg = [], [], []
        if o.fuse_speed:
            idx.append(V), z.append(odo.speed), sg.append(o.speed_sigma)
        if o.fuse_yaw_rate:
            idx.append(W), z.append(odo.yaw_rate), sg.append(o.yaw_rate_sigma)
        if idx:
            f.update_state(idx, z, sg, gate=o.gate)

    def _fuse_imu(self, f: EKF, imu: IMUReading | None, fus: IMUFusion) -> None:
        if imu is None or not fus.enabled:
            return
        if fus.fuse_yaw_rate and math.isfinite(imu.gyro_z):
            ok, _ = f.update_state([W], [imu.gyro_z], [fus.yaw_rate_sigma], gate=fus.gate)
            self.counters.imu_rejected += not ok
        if fus.fuse_heading and math.isfinite(imu.heading):
            ok, _ = f.update_compass(imu.heading, fus.heading_sigma, gate=fus.gate)
            self.counters.imu_rejected += not ok
        if fus.fuse_accel and math.isfinite(imu.accel_x):
            ok, _ = f.update_state([A], [imu.accel_x], [fus.accel_sigma], gate=fus.gate)
            self.counters.imu_rejected += not ok

    def _fuse_gps(self, t: float, fix: GPSFix) -> None:
        g = self.cfg.gps
        if not (math.isfinite(fix.lat) and math.isfinite(fix.lon)):
            self.counters.gps_dropped_nan += 1
            return
        if fix.quality not in g.fix_qualities or fix.quality == 0:
            self.counters.gps_dropped_quality += 1
            return
        if not g.enabled:
            return
        if not self.navsat.ready:
            # datum heading: the local filter's yaw at this fix. It is an absolute (compass
            # referenced) heading, since the local EKF fuses both compasses, and less noisy than
            # one raw IMU reading; using the very pose the transform anchors also keeps the
            # world frame's rotation exactly −γ (ENU), so later compass readings agree with it.
            pose = self.local.pose
            # with the bias state the frame is tied to true ENU (θ = −γ), whatever the compass says:
            # otherwise the frame would inherit the compass's bias and GPS could never reveal it
            heading = float(pose[2]) if not self.cfg.heading_bias.enabled else float(self.global_.x[YAW])
            if self.cfg.heading_bias.enabled:
                pose = self.global_.pose
            self.navsat.set_datum(fix.lat, fix.lon, heading, pose, self.antenna_x)
        x, y = self.navsat.to_world(fix.lat, fix.lon)
        sigma = fix.sigma if (g.use_reported_sigma and math.isfinite(fix.sigma) and fix.sigma > 0) else g.sigma
        sigma = max(sigma * g.sigma_scale, g.sigma_floor)
        ax, ay = self.antenna_offset()
        if g.latency_compensation > 0.0:
            x, y = self._propagate_fix(t, x, y, g.latency_compensation, ax, ay)
        if self.cfg.heading_bias.enabled:
            self._fuse_course(t, x, y, sigma)
        self._float_bias_noise(t, fix.quality)
        if self._fast:
            ok = self._update_position((x, y), sigma, g.gate, ax, ay)
        else:
            ok, _ = self.global_.update_position((x, y), sigma, ax, gate=g.gate, antenna_y=ay)
        if ok:
            self.counters.gps_fused += 1
            self._reject_since = None
            return
        self.counters.gps_rejected += 1
        if self._reject_since is None:
            self._reject_since = t
        elif t - self._reject_since >= g.gate_reset_after:
            self.global_.reset_position((x, y), sigma, ax)
            self.counters.gps_reanchored += 1
            self._reject_since = None

    # ------------------------------------------------------------------ field-ready options

    _last_fix_t: float | None = None
    _last_yaw: float | None = None

    def _deviation_noise(self) -> None:
        """``heading_bias.deviation_deg``: the compass bias b's variance grows by (2 dev)² / π per radian the
        estimate turned since the last tick (a compass deviation B sin ψ + C cos ψ changes by up to 2 dev over a
        half turn: Bowditch, *The American Practical Navigator*, ch. 6), so b is re-learned after a turn."""
        hb = self.cfg.heading_bias
        if not hb.enabled or hb.deviation_deg <= 0.0:
            return
        f = self.global_
        yaw, last = float(f.x[YAW]), self._last_yaw
        self._last_yaw = yaw
        if last is not None:
            f.P[B, B] += (2.0 * math.radians(hb.deviation_deg)) ** 2 / math.pi * abs(wrap_angle(yaw - last))

    def _float_bias_noise(self, t: float, quality: int) -> None:
        """With ``gps.bias_state``: while floating, the GNSS error states take the float solution's wander,
        the Gauss-Markov increment 2σ²Δt/τ of ``bias_float_sigma``, ``bias_float_tau`` since the last fix
        (the states' own random walk is the RTK fix's)."""
        g = self.cfg.gps
        i = self.global_.gps_bias_index
        last, self._last_fix_t = self._last_fix_t, t
        if i is None or quality != FIX_FLOAT or last is None or g.bias_float_sigma <= 0.0:
            return
        dq = 2.0 * g.bias_float_sigma**2 * max(t - last, 0.0) / g.bias_float_tau
        self.global_.P[i, i] += dq
        self.global_.P[i + 1, i + 1] += dq

    def antenna_offset(self) -> tuple[float, float]:
        """The antenna's ground-plane offset (x, y) from the rear axle [m, body frame]: (antenna_x, 0),
        or with ``gps.lever_arm_compensation`` the mast top (antenna_x, 0, antenna_z) tilted by the
        IMU's last roll and pitch, R_y(pitch) R_x(roll) · (a, 0, h) — the sensor's own lever-arm law."""
        if not self.cfg.gps.lever_arm_compensation or self.antenna_z <= 0.0:
            return self.antenna_x, 0.0
        bx, by, _ = attitude_matrix(*self._attitude) @ np.array([self.antenna_x, 0.0, self.antenna_z])
        return float(bx), float(by)

    def _propagate_fix(self, t: float, x: float, y: float, age: float, ax: float, ay: float) -> tuple[float, float]:
        """Move a fix of the antenna at t − ``age`` to time t: + the antenna's displacement in the local
        filter over that time, rotated into the global frame (ψ_global − ψ_local now)."""
        then, now = self.local_pose_at(t - age), self.local.pose

        def antenna(p: np.ndarray) -> np.ndarray:
            c, s = math.cos(p[2]), math.sin(p[2])
            return np.array([p[0] + ax * c - ay * s, p[1] + ax * s + ay * c])

        d = antenna(now) - antenna(then)
        r = wrap_angle(float(self.global_.x[YAW]) - float(now[2]))
        c, s = math.cos(r), math.sin(r)
        return x + c * d[0] - s * d[1], y + s * d[0] + c * d[1]

    def _fuse_course(self, t: float, x: float, y: float, sigma: float) -> None:
        """GPS course over ground between this fix and the anchor fix, once they are a baseline apart
        while driving forward and straight (|ω| stayed low): observes ψ in the bias-carrying filter."""
        hb = self.cfg.heading_bias
        a = self._course_anchor
        if a is None or float(self.global_.x[V]) < hb.course_min_speed:
            self._course_anchor, self._course_max_w = (t, x, y), 0.0
            return
        d = math.hypot(x - a[1], y - a[2])
        if d < hb.course_baseline:
            return
        if self._course_max_w <= hb.course_max_yaw_rate:
            course = math.atan2(y - a[2], x - a[1])
            sig = max(math.sqrt(2.0) * sigma / d, math.radians(hb.course_sigma_floor_deg))
            ok, _ = self.global_.update_course(course, sig, gate=hb.course_gate)
            if ok:
                self.counters.course_fused += 1
            else:
                self.counters.course_rejected += 1
        self._course_anchor, self._course_max_w = (t, x, y), 0.0

    def fuse_row(self, t_frame: float, offset: float, heading: float, p0: np.ndarray, row_yaw: float,
                 sigma_offset: float, sigma_heading: float, gate: float = math.inf) -> bool:
        """A camera frame taken at ``t_frame`` [s] saw the row centreline at ``offset`` [m] (its y at the
        robot origin) and ``heading`` [rad] (robot frame then); the mapped centreline through ``p0``
        with direction ``row_yaw`` (global frame). The view is carried to now by the local filter's
        motion since the frame (camera latency), then fused as a row-relative measurement."""
        if self.global_ is None:
            return False
        then, now = self.local_pose_at(t_frame), self.local.pose
        pts = np.array([[0.0, offset], [math.cos(heading), offset + math.sin(heading)]])
        c, s = math.cos(then[2]), math.sin(then[2])
        w = then[:2] + pts @ np.array([[c, s], [-s, c]])
        c, s = math.cos(now[2]), math.sin(now[2])
        d = (w - now[:2]) @ np.array([[c, -s], [s, c]])
        h_now = math.atan2(d[1, 1] - d[0, 1], d[1, 0] - d[0, 0])
        if abs(math.cos(h_now)) < 0.5:
            return False
        y_now = d[0, 1] - d[0, 0] * math.tan(h_now)  # the line's y at x = 0
        ok, _ = self.global_.update_row(y_now, h_now, p0, row_yaw, sigma_offset, sigma_heading, gate=gate)
        if ok:
            self.counters.row_fused += 1
        else:
            self.counters.row_rejected += 1
        return ok
