"""A scenario: everything one run needs, typed and validated; built-ins and TOML files.

Load order: built-in defaults ← scenario TOML ← ``--set key=value`` overrides; the merged
dict is validated once, so a bad value anywhere is refused before anything runs.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from pydantic import Field, field_validator, model_validator

from optnav.config import ConfigError, Section, apply_overrides, check_choice, deep_merge, load_toml, validate
from optnav.metrics import MetricsConfig
from optnav.models.vehicle import VehicleParams
from optnav.navigators.reference import ReferenceDriverConfig
from optnav.navigators.operator import OperatorConfig
from optnav.estimation.config import EKFConfig
from optnav.navigators.gps import NavigationConfig
from optnav.planners.mpc.config import MPCConfig
from optnav.planners.pid import PIDConfig
from optnav.planners.pure_pursuit import PurePursuitConfig
from optnav.planners.stanley import StanleyConfig
from optnav.planners.dwa.config import DWAConfig
from optnav.planners.headland import HeadlandConfig
from optnav.navigators.visual import VisualNavConfig
from optnav.navigators.hybrid import HybridConfig
from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig
from optnav.sim2d.config import FieldConfig, RouteConfig
from optnav.sim2d.config import PhysicsConfig
from optnav.sim2d.config import SensorsConfig
from optnav.sim2d.config import TerrainConfig, WorldConfig


MAX_SIM_TIME = 86_400.0
"""Longest simulated run [s]: one day (the 48-plot route takes ≈ 2.5 h; the log holds 20 rows/s)."""


class SimConfig(Section):
    control_hz: float = Field(20.0, gt=0.0, le=1000.0, description="control and EKF rate [Hz] (paper: 20)")
    max_time: float | None = Field(
        None, gt=0.0, le=MAX_SIM_TIME, description="stop after this much simulated time [s] (None = route length based; at most one day)"
    )
    stuck_time: float | None = Field(
        20.0, gt=0.0, le=MAX_SIM_TIME,
        description="progress checker: stop ('stuck: …') when the robot has not advanced sim.stuck_distance along the "
        "route for this long [s] (None = off)",
    )
    stuck_distance: float = Field(0.25, gt=0.0, le=100.0, description="progress the checker requires within sim.stuck_time [m of route]")
    progress: bool = Field(True, description="show a progress bar on long runs")
    ideal: bool = Field(False, description="the kind simulator: every field error source off (optnav.scenario.IDEAL), whatever the scenario file sets; --set overrides still win; for method development")


_COMPASS_OFF = {"declination_deg": 0.0, "deviation_b_deg": 0.0, "deviation_c_deg": 0.0, "deviation_d_deg": 0.0, "deviation_e_deg": 0.0}

# What ``sim.ideal = true`` sets: each field error source (README "Field error sources") off.
IDEAL: dict[str, Any] = {
    "vehicle": {"antenna_z": 0.0},
    "field": {"row_wander_sigma": 0.0},
    "terrain": {"loose_soil_fraction": 0.0, "bumps_per_m2": 0.0},
    "physics": {"steer_backlash_deg": 0.0, "steer_offset_deg": 0.0},
    "sensors": {"gps": {"latency": 0.0, "correlated_sigma": 0.0}, "imu1": _COMPASS_OFF, "imu2": _COMPASS_OFF},
    # the calibrated paper-* EKF fuses RTK-float fixes (as navsat_transform does); the kind simulator keeps
    # the estimator of before, which drops them like an outage
    "ekf": {"gps": {"fix_qualities": (1, 2, 4)}},
}


def _as_dict(v: Any) -> Any:
    return v.model_dump() if isinstance(v, Section) else v


def apply_ideal(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` (a raw scenario dict) with :data:`IDEAL` merged over it when ``sim.ideal`` is true.

    :func:`scenario_dict` applies it to the scenario file and then the ``--set`` overrides on
    top, so an explicit override wins: ``sim.ideal=true`` plus one source set is the ideal field
    with that one source (the error budget's "added alone")."""
    sim = _as_dict(data.get("sim")) or {}
    if not isinstance(sim, Mapping) or sim.get("ideal") is not True:
        return data
    if any(not isinstance(_as_dict(data.get(k, {})), Mapping) for k in IDEAL):
        return data  # a section given as a value: validation names it
    defaults = Scenario().model_dump()  # the sections IDEAL touches, complete (imu2 has its own defaults)
    out = {k: _as_dict(v) for k, v in data.items()}
    out["sensors"] = {k: _as_dict(v) for k, v in (out.get("sensors") or {}).items()}
    base = {k: defaults[k] for k in IDEAL}
    return deep_merge(deep_merge(base, out), IDEAL)


class ControllerConfig(Section):
    """Which controller drives, and a plug-in controller's own keys."""

    kind: str = Field(
        "reference",
        description="controller: a name (see `optnav scenarios --show`), an installed plug-in (entry point group "
        "optnav.controllers), 'package.module:Class' or 'path/to/file.py:Class' (optnav.navigators)",
    )
    params: Any = Field(
        None,
        description="the controller's own keys (a table), validated by its config_model; None for the built-ins, "
        "whose settings are their own sections",
    )

    @field_validator("kind")
    @classmethod
    def _known_controller(cls, v: str) -> str:
        from optnav.navigators import controller_factory, normalize_kind

        v = normalize_kind(v)
        try:
            controller_factory(v)
        except ConfigError as exc:  # the key and value are named once, by the caller
            raise ValueError(str(exc).removeprefix(f"controller '{v}': ")) from None
        return v

    @field_validator("params", mode="before")
    @classmethod
    def _own_params(cls, v: Any, info: Any) -> Any:
        from optnav.navigators import controller_factory

        kind = info.data.get("kind")
        if kind is None:  # kind itself was refused: that error is the one reported
            return v
        model = getattr(controller_factory(kind), "config_model", None)
        if model is None:
            if v:
                raise ValueError(f"controller '{kind}' declares no config_model, so it takes no controller.params")
            return None
        if isinstance(v, model):
            return v
        if v is not None and not isinstance(v, Mapping):
            raise ValueError(f"expected a table of {model.__name__} keys, got {type(v).__name__}")
        return validate(model, v or {}, prefix="controller.params")


# What ``optnav run`` does, by ``experiment.kind``: "module:attr" of
# ``run(scenario, out_dir: Path, progress: bool) -> dict`` (the metrics it wrote to
# ``out_dir/metrics.json``). Names only, imported lazily (:func:`optnav.experiments.get_experiment`),
# so a scenario validates without importing the experiments, which sit above it.
EXPERIMENTS: dict[str, str] = {
    "single": "optnav.experiments.single:run",
    "gps_trials": "optnav.experiments.gps_trials:run",
    "tracker_comparison": "optnav.experiments.tracker_comparison:run",
    "vision_runs": "optnav.experiments.vision_runs:run",
    "hybrid_trials": "optnav.experiments.hybrid_trials:run",
}


class ExperimentConfig(Section):
    kind: str = Field("single", description="what `optnav run` does (optnav.scenario.EXPERIMENTS)")
    trials: int = Field(1, ge=1, le=1000, description="repeats with seeds seed, seed+1, …")
    plots: bool = Field(True, description="write each run's figures (sweeps turn this off: logs and metrics are kept)")

    @field_validator("kind")
    @classmethod
    def _known_experiment(cls, v: str) -> str:
        return check_choice(v, sorted(EXPERIMENTS), "experiment")


class Scenario(Section):
    name: str = "custom"
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31 - 1)
    vehicle: VehicleParams = VehicleParams()
    field: FieldConfig = FieldConfig()
    route: RouteConfig = RouteConfig()
    terrain: TerrainConfig = TerrainConfig()
    sensors: SensorsConfig = SensorsConfig()
    physics: PhysicsConfig = PhysicsConfig()
    sim: SimConfig = SimConfig()
    controller: ControllerConfig = ControllerConfig()
    reference: ReferenceDriverConfig = ReferenceDriverConfig()
    operator: OperatorConfig = OperatorConfig()
    pure_pursuit: PurePursuitConfig = PurePursuitConfig()
    pid: PIDConfig = PIDConfig()
    ekf: EKFConfig = EKFConfig()
    navigation: NavigationConfig = NavigationConfig()
    headland: HeadlandConfig = HeadlandConfig()
    mpc: MPCConfig = MPCConfig()
    camera: CameraConfig = CameraConfig()
    perception: PerceptionConfig = PerceptionConfig()
    dwa: DWAConfig = DWAConfig()
    visual: VisualNavConfig = VisualNavConfig()
    hybrid: HybridConfig = HybridConfig()
    stanley: StanleyConfig = StanleyConfig()
    metrics: MetricsConfig = MetricsConfig()
    experiment: ExperimentConfig = ExperimentConfig()

    @property
    def world(self) -> WorldConfig:
        """The sections the simulated world takes (:class:`optnav.sim2d.world.World`): vehicle, physics, terrain."""
        return WorldConfig(self.vehicle, self.physics, self.terrain)

    def to_json_dict(self) -> dict[str, Any]:
        """Every key as JSON-safe values (inf as "Infinity"), loadable by :func:`scenario_from_dict`."""
        import json

        return json.loads(self.model_dump_json())

    @model_validator(mode="after")
    def _drivable(self) -> "Scenario":
        if self.route.speed > self.vehicle.max_speed or self.route.turn_speed > self.vehicle.max_speed:
            raise ValueError(f"route speeds must not exceed vehicle.max_speed = {self.vehicle.max_speed} m/s")
        # The route's own checks (the vehicle fits: turn radius, row gap, row length; paths
        # exist, rows bend no tighter than the turns, turns fit the headland) run from the
        # configuration alone, in milliseconds.
        from optnav.sim2d.route import check_layout

        check_layout(self.field, self.route, self.vehicle)
        return self

    @model_validator(mode="after")
    def _sizes(self) -> "Scenario":
        # sizes that depend on two sections (the layout's are in check_layout)
        self.dwa.check_size(self.vehicle.max_speed)
        return self


SCENARIO_DIR = "scenarios"


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (files ``optnav/scenarios/*.toml``)."""
    files = resources.files("optnav").joinpath(SCENARIO_DIR).iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".toml"))


def builtin_dict(name: str) -> dict[str, Any]:
    """The raw dict of a built-in scenario (before validation)."""
    if name not in builtin_names():
        raise ConfigError(f"unknown scenario '{name}'; built-ins: {', '.join(builtin_names())} (or give a .toml path)")
    with resources.as_file(resources.files("optnav").joinpath(SCENARIO_DIR, f"{name}.toml")) as p:
        data = load_toml(p)
    base = data.pop("base", None)
    if base is not None:
        data = deep_merge(builtin_dict(base), data)
    return data


def scenario_dict(source: str | Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """Merged raw dict for a built-in name or a TOML path, with overrides applied."""
    src = str(source)
    if src.endswith(".toml") or Path(src).suffix or "/" in src:
        data = load_toml(src)
        base = data.pop("base", None)
        if base is not None:
            data = deep_merge(builtin_dict(base), data)
    else:
        data = builtin_dict(src)
    merged = apply_overrides(data, overrides or [])
    if apply_ideal(merged) is not merged:  # sim.ideal: sources off, then the overrides again on top
        merged = apply_overrides(apply_ideal(merged), overrides or [])
    return merged


def load_scenario(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Validated :class:`Scenario` from a built-in name or a TOML file (+ ``key=value`` overrides)."""
    return validate(Scenario, scenario_dict(source, overrides))


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    return validate(Scenario, data)
