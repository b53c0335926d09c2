"""Controller plug-ins: loading by module, file and entry point; their own validated keys; the
target-speed action; the building blocks; Stanley; where on the robot the error is measured."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.episode import run_episode
from optnav.messages import Action, Controller
from optnav.metrics import reference_offset, reference_point_metrics, reference_track
from optnav.scenario import load_scenario

from kind_hardware import KIND_HARDWARE
from repo_paths import ROOT

EXAMPLES = ROOT / "examples"
EXAMPLE = EXAMPLES / "my_controller.py"
SMALL = ["sim.ideal=true", "navigation.recorder=truth", "field.n_plots=2", "field.row_length=8.0", "route.n_paths=2", "sim.progress=false",
         "experiment.plots=false", *KIND_HARDWARE]


@pytest.fixture()
def examples_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLES))


@pytest.fixture(scope="module")
def recording():
    from optnav.experiments.trials import record

    sc = load_scenario("paper-gps", SMALL)
    return sc, record(sc).waypoints


# ---- loading ----------------------------------------------------------------------------------


def test_a_file_kind_is_stored_absolute_and_its_params_validated(monkeypatch):
    monkeypatch.chdir(ROOT)
    sc = load_scenario("paper-gps", ["controller.kind=examples/my_controller.py:MyController", "controller.params.k_lateral=2.5"])
    assert sc.controller.kind == f"{EXAMPLE}:MyController"  # sweep workers find it from any folder
    p = sc.controller.params
    assert type(p).__name__ == "Gains" and p.k_lateral == 2.5 and p.k_heading == 1.5  # the others: defaults
    dumped = sc.to_json_dict()["controller"]
    assert dumped == {"kind": f"{EXAMPLE}:MyController", "params": {"k_lateral": 2.5, "k_heading": 1.5, "speed": 0.6}}
    from optnav.scenario import scenario_from_dict

    assert scenario_from_dict(sc.to_json_dict()).controller == sc.controller  # scenario.json reads back


@pytest.mark.parametrize(
    "override, message",
    [
        ("controller.params.k_lateal=2", "unknown key 'controller.params.k_lateal'"),
        ("controller.params.k_lateral=-1", "key 'controller.params.k_lateral' = -1: Input should be greater than or equal to 0"),
        ('controller.params.speed="fast"', "key 'controller.params.speed': expected a number"),
    ],
)
def test_a_plugins_own_keys_are_refused_like_every_sections(examples_on_path, override, message):
    with pytest.raises(ConfigError) as err:
        load_scenario("paper-gps", ["controller.kind=my_controller:MyController", override])
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["controller.kind=no_such_module:X"], "module 'no_such_module' not found; put its folder on PYTHONPATH"),
        (["controller.kind=no/such/file.py:X"], "such/file.py' does not exist"),
        ([f"controller.kind={EXAMPLE}:Nope"], "has no attribute 'Nope'"),
        (["controller.kind=warp"], "unknown controller 'warp'; valid: dwa, gps"),
        (["controller.kind=math:pi"], "is a float, not a class or factory function"),
        (["controller.params.gain=1"], "controller 'reference' declares no config_model"),
    ],
)
def test_a_bad_kind_is_one_line_naming_what_is_wrong(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")) as err:
        load_scenario("default", overrides)
    assert "\n" not in str(err.value)


def test_an_installed_entry_point_names_a_plugin(tmp_path, monkeypatch, examples_on_path):
    """A package that declares ``[project.entry-points."optnav.controllers"] mine = "my_controller:MyController"``."""
    import importlib

    from optnav.navigators import controller_factory, plugin_names

    dist = tmp_path / "mine-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mine\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[optnav.controllers]\nmine = my_controller:MyController\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    assert "mine" in plugin_names() and controller_factory("mine").__name__ == "MyController"
    sc = load_scenario("paper-gps", ["controller.kind=mine", "controller.params.k_heading=0.5"])
    assert sc.controller.kind == "mine" and sc.controller.params.k_heading == 0.5
    with pytest.raises(ConfigError, match="installed plug-ins: mine"):
        load_scenario("paper-gps", ["controller.kind=yours"])


# ---- running ----------------------------------------------------------------------------------


def test_the_readme_plugin_follows_the_recording(examples_on_path, recording):
    sc0, waypoints = recording
    assert len(EXAMPLE.read_text().splitlines()) <= 45  # the README's "~30-line" example, whole
    sc = load_scenario("paper-gps", SMALL + ["controller.kind=my_controller:MyController"])
    r = run_episode(sc, seed=1, waypoints=waypoints)
    m = r.metrics
    assert m["controller"] == "MyController" and m["stop_reason"] == "path end reached" and m["route_completed"]
    assert m["lateral_error_rows_mean_cm"] < 3.0 and m["lateral_error_turns_mean_cm"] < 8.0
    assert np.isfinite(r.log["lateral_m"]).mean() > 0.9  # its own info column is logged
    v = r.log["v"].to_numpy()[r.log["t"].to_numpy() > 10.0]
    assert abs(np.median(v) - sc.controller.params.speed) < 0.05  # its target speed, tracked by the runner


def test_the_plugins_gains_reach_its_steering_law(examples_on_path):
    from types import SimpleNamespace

    from optnav.navigators import make_controller

    est = SimpleNamespace(projection=SimpleNamespace(lateral=0.1, s=3.0), heading_error=0.05, remaining=5.0,
                          path=SimpleNamespace(curvature_at=lambda s: 0.2))
    steer = {}
    for k in (1.0, 2.5):
        sc = load_scenario("paper-gps", ["controller.kind=my_controller:MyController", f"controller.params.k_lateral={k}"])
        ctrl = make_controller(sc.controller.kind, sc)
        ctrl.tracking = SimpleNamespace(update=lambda obs: est)
        a = ctrl.step(None)
        steer[k] = a.steer
        assert a.speed == 0.6 and a.motor is None and not a.done
    L = sc.vehicle.wheelbase
    assert steer[2.5] == pytest.approx(math.atan(L * 0.2) - 2.5 * 0.1 - 1.5 * 0.05)
    assert steer[1.0] - steer[2.5] == pytest.approx(0.15)


def test_a_sweep_over_a_plugins_key_validates_every_point(examples_on_path):
    from optnav.sweep.design import load_sweep, validate_points

    cfg, root = load_sweep(EXAMPLES / "sweep_my_controller.toml")
    specs = cfg.runs(root)
    validate_points(cfg, specs)  # builds each point's scenario: the plug-in's model checks the key
    assert [s.scenario["controller"]["params"]["k_lateral"] for s in specs] == [0.5, 1.0, 2.0]


@pytest.mark.parametrize("high, error", [(4.0, None), (30.0, "controller.params.k_lateral")])
def test_a_tuning_space_over_a_plugins_key_is_checked_by_its_model(examples_on_path, tmp_path, high, error):
    from optnav.sweep.design import base_dict_for
    from optnav.sweep.study import load_tune, validate_space

    study = tmp_path / "tune.toml"
    study.write_text(
        'name = "t"\nbase = "paper-gps"\nseeds = 1\nn_trials = 3\n[set]\n"controller.kind" = "my_controller:MyController"\n'
        f'[space]\n"controller.params.k_lateral" = {{ low = 0.5, high = {high} }}\n'
        '[objective]\nmetric = "lateral_error_mean_cm"\ndirection = "minimize"\n'
    )
    cfg, root = load_tune(study)
    if error is None:
        validate_space(cfg, base_dict_for(cfg.base, root))
    else:
        with pytest.raises(ConfigError, match=error):
            validate_space(cfg, base_dict_for(cfg.base, root))


class _Cruise(Controller):
    """Straight ahead at a target speed, left to the runner's PID."""

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def reset(self, ctx):
        pass

    def step(self, obs):
        return Action(steer=0.0, speed=self.speed)


@pytest.mark.parametrize("target", [0.3, 0.6])
def test_a_target_speed_is_tracked_by_the_runners_pid(target):
    sc = load_scenario("default", ["field.row_length=12", "route.n_paths=1", "terrain.roughness=0.0"])
    r = run_episode(sc, controller=_Cruise(target), max_time=12.0)
    v = r.log["v"].to_numpy()[-60:]  # the last 3 s
    assert abs(v.mean() - target) < 0.03
    assert (r.log["motor"].to_numpy()[-60:] > 0).all()  # the motor column is the PID's command


def test_an_action_gives_motor_or_speed_not_both_nor_neither():
    with pytest.raises(ValueError, match="exactly one of motor"):
        Action(motor=0.1, steer=0.0, speed=0.5)
    with pytest.raises(ValueError, match="exactly one of motor"):
        Action(steer=0.0)


# ---- Stanley ----------------------------------------------------------------------------------


def test_stanley_law_steers_toward_the_path_and_along_it():
    from optnav.planners.stanley import stanley_steer

    assert stanley_steer(0.0, 0.0, 1.0, 2.5, 0.5) == 0.0
    left = stanley_steer(0.0, 0.2, 1.0, 2.5, 0.5)  # path 0.2 m to the left of the front axle
    assert left == pytest.approx(math.atan2(0.5, 1.5)) and left > 0
    assert stanley_steer(0.3, 0.0, 1.0, 2.5, 0.5) == pytest.approx(0.3)  # heading error passes through
    # the softening keeps the gain finite at standstill: atan(k e / k_soft)
    assert stanley_steer(0.0, 0.2, 0.0, 2.5, 0.5) == pytest.approx(math.atan(1.0))


def test_stanley_steers_its_front_axle_onto_a_straight_path():
    from optnav.geometry import Path as GeoPath
    from optnav.models.vehicle import VehicleParams
    from optnav.planners.stanley import Stanley

    x = np.linspace(0.0, 20.0, 401)
    path = GeoPath(np.column_stack([x, np.zeros_like(x)]), yaw=np.zeros_like(x), curvature=np.zeros_like(x))
    law = Stanley(vehicle=VehicleParams())
    out = law.track((0.0, 0.5, 0.0), path, speed=0.5)  # 0.5 m left of the path
    assert out.cross_track == pytest.approx(-0.5) and out.steer < 0  # steer right
    out = law.track((0.0, 0.0, 0.2), path, speed=0.5)  # on it, heading 0.2 rad left: front axle off too
    assert out.heading_error == pytest.approx(-0.2) and out.steer < -0.2


@pytest.mark.slow
def test_stanley_and_pure_pursuit_each_look_best_at_the_axle_they_steer(recording):
    sc, waypoints = recording
    res = {k: run_episode(sc, controller=k, seed=1, waypoints=waypoints) for k in ("stanley", "gps")}
    assert res["stanley"].metrics["route_completed"] and res["stanley"].metrics["controller"] == "stanley"
    turns = {k: {p: r.metrics_at(p)["lateral_error_turns_mean_cm"] for p in ("rear_axle", "front_axle")} for k, r in res.items()}
    assert turns["stanley"]["front_axle"] < 0.6 * turns["stanley"]["rear_axle"]
    assert turns["gps"]["rear_axle"] < 0.6 * turns["gps"]["front_axle"]
    assert res["stanley"].metrics["lateral_error_turns_mean_cm"] == turns["stanley"]["rear_axle"]  # the default point


# ---- where the error is measured --------------------------------------------------------------


def test_reference_points_sit_where_the_vehicle_says():
    from optnav.models.vehicle import VehicleParams

    v = VehicleParams(antenna_x=0.3)
    assert [reference_offset(p, v) for p in ("rear_axle", "front_axle", "antenna", "chassis_centre")] == [
        0.0, v.wheelbase, 0.3, 0.5 * v.length - v.rear_overhang]
    np.testing.assert_allclose(reference_track([[1.0, 2.0]], [math.pi / 2], 0.75), [[1.0, 2.75]])


def test_on_an_arc_the_front_axle_runs_outside_the_rear_by_the_geometry():
    """Rear axle exactly on a circle of radius R: the front axle runs on √(R² + L²)."""
    R, L = 2.0, 0.75
    a = np.linspace(0.0, math.pi, 2000)
    route = np.column_stack([R * np.cos(a), R * np.sin(a)])
    yaw = a + math.pi / 2
    rear = reference_point_metrics(route, route, yaw, 0.0)
    front = reference_point_metrics(route, route, yaw, L)
    assert rear["lateral_error_max_cm"] < 0.01
    assert front["lateral_error_mean_cm"] == pytest.approx(100 * (math.hypot(R, L) - R), rel=1e-3)
    # the route's first L metres, which the front axle never passes, are left out
    assert front["desired_length_m"] == pytest.approx(R * math.pi - L, abs=0.01)


def test_metrics_state_and_use_the_reference_point():
    base = ["field.row_length=8", "route.n_paths=2", "sim.progress=false"]
    rear = run_episode(load_scenario("default", base))
    front = run_episode(load_scenario("default", base + ["metrics.reference_point=front_axle"]))
    assert rear.metrics["reference_point"] == "rear_axle" and front.metrics["reference_point"] == "front_axle"
    assert front.metrics == {**front.metrics, **{k: v for k, v in front.metrics_at("front_axle").items()}}
    assert front.metrics["lateral_error_turns_mean_cm"] > rear.metrics["lateral_error_turns_mean_cm"] + 3.0
    with pytest.raises(ConfigError, match="metrics.reference_point"):
        load_scenario("default", ["metrics.reference_point=bumper"])


def test_a_plugin_file_that_fails_to_import_is_one_line(tmp_path):
    bad = tmp_path / "broken.py"
    bad.write_text("import math\nraise RuntimeError('no gains file')\n")
    with pytest.raises(ConfigError, match=r"broken.py' failed to import: RuntimeError: no gains file") as err:
        load_scenario("default", [f"controller.kind={bad}:X"])
    assert "\n" not in str(err.value)


def test_the_tracker_table_shows_each_tracker_at_both_axles(tmp_path):
    from optnav.experiments.tracker_comparison import WHY_POINTS, write_table

    at = {"rear_axle": {"lateral_error_mean_cm": 2.7, "lateral_error_turns_mean_cm": 15.1},
          "front_axle": {"lateral_error_mean_cm": 1.7, "lateral_error_turns_mean_cm": 6.3}}
    md = write_table({"stanley": {"lateral_error_mean_cm": 2.7, "by_reference_point": at}}, tmp_path)
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in md.splitlines() if line.startswith("| stanley")]
    assert ["stanley", "rear axle", "2.70", "—", "15.10", "—"] in rows
    assert ["stanley", "front axle", "1.70", "—", "6.30", "—"] in rows
    assert WHY_POINTS in md and (tmp_path / "table.md").read_text() == md


def test_the_plugin_guide_shows_the_example_file_whole():
    assert EXAMPLE.read_text() in (ROOT / "docs" / "guide" / "plugins.md").read_text()
