"""The same synthetic sensor readings fed to several localisers: a rover on a gentle curve at 20 Hz
(GPS 10 Hz, a second IMU, encoders), with compass glitches and a multipath jump the gates must
reject, so that two implementations of one estimator can be compared step by step."""

from __future__ import annotations

import math

import numpy as np

from field_geo import GEO
from optnav.messages import FIX_RTK, EncoderReading, GPSFix, IMUReading


def drive_localisers(locs, n=600, seed=0, glitches=True, compass_bias=0.0, attitude=False):
    """Feed both localisers the same synthetic readings of a rover on a curve (20 Hz, GPS 10 Hz)."""
    rng = np.random.default_rng(seed)
    geo = GEO
    x = y = 0.0
    yaw, v = 0.4, 0.0
    ticks_l = ticks_r = 0.0
    k_tick = 1024 / (2 * math.pi * 0.15)
    states = []
    for k in range(n):
        t = 0.05 * k
        w = 0.2 * math.sin(0.1 * t)
        if t > 1.5:
            v = min(v + 0.02, 0.8)
        yaw += w * 0.05
        x += v * math.cos(yaw) * 0.05
        y += v * math.sin(yaw) * 0.05
        ticks_l += (v - w * 0.3) * 0.05 * k_tick
        ticks_r += (v + w * 0.3) * 0.05 * k_tick
        enc = EncoderReading(t, int(ticks_l), int(ticks_r))
        heading = yaw + compass_bias + rng.normal(0.0, 0.05)
        if glitches and k % 97 == 50:
            heading += 2.5  # a compass glitch the gate must reject
        roll, pitch = (0.08 * math.sin(0.3 * t), 0.05 * math.cos(0.2 * t)) if attitude else (math.nan, math.nan)
        imu1 = IMUReading(t, w + rng.normal(0.0, 0.01), rng.normal(0.0, 0.2), 0.0, heading, roll, pitch)
        imu2 = IMUReading(t, math.nan if k % 31 == 7 else w + rng.normal(0.0, 0.015), 0.0, 0.0,
                          yaw + compass_bias + rng.normal(0.0, 0.07))
        gps = None
        if k % 2 == 0:
            jump = 1.5 if (glitches and 300 <= k < 330) else 0.0  # multipath: gated, then re-anchored
            lat, lon = geo.to_latlon(x + 0.4 * math.cos(yaw) + rng.normal(0.0, 0.01) + jump, y + 0.4 * math.sin(yaw) + rng.normal(0.0, 0.01))
            gps = GPSFix(t, float(lat), float(lon), FIX_RTK, 0.01)
        row = []
        for loc in locs:
            loc.step(t, gps, imu1, imu2 if k % 3 else None, enc if k % 5 else None)
            row.append(None if not loc.initialized else (loc.global_.x.copy(), loc.global_.P.copy(), loc.local.x.copy()))
        states.append(row)
    return states
