"""The compiled estimator and path-tracking kernels (``ekf.backend = "numba"``) against the NumPy reference.

The reference EKF (:class:`optnav.estimation.ekf.EKF` driven by :class:`Localizer` with
``backend = "numpy"``) and :meth:`optnav.geometry.Polyline.project` are the oracle; the kernels
must agree with them to round-off on the same inputs, and a closed loop on them must give the
same statistics (8 seeds: the paper's measure, plants touched, completion).
"""

from __future__ import annotations

import math

import numpy as np

from optnav.estimation import EKFConfig, Localizer, WheelOdometry
from optnav.geo import GeoReference
from optnav.geometry import Path
from field_geo import LAT0, LON0
from localiser_drive import drive_localisers


def _localizers(antenna_z=0.0, **ekf):
    out = []
    for backend in ("numpy", "numba"):
        cfg = EKFConfig(backend=backend, **ekf)
        out.append(Localizer(cfg, WheelOdometry(1024, 0.15, 0.6, 0.9), antenna_x=0.4, antenna_z=antenna_z))
    return out


def test_localizer_kernel_matches_reference_step_by_step():
    ref, fast = _localizers()
    states = drive_localisers([ref, fast])
    compared = 0
    for a, b in states:
        assert (a is None) == (b is None)
        if a is None:
            continue
        for u, w in zip(a, b):
            np.testing.assert_allclose(w, u, rtol=1e-9, atol=1e-12)
        compared += 1
    assert compared > 500
    # the same gate decisions: the glitches were rejected by both, as often
    for name in ("gps_fused", "gps_rejected", "gps_reanchored", "imu_rejected"):
        assert getattr(fast.counters, name) == getattr(ref.counters, name), name
    assert ref.counters.gps_rejected > 0 and ref.counters.imu_rejected > 0
    for f, g in ((ref.local, fast.local), (ref.global_, fast.global_)):
        assert (f.accepted, f.rejected) == (g.accepted, g.rejected)


def test_localizer_kernel_honours_fusion_switches():
    """Accel fused, odometry yaw rate off, IMU 2 off: the slots follow the configuration."""
    ekf = {"odometry": {"fuse_yaw_rate": False}, "imu1": {"fuse_accel": True}, "imu2": {"enabled": False}}
    ref, fast = _localizers(**ekf)
    states = drive_localisers([ref, fast], n=300, glitches=False)
    a, b = states[-1]
    for u, w in zip(a, b):
        np.testing.assert_allclose(w, u, rtol=1e-9, atol=1e-12)
    # and the switches matter: the default configuration ends elsewhere
    other, _ = _localizers()
    c = drive_localisers([other], n=300, glitches=False)[-1][0]
    assert not np.allclose(c[0], a[0], rtol=1e-6, atol=1e-9)


def test_localizer_kernel_covers_heading_bias_and_lever_arm():
    """The field-ready options run compiled too: the global filter's 7th state (compass bias b,
    observed by the compasses as ψ + b and by GPS course over ground) and the tilted mast's lever
    arm (a ground-plane antenna point off the centreline) agree with the NumPy reference to
    round-off, with the same gate decisions, and the bias is estimated (it is not ignored)."""
    bias = math.radians(6.0)
    ekf = {"heading_bias": {"enabled": True, "course_baseline": 0.5, "course_max_yaw_rate": 0.3}, "gps": {"lever_arm_compensation": True}}
    ref, fast = _localizers(antenna_z=1.2, **ekf)
    assert ref.global_ is None and fast._fast and not ref._fast
    states = drive_localisers([ref, fast], n=900, compass_bias=bias, attitude=True)
    compared = 0
    for a, b in states:
        assert (a is None) == (b is None)
        if a is None:
            continue
        assert a[0].shape == (7,) and a[1].shape == (7, 7)
        for u, w in zip(a, b):
            np.testing.assert_allclose(w, u, rtol=1e-8, atol=1e-11)
        compared += 1
    assert compared > 800
    for name in ("gps_fused", "gps_rejected", "gps_reanchored", "imu_rejected", "course_fused", "course_rejected"):
        assert getattr(fast.counters, name) == getattr(ref.counters, name), name
    assert ref.counters.course_fused > 10
    for f, g in ((ref.local, fast.local), (ref.global_, fast.global_)):
        assert (f.accepted, f.rejected) == (g.accepted, g.rejected)
    assert abs(fast.global_.heading_bias - bias) < math.radians(3.0)  # b is estimated, not left at 0
    assert fast.antenna_offset() != (0.4, 0.0)  # the tilted mast moved the antenna point


def test_path_track_kernel_matches_projection():
    from optnav.planners.path_kernels import columns, track

    s = np.arange(0.0, 40.0, 0.03)
    xy = np.column_stack([s, 2.0 * np.sin(s / 4.0)])
    d = np.gradient(xy, axis=0)
    path = Path(xy=xy, s=None, yaw=np.arctan2(d[:, 1], d[:, 0]), curvature=np.zeros(len(s)))
    cols = columns(path)
    rng = np.random.default_rng(1)
    hint = 0
    for k in range(400):
        sq = 0.1 * k
        p = path.point_at(sq) + rng.normal(0.0, 0.3, 2)
        ref = path.project(p, hint)
        i, sf, fx, fy, lateral, heading = track(cols, float(p[0]), float(p[1]), hint, *path.window)
        assert i == ref.index
        np.testing.assert_allclose([sf, fx, fy, lateral, heading], [ref.s, *ref.point, ref.lateral, ref.heading], rtol=0, atol=1e-10)
        hint = ref.index


def test_navsat_scalar_paths_match_array_paths():
    from optnav.estimation.navsat import NavSatTransform

    geo = GeoReference(LAT0, LON0)
    nav = NavSatTransform()
    lat, lon = geo.to_latlon(3.0, -2.0)
    nav.set_datum(float(lat), float(lon), 0.7, (0.5, -0.3, 0.65), 0.4)
    for x, y, yaw in ((0.0, 0.0, 0.0), (120.0, -35.0, 2.9), (-40.0, 210.0, -1.2)):
        la, lo = nav.to_latlon(np.array([x, x + math.cos(yaw)]), np.array([y, y + math.sin(yaw)]))
        fx, fy = geo.to_local(np.asarray(la), np.asarray(lo))
        want = [fx[0], fy[0], math.atan2(fy[1] - fy[0], fx[1] - fx[0])]
        np.testing.assert_allclose(nav.pose_to(geo, (x, y, yaw)), want, rtol=0, atol=1e-8)
        lat1, lon1 = geo.to_latlon(x, y)
        wx, wy = nav.to_world(float(lat1), float(lon1))
        ax, ay = nav.to_world(np.array([lat1]), np.array([lon1]))
        assert (wx, wy) == (float(ax[0]), float(ay[0]))


SMALL = ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=2", "experiment.plots=false"]


def test_eight_seed_statistics_do_not_move():
    """Issue 29's numerical policy: over 8 trial seeds on one recording, the means of the paper's
    measure, plants touched and completion (route coverage: the 10 m field's headland turns are too tight
    for ``route_covered``'s 98 %) with the compiled kernels move by < 1 % (or less than
    the seed spread) from the NumPy reference's."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import paper_measure, record
    from optnav.planners.global_path import GlobalPath
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", SMALL)
    rec = record(sc)
    path = GlobalPath.from_waypoints(rec.waypoints, rec.field.geo, sc.navigation.path)
    stats = {}
    for backend in ("numpy", "numba"):
        physics = "python" if backend == "numpy" else "numba"  # the reference: every reference path
        s2 = sc.model_copy(update={"ekf": sc.ekf.model_copy(update={"backend": backend}),
                                   "physics": sc.physics.model_copy(update={"backend": physics})})
        rows = []
        for i in range(1, 9):
            r = run_episode(s2, seed=sc.seed + i, waypoints=rec.waypoints)
            pm = paper_measure(r, path.xy)["paper_measure_mean_cm"]
            rows.append((pm, r.metrics["plants_touched"], r.metrics["route_coverage"]))
        stats[backend] = np.array(rows, dtype=float)
    ref, fast = stats["numpy"], stats["numba"]
    assert np.isfinite(ref).all() and ref[:, 2].min() > 0.8 and ref[:, 1].min() > 0  # the runs drive the route
    for j, name in enumerate(("paper measure", "plants touched", "completion")):
        m_ref, m_fast = ref[:, j].mean(), fast[:, j].mean()
        spread = ref[:, j].std(ddof=1) / math.sqrt(len(ref))
        assert abs(m_fast - m_ref) <= max(0.01 * abs(m_ref), spread), (name, m_ref, m_fast, spread)
