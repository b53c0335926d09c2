"""Simulated sensors of the paper's rover: RTK-GPS, two IMUs and rear-wheel encoders.

Every sensor draws from its own ``np.random.Generator`` (children of one
``SeedSequence(seed)``, in a fixed order), so enabling or re-configuring one sensor never
changes another's noise.

* **RTK-GPS** (``cfg.gps``): antenna ``vehicle.antenna_x`` ahead of the rear-axle midpoint, reported
  as latitude/longitude through :meth:`optnav.geo.GeoReference.to_latlon` (pyproj). Noise is
  per axis (east, north): σ = ``sigma_fix`` with an RTK fix (quality 4). RTK float (quality 5)
  comes in Markov episodes (entered with ``float_probability`` per second, mean length
  ``float_duration``); while floating the error is a per-episode offset plus white noise,
  together of std ``sigma_float`` per axis (``float_model = "white"``), or, with ``"drift"``, an
  offset that starts at zero when the fix is lost and wanders as a Gauss–Markov process (std
  ``sigma_float``, time constant ``float_tau``) plus ``sigma_fix`` white noise. Multipath: jumps of ``multipath_magnitude`` in a
  random direction lasting ``multipath_duration``, at ``multipath_rate`` per minute, that the
  receiver does not flag. Scheduled ``outages`` give no fix (None). With ``nan_probability``
  a fix carries NaN lat/lon (a receiver glitch that consumers must drop).
  Slow wander (``correlated_sigma`` > 0): a first-order Gauss–Markov error per axis,
  b_k = φ b_{k−1} + σ √(1−φ²) w_k with φ = exp(−Δt / ``correlated_tau``), started from its
  stationary law N(0, σ²) and added to every fix (fix and float alike): the few-cm error of
  RTK positions that drifts over minutes (residual atmosphere, multipath, base-station
  position) and that no filter can average away. It has its own stream (a fifth child of
  the sensor seed), so switching it on leaves every other draw unchanged.
  Lever arm (``vehicle.antenna_z`` > 0): the antenna sits at body point (antenna_x, 0, h) and
  the chassis attitude (``TrueState.roll``, ``pitch``) tilts it, p = R_yaw · R_y(pitch) R_x(roll)
  · (antenna_x, 0, h): a roll φ (left side up) moves the fix h sin φ to the right.
  Latency (``gps.latency`` = L > 0): a fix emitted at t (its ``GPSFix.t``, the time the
  navigator receives it) reports where the antenna was at t − L (linear interpolation between
  the ticks :meth:`SensorSuite.read` saw). Between outputs (every 1 / ``rate_hz``) there is no
  new fix; consumers hold the last one.
* **IMU** (``cfg.imu1``, ``cfg.imu2`` when ``imu2_enabled``; mounted over the rear axle):
  gyro z = yaw rate + constant bias (drawn once, std ``gyro_bias_sigma``) + white noise;
  body accelerations x/y (``TrueState.ax, ay``) the same way, plus gravity through the chassis
  tilt when ``tilt_gravity``; compass heading = yaw + ``heading_bias_deg`` + ``declination_deg``
  + B sin ψ + C cos ψ + D sin 2ψ + E cos 2ψ (``deviation_[bcde]_deg``, ψ the true yaw: the
  compass deviation series of Bowditch, *The American Practical Navigator*, ch. 6 — one-cycle
  terms from hard iron, two-cycle from soft iron) + white noise, wrapped to (−π, π]; roll and
  pitch (an AHRS's attitude output) = the chassis attitude + white noise ``attitude_sigma_deg``.
* **Encoders** (``cfg.encoders``): accumulated quadrature counts of the rear wheels,
  floor(angle / 2π · ``vehicle.encoder_ticks_per_rev``), from the world's wheel rotation angles — which include
  tyre slip, so wheel spin shows up as extra ticks.

Each sensor emits at its own rate: :meth:`SensorSuite.read` returns a reading for a sensor
when its next sample time has been reached, else None for that key.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from optnav.geometry import TWO_PI, wrap_angle
from optnav.messages import FIX_FLOAT, FIX_RTK, EncoderReading, GPSFix, IMUReading, TrueState, builder
from optnav.models.vehicle import VehicleParams
from optnav.sim2d.config import IMUConfig, SensorsConfig
from optnav.sim2d.terrain import GRAVITY

_EPS_T = 1e-9  # [s] tolerance in the sample schedule
# the readings' positional builders (every field, in order: no per-field object.__setattr__ a tick)
_IMU_READING, _ENCODER_READING, _GPS_FIX = builder(IMUReading), builder(EncoderReading), builder(GPSFix)

def _point_inverse(geo: Any) -> Any:
    """``(x, y) [m] -> (lon, lat) [deg]`` of one point: the point path ``Transformer.transform`` itself
    takes for two floats (pyproj ≥ 3.1: ``_transformer._transform_point``), without that wrapper; else
    ``geo.to_latlon`` (a GeoReference without pyproj's internals, or another georeference)."""
    inv = getattr(getattr(geo, "_inv", None), "_transformer", None)
    point = getattr(inv, "_transform_point", None)
    if point is None:
        return lambda x, y: tuple(reversed(geo.to_latlon(x, y)))
    from pyproj.enums import TransformDirection

    forward = TransformDirection.FORWARD

    def to_lonlat(x: float, y: float) -> Any:
        return point(inx=x, iny=y, inz=None, intime=None, direction=forward, radians=False, errcheck=False)

    return to_lonlat


class _Schedule:
    """Sample times k / rate; due once per call when the next sample time has passed."""

    __slots__ = ("period", "next")

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz
        self.next = 0.0

    def due(self, t: float) -> bool:
        if t + _EPS_T < self.next:
            return False
        self.next += self.period
        if self.next <= t + _EPS_T:  # caller slower than the sensor: skip to the next slot
            self.next = self.period * (math.floor((t + _EPS_T) / self.period) + 1.0)
        return True


class _Draws:
    """Rows of pre-drawn numbers (4 normals, or 4 normals + 4 uniforms) from one stream.

    Drawing in blocks keeps the per-reading cost to a list index; the sequence is fixed by
    the seed alone."""

    __slots__ = ("rng", "uniform", "rows", "i")
    BLOCK = 512

    def __init__(self, rng: np.random.Generator, uniform: bool = False) -> None:
        self.rng = rng
        self.uniform = uniform
        self.rows: list = []
        self.i = 0

    def next(self) -> list[float]:
        if self.i >= len(self.rows):
            n = self.rng.standard_normal((self.BLOCK, 4))
            if self.uniform:
                n = np.hstack([n, self.rng.random((self.BLOCK, 4))])
            self.rows = n.tolist()
            self.i = 0
        row = self.rows[self.i]
        self.i += 1
        return row


class _IMU:
    def __init__(self, cfg: IMUConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.schedule = _Schedule(cfg.rate_hz)
        self.gyro_bias = float(rng.normal(0.0, cfg.gyro_bias_sigma))
        self.accel_bias = (float(rng.normal(0.0, cfg.accel_bias_sigma)), float(rng.normal(0.0, cfg.accel_bias_sigma)))
        self.heading_offset = math.radians(cfg.heading_bias_deg + cfg.declination_deg)
        self._deviation = tuple(math.radians(v) for v in (cfg.deviation_b_deg, cfg.deviation_c_deg,
                                                          cfg.deviation_d_deg, cfg.deviation_e_deg))
        self._deviates = any(self._deviation)
        self._tilt = bool(cfg.tilt_gravity)
        self._draws = _Draws(rng)
        self._gs = cfg.gyro_sigma
        self._as = cfg.accel_sigma
        self._hs = math.radians(cfg.heading_sigma_deg)
        # roll / pitch noise from a stream spawned off this IMU's (spawning draws nothing: the other
        # readings' numbers stay what they were before the IMU had an attitude output)
        self._att_sigma = math.radians(cfg.attitude_sigma_deg)
        self._att_draws = _Draws(rng.spawn(1)[0]) if self._att_sigma > 0.0 else None

    def read(self, s: TrueState) -> IMUReading:
        n0, n1, n2, n3 = self._draws.next()
        ax, ay = s.ax, s.ay
        if self._tilt:  # specific force: gravity leaks in through the chassis tilt
            ax -= GRAVITY * math.sin(s.pitch)
            ay += GRAVITY * math.sin(s.roll)
        att = self._att_draws
        if att is not None:
            a0, a1, _, _ = att.next()
        else:
            a0 = a1 = 0.0
        yaw = s.yaw
        bx, by = self.accel_bias
        return _IMU_READING(  # IMUReading(t, gyro_z, accel_x, accel_y, heading, roll, pitch)
            s.t,
            s.yaw_rate + self.gyro_bias + self._gs * n0,
            ax + bx + self._as * n1,
            ay + by + self._as * n2,
            wrap_angle(yaw + self.heading_offset + self._hs * n3 + (self.deviation(yaw) if self._deviates else 0.0)),
            s.roll + self._att_sigma * a0,
            s.pitch + self._att_sigma * a1,
        )

    def deviation(self, yaw: float) -> float:
        """Heading-dependent compass error [rad] at true yaw ``yaw`` [rad]: B sin ψ + C cos ψ + D sin 2ψ + E cos 2ψ."""
        b, c, d, e = self._deviation
        return b * math.sin(yaw) + c * math.cos(yaw) + d * math.sin(2.0 * yaw) + e * math.cos(2.0 * yaw)


class SensorSuite:
    """All sensors of one rover. ``read(truth)`` at every control tick.

    Counters (ints): ``gps_fixes`` (fixes emitted, NaN ones included), ``gps_outage_ticks``
    (GPS samples lost to outages), ``gps_float_fixes``, ``gps_nan_fixes``,
    ``multipath_events``; :meth:`counters` returns them as a dict.
    """

    def __init__(self, cfg: SensorsConfig, vehicle: VehicleParams, geo: Any, seed: int) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.geo = geo
        # spawn(5): the first four children are those of spawn(4), so older draws stay put
        rng_gps, rng_imu1, rng_imu2, rng_enc, rng_wander = (
            np.random.default_rng(s) for s in np.random.SeedSequence([int(seed), 0x5E4505]).spawn(5)
        )
        g = cfg.gps
        self._gps_draws = _Draws(rng_gps, uniform=True)
        self._gps_sched = _Schedule(g.rate_hz)
        period = self._gps_sched.period
        self._p_float_enter = 1.0 - (1.0 - g.float_probability) ** period if g.float_duration > 0.0 else 0.0
        self._p_float_exit = 1.0 - math.exp(-period / g.float_duration) if g.float_duration > 0.0 else 1.0
        self._p_multipath = 1.0 - math.exp(-g.multipath_rate / 60.0 * period)
        self._outages = tuple((o.start, o.start + o.duration) for o in g.outages)
        self._floating = False
        self._float_offset = (0.0, 0.0)
        # 'drift' float: (phi, sigma sqrt(1 - phi^2)) of the offset's Gauss-Markov step per fix period
        phi = math.exp(-period / g.float_tau)
        self._drift = (phi, g.sigma_float * math.sqrt(1.0 - phi * phi)) if g.float_model == "drift" else None
        self._multipath_until = -math.inf
        self._multipath_jump = (0.0, 0.0)
        self._wander = None  # (east, north) Gauss-Markov error [m] and the time it refers to
        if g.correlated_sigma > 0.0:
            self._wander_draws = _Draws(rng_wander)
            n = self._wander_draws.next()
            self._wander = [g.correlated_sigma * n[0], g.correlated_sigma * n[1], None]
        self._lever = vehicle.antenna_z > 0.0
        self._to_lonlat = _point_inverse(geo)
        self._latency = g.latency
        self._history: deque[tuple[float, float, float]] = deque()  # (t, antenna x, y) for the latency
        self.imu1 = _IMU(cfg.imu1, rng_imu1)
        self.imu2 = _IMU(cfg.imu2, rng_imu2) if cfg.imu2_enabled else None
        self._enc_sched = _Schedule(cfg.encoders.rate_hz)
        self._ticks_per_rad = vehicle.encoder_ticks_per_rev / TWO_PI
        del rng_enc  # encoders are noise-free counters; the stream is reserved so others stay put
        self.gps_fixes = 0
        self.gps_outage_ticks = 0
        self.gps_float_fixes = 0
        self.gps_nan_fixes = 0
        self.multipath_events = 0

    # -- readings -------------------------------------------------------------------------

    def read(self, truth: TrueState) -> dict[str, Any]:
        """Readings due at ``truth.t``: {'gps', 'imu1', 'imu2', 'encoders'}, None when not due
        (or, for 'gps', during an outage)."""
        gps, imu1, imu2, encoders = self.readings(truth)
        return {"gps": gps, "imu1": imu1, "imu2": imu2, "encoders": encoders}

    def readings(self, truth: TrueState) -> tuple[Any, Any, Any, Any]:
        """:meth:`read` as the tuple (gps, imu1, imu2, encoders): the runner's every-tick call."""
        t = truth.t
        te = t + _EPS_T
        if self._latency > 0.0:
            h = self._history
            h.append((t, *self.antenna_position(truth)))
            while len(h) > 2 and h[1][0] <= t - self._latency - _EPS_T:
                h.popleft()
        # a schedule's due() only when its sample time has come (the same test due() starts with)
        sched = self._gps_sched
        gps = self._gps(truth) if te >= sched.next and sched.due(t) else None
        i1 = self.imu1
        imu1 = i1.read(truth) if te >= i1.schedule.next and i1.schedule.due(t) else None
        i2 = self.imu2
        imu2 = i2.read(truth) if i2 is not None and te >= i2.schedule.next and i2.schedule.due(t) else None
        sched = self._enc_sched
        encoders = None
        if te >= sched.next and sched.due(t):
            k = self._ticks_per_rad
            encoders = _ENCODER_READING(t, math.floor(truth.wheel_angle_left * k), math.floor(truth.wheel_angle_right * k))
        return gps, imu1, imu2, encoders

    def _gps(self, s: TrueState) -> GPSFix | None:
        g = self.cfg.gps
        t = s.t
        # the receiver's state evolves through outages too; draws are fixed per sample
        n0, n1, n2, n3, u0, u1, u2, u3 = self._gps_draws.next()
        if self._wander is not None:
            self._advance_wander(t)
        if self._floating:
            if u0 < self._p_float_exit:
                self._floating = False
            elif self._drift:
                # Gauss-Markov step over one fix period; n2, n3 are drawn every sample either way
                f, q = self._drift
                self._float_offset = (f * self._float_offset[0] + q * n2, f * self._float_offset[1] + q * n3)
        elif u0 < self._p_float_enter:
            self._floating = True
            # 'drift' starts at the fixed solution: the float filter leaves it smoothly
            self._float_offset = (0.0, 0.0) if self._drift else (0.8 * g.sigma_float * n2, 0.8 * g.sigma_float * n3)
        if u1 < self._p_multipath and t >= self._multipath_until:
            self.multipath_events += 1
            ang = TWO_PI * u2
            self._multipath_jump = (g.multipath_magnitude * math.cos(ang), g.multipath_magnitude * math.sin(ang))
            self._multipath_until = t + g.multipath_duration
        for start, end in self._outages:
            if start <= t < end:
                self.gps_outage_ticks += 1
                return None
        x, y = self.antenna_position(s) if self._latency <= 0.0 else self._delayed_antenna(t - self._latency)
        if self._floating:
            sigma = g.sigma_float
            white = g.sigma_fix if self._drift else 0.6 * sigma
            x += self._float_offset[0] + white * n0
            y += self._float_offset[1] + white * n1
            quality = FIX_FLOAT
            self.gps_float_fixes += 1
        else:
            sigma = g.sigma_fix
            x += sigma * n0
            y += sigma * n1
            quality = FIX_RTK
        if self._wander is not None:
            x += self._wander[0]
            y += self._wander[1]
        if t < self._multipath_until:
            x += self._multipath_jump[0]
            y += self._multipath_jump[1]
        self.gps_fixes += 1
        if u3 < g.nan_probability:
            self.gps_nan_fixes += 1
            return GPSFix(t=t, lat=math.nan, lon=math.nan, quality=quality, sigma=sigma)
        lon, lat = self._to_lonlat(x, y)  # geo.to_latlon's pyproj call for one point
        return _GPS_FIX(t, float(lat), float(lon), quality, sigma)  # GPSFix(t, lat, lon, quality, sigma)

    def antenna_position(self, s: TrueState) -> tuple[float, float]:
        """World (x, y) of the GPS antenna [m] for true state ``s`` (lever arm when antenna_z > 0)."""
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        a = self.vehicle.antenna_x
        if not self._lever:
            return s.x + a * c, s.y + a * sn
        # attitude_matrix(roll, pitch) @ (a, 0, h) = Ry(pitch) Rx(roll) (a, 0, h), written out (per tick)
        h = self.vehicle.antenna_z
        sr, cr = math.sin(s.roll), math.cos(s.roll)
        bx = math.cos(s.pitch) * a + math.sin(s.pitch) * (cr * h)
        by = -sr * h
        return s.x + bx * c - by * sn, s.y + bx * sn + by * c

    def _delayed_antenna(self, t: float) -> tuple[float, float]:
        """Antenna position at time ``t`` from the history (linear between ticks; the oldest before it)."""
        h = self._history
        if t <= h[0][0] or len(h) == 1:
            return h[0][1], h[0][2]
        t0, x0, y0 = h[0]
        for k in range(1, len(h)):  # consecutive pairs, oldest first
            t1, x1, y1 = h[k]
            if t <= t1 + _EPS_T:
                w = 0.0 if t1 <= t0 else min(1.0, (t - t0) / (t1 - t0))
                return x0 + w * (x1 - x0), y0 + w * (y1 - y0)
            t0, x0, y0 = t1, x1, y1
        return h[-1][1], h[-1][2]

    def _advance_wander(self, t: float) -> None:
        """Step the Gauss–Markov error to time ``t`` (exact discretization over the elapsed time)."""
        w = self._wander
        if w[2] is not None and t > w[2]:
            g = self.cfg.gps
            phi = math.exp(-(t - w[2]) / g.correlated_tau)
            q = g.correlated_sigma * math.sqrt(1.0 - phi * phi)
            n = self._wander_draws.next()
            w[0] = phi * w[0] + q * n[0]
            w[1] = phi * w[1] + q * n[1]
        w[2] = t

    @property
    def gps_wander(self) -> tuple[float, float]:
        """Current slow GPS error (east, north) [m]; (0, 0) when ``correlated_sigma`` is 0."""
        return (0.0, 0.0) if self._wander is None else (self._wander[0], self._wander[1])

    def counters(self) -> dict[str, int]:
        return {
            "gps_fixes": self.gps_fixes,
            "gps_outage_ticks": self.gps_outage_ticks,
            "gps_float_fixes": self.gps_float_fixes,
            "gps_nan_fixes": self.gps_nan_fixes,
            "multipath_events": self.multipath_events,
        }
