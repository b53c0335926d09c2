"""The per-tick fast paths of issue 29's third pass against the code they replace.

Each one claims the reference's numbers bit for bit (or, for the vectorised PROJ pass, to 1e-9 m):
the compiled pure-pursuit goal (:mod:`optnav.planners.pursuit_kernels`) against
:class:`~optnav.planners.pure_pursuit.PurePursuit`; the logged estimate deferred to the episode's end
(``EpisodeContext.log_hooks``, :meth:`GPSPathTracking.finish_log`) against the per-tick conversion;
``polyfit2`` and the median against NumPy's; the held DWA plan (:meth:`DWAStep.held`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from field_geo import LAT0, LON0
from localiser_drive import drive_localisers
from optnav.geo import GeoReference

SMALL = ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=2", "experiment.plots=false"]


def test_pursuit_kernel_is_the_reference_bit_for_bit():
    from optnav.models.vehicle import VehicleParams
    from optnav.planners import pursuit_kernels as K
    from optnav.planners.global_path import GlobalPath, GlobalPathConfig
    from optnav.planners.path_kernels import columns
    from optnav.planners.pure_pursuit import PurePursuit, PurePursuitConfig

    t = np.linspace(0.0, 30.0, 400)
    path = GlobalPath.from_xy(np.column_stack([t, np.sin(t / 5.0)]), GlobalPathConfig())
    cols = columns(path)
    rng = np.random.default_rng(3)
    veh = VehicleParams()
    past_end = 0
    for cfg in (PurePursuitConfig(), PurePursuitConfig(lookahead=0.4, lookahead_gain=0.6, lookahead_max=2.0)):
        p = K.parameters(cfg, veh)
        for k in range(1500):
            last = None if k % 3 == 0 else float(rng.normal(0.0, 0.2))
            pp = PurePursuit(cfg, veh)
            pp._last_steer = last
            s = float(rng.uniform(0.0, path.length + 3.0))
            v = max(float(rng.uniform(-0.2, 1.0)), 0.0)
            pose = np.array([rng.uniform(0.0, 30.0), rng.normal(0.0, 1.0), rng.normal(0.0, 0.5)])
            want = pp.command(pose, pp.goal_on_path(path, s, v), 0.05)
            gx, gy, alpha = K.pursue_goal(cols, p, s, v, *(float(q) for q in pose))
            steer, speed, ld = K.steer_and_speed(p.tolist(), gx, gy, alpha, last, 0.05)
            assert (steer, speed, ld, alpha) == (want.steer, want.speed, want.lookahead, want.alpha)
            past_end += s + pp.lookahead_distance(v) > path.length
    assert past_end > 50  # the straight-on-past-the-end branch was exercised


def test_navsat_poses_to_matches_pose_to():
    from optnav.estimation.navsat import NavSatTransform

    geo = GeoReference(LAT0, LON0)
    nav = NavSatTransform()
    lat, lon = geo.to_latlon(3.0, -2.0)
    nav.set_datum(float(lat), float(lon), 0.7, (0.5, -0.3, 0.65), 0.4)
    poses = np.array([[0.0, 0.0, 0.0], [120.0, -35.0, 2.9], [-40.0, 210.0, -1.2], [5.0, 5.0, 3.1]])
    got = nav.poses_to(geo, poses)
    want = np.array([nav.pose_to(geo, p) for p in poses])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert abs(got[1, 2] - 2.9) > 1e-3  # the frames differ: a conversion happened, not a copy


@pytest.fixture(scope="module")
def gps_runs():
    """One short paper-gps trial with the logged estimate deferred (run_episode's hooks) and one per tick."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record
    from optnav.navigators import path_tracking
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps", SMALL)
    rec = record(sc)
    deferred = run_episode(sc, seed=sc.seed + 1, waypoints=rec.waypoints)
    init = path_tracking.GPSPathTracking.__init__

    def per_tick(self, scenario, waypoints, geo, who="this controller", log_hooks=None, field=None):
        init(self, scenario, waypoints, geo, who, None, field=field)  # no hook: the conversion every tick

    path_tracking.GPSPathTracking.__init__ = per_tick
    try:
        ticked = run_episode(sc, seed=sc.seed + 1, waypoints=rec.waypoints)
    finally:
        path_tracking.GPSPathTracking.__init__ = init
    return deferred, ticked


def test_deferred_estimate_log_is_the_per_tick_log(gps_runs):
    deferred, ticked = gps_runs
    a, b = deferred.log, ticked.log
    assert list(a.columns) == list(b.columns)
    est = ["est_x", "est_y", "est_yaw", "est_err_m", "est_yaw_err"]
    for c in a.columns:
        if c in est:
            np.testing.assert_array_equal(np.isnan(a[c]), np.isnan(b[c]))
            np.testing.assert_allclose(a[c], b[c], rtol=0, atol=1e-9, err_msg=c)
        else:
            assert a[c].equals(b[c]), c
    assert np.isfinite(a["est_x"]).mean() > 0.9  # filled in after the datum, not left NaN
    assert a["est_err_m"].iloc[-1] < 0.5
    strip = lambda m: {k: v for k, v in m.items() if "wall" not in k}  # noqa: E731
    assert strip(deferred.metrics) == strip(ticked.metrics)


def test_polyfit2_and_median_are_numpys():
    from optnav.perception.runtime.boundaries import _median32, polyfit2

    rng = np.random.default_rng(1)
    for n in (3, 20, 32, 301):
        x = rng.integers(0, 128, n).astype(float)
        y = 0.01 * x**2 - 0.3 * x + rng.normal(size=n)
        assert np.array_equal(polyfit2(x, y), np.polyfit(x, y, 2))
        xy = rng.normal(size=(n, 2))  # strided columns, as the centreline's
        assert np.array_equal(polyfit2(xy[:, 0], xy[:, 1]), np.polyfit(xy[:, 0], xy[:, 1], 2))
        w = rng.uniform(10.0, 40.0, n)
        assert _median32(w) == np.median(w)


def test_dwa_step_holds_its_plan_over_the_interval():
    from optnav.navigators.common import DWAStep
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-hybrid", [])
    step = DWAStep(sc)
    assert step.held(0.0) is None  # nothing planned yet
    plan, info = step(0.5, np.array([2.0, 0.0]), np.zeros((0, 2)), 0.0)
    assert info["dwa_replanned"] == 1.0
    dt = 0.5 * sc.dwa.interval
    held = step.held(dt)
    assert held is not None and held[0] is plan and held[1]["dwa_replanned"] == 0.0 and held[1]["dwa_ms"] == 0.0
    assert step(0.5, np.array([2.0, 1.0]), np.zeros((0, 2)), dt)[0] is plan  # __call__ returns the same held plan
    assert step.held(sc.dwa.interval + 1e-6) is None
    step.release()
    assert step.held(dt) is None
    assert math.isfinite(plan.steer)


def test_operator_rollout_kernel_is_the_reference_bit_for_bit():
    from optnav.models.bicycle import rollout
    from optnav.models.bicycle_kernels import rollout_end

    rng = np.random.default_rng(0)
    for _ in range(2000):
        s0 = rng.normal(0.0, [10.0, 10.0, 2.0])
        u = np.column_stack([rng.uniform(-0.2, 1.2, 7), rng.normal(0.0, 0.3, 7)])[: rng.integers(1, 8)]
        assert rollout_end(*(float(v) for v in s0), u, 0.05, 0.9) == tuple(rollout(s0, u, 0.05, 0.9)[-1].tolist())
    assert rollout_end(0.0, 0.0, 0.0, np.array([[1.0, 0.2]]), 1.0, 0.9)[2] > 0.2  # it turns left for δ > 0


def test_fused_tick_is_the_separate_kernels_bit_for_bit():
    """The localiser's step and the projection as one compiled call (:mod:`optnav.navigators.tracking_kernel`,
    :meth:`Localizer.fused_begin` / ``fused_end``) against :meth:`Localizer.step` on the compiled kernels and
    :func:`~optnav.planners.path_kernels.track`: the same states, covariances, gate decisions, re-anchoring,
    kept history and foot points, bit for bit, with the lever arm on (a tilted mast) and off. (A stale numba
    cache of ``tick`` after an edit of the kernels it calls fails here too.)"""
    from optnav.planners.global_path import GlobalPath, GlobalPathConfig
    from optnav.planners.path_kernels import columns

    s = np.linspace(0.0, 60.0, 1200)
    cols = columns(GlobalPath.from_xy(np.column_stack([s * math.cos(0.4), s * math.sin(0.4) + np.sin(s / 7.0)]), GlobalPathConfig()))
    for ekf, antenna_z in (({"gps": {"gate_reset_after": 0.5}}, 0.0), ({"gps": {"lever_arm_compensation": True, "gate_reset_after": 0.5}}, 1.2)):
        _fused_against_step(cols, ekf, antenna_z)


def _fused_against_step(cols, ekf, antenna_z):
    from optnav.estimation import EKFConfig, Localizer, WheelOdometry
    from optnav.estimation.localizer import IO_OUT
    from optnav.navigators import tracking_kernel as tk
    from optnav.planners.path_kernels import track

    cfg = EKFConfig(backend="numba", **ekf)
    a, b = (Localizer(cfg, WheelOdometry(1024, 0.15, 0.6, 0.9), antenna_x=0.4, antenna_z=antenna_z) for _ in range(2))
    for loc in (a, b):
        loc.keep_history = True
    calls = {"fused": 0, "changed": 0}
    hint = [0]
    step = Localizer.step

    def fused_step(self, t, gps=None, imu1=None, imu2=None, encoders=None):
        if self is not b or not self.fusable:
            return step(self, t, gps, imu1, imu2, encoders)
        state, const, io = self.fused_begin(t, gps, imu1, imu2, encoders)
        io[tk.T_HINT], io[tk.T_BEHIND], io[tk.T_AHEAD] = hint[0], 1.0, 3.0
        tk.tick(state, const, io, cols)
        out = io[IO_OUT:].tolist()
        changed = self.fused_end(t, out)
        calls["fused"] += 1
        calls["changed"] += changed
        x, y = self.global_.x[:2].tolist()
        want = track(cols, x, y, hint[0], 1.0, 3.0)
        if not changed:  # a re-anchored tick is projected again by its caller (GPSPathTracking._update_fused)
            got = out[tk.T_OUT - IO_OUT:tk.T_OUT - IO_OUT + 11]
            assert got[:4] == self.global_.x[:4].tolist() and got[4] == self.global_.position_sigma
            assert tuple(got[5:]) == (float(want[0]), *want[1:])
        hint[0] = int(want[0])

    Localizer.step = fused_step
    try:
        states = drive_localisers([a, b], n=700, attitude=antenna_z > 0)
    finally:
        Localizer.step = step
    assert calls["fused"] > 600 and calls["changed"] >= 1  # the fused path ran, through a re-anchoring
    for sa, sb in states:
        assert (sa is None) == (sb is None)
        if sa is not None:
            for u, w in zip(sa, sb):
                np.testing.assert_array_equal(w, u)
    assert a.counters == b.counters and a.counters.gps_rejected > 0 and a.counters.gps_reanchored > 0
    for f, g in ((a.local, b.local), (a.global_, b.global_)):
        assert (f.accepted, f.rejected, f.t) == (g.accepted, g.rejected, g.t)
    assert list(a._history) == list(b._history) and a._course_max_w == b._course_max_w
    assert a._attitude == b._attitude and a.antenna_offset() == b.antenna_offset()


def test_fused_tracking_gives_the_unfused_log(gps_runs):
    """A paper-gps trial through :meth:`GPSPathTracking._update_fused` against the same trial with the fused
    tick switched off (:attr:`Localizer.fusable` False: a step of separate kernels): the same log and metrics."""
    from optnav.estimation.localizer import Localizer
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record
    from optnav.scenario import load_scenario

    fused, _ = gps_runs
    sc = load_scenario("paper-gps", SMALL)
    rec = record(sc)
    prop = Localizer.fusable
    Localizer.fusable = property(lambda self: False)
    try:
        plain = run_episode(sc, seed=sc.seed + 1, waypoints=rec.waypoints)
    finally:
        Localizer.fusable = prop
    a, b = fused.log, plain.log
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        if not c.endswith("_ms"):
            assert a[c].equals(b[c]), c
    strip = lambda m: {k: v for k, v in m.items() if "wall" not in k and "cpu" not in k}  # noqa: E731
    assert strip(fused.metrics) == strip(plain.metrics)


def test_navsat_point_path_is_pyprojs_transform():
    """:meth:`NavSatTransform.to_world` of one fix calls pyproj's point path directly (the one
    ``Transformer.transform`` takes for two floats): the same numbers as the public call, and the
    public fallback gives them too."""
    from optnav.estimation import navsat as N

    geo = GeoReference(LAT0, LON0)
    nav = N.NavSatTransform()
    lat0, lon0 = geo.to_latlon(3.0, -2.0)
    nav.set_datum(float(lat0), float(lon0), 0.7, (0.5, -0.3, 0.65), 0.4)
    rng = np.random.default_rng(5)
    lat, lon = geo.to_latlon(rng.uniform(-300.0, 300.0, 500), rng.uniform(-300.0, 300.0, 500))
    c, s, k, e0, n0, x0, y0 = nav._scalars
    public = N._public_point(nav._fwd)
    for a, b in zip(lat.tolist(), lon.tolist()):
        e, n = nav._fwd.transform(b, a)
        want = ((c * (e - e0) - s * (n - n0)) / k + x0, (s * (e - e0) + c * (n - n0)) / k + y0)
        assert nav.to_world(a, b) == want
        assert public(inx=b, iny=a, inz=None, intime=None, direction=N._FORWARD, radians=False, errcheck=False) == (e, n)
    assert nav._fwd_point is not None and abs(nav.to_world(float(lat0), float(lon0))[0] - 0.5 - 0.4 * math.cos(0.65)) < 1e-6
