"""Episodes in bulk: N trials of one controller, and the record-then-N-trials loop.

:func:`run_trials` runs ``experiment.trials`` episodes, trial i with seed ``seed + i`` into
``trial_<i>/`` (a single-run folder, :func:`write_episode`). :func:`record_then_trials` is the
paper's protocol that ``gps_trials``, ``hybrid_trials`` and ``tracker_comparison`` share:

1. **record**: the recorder (``navigation.recorder``: the reference driver on the true pose, or
   the remote-control operator of :mod:`optnav.navigators.operator`) covers the route once
   (seed ``scenario.seed``) and keeps
   every GPS fix — the paper's manually driven recording run, with what a real receiver
   gives, multipath jumps and outages included, and RTK fix throughout unless
   ``navigation.record_rtk_fixed = false`` (:func:`record`) — into ``recording/``. Given
   ``waypoints`` (a recorded file) skip it;
2. **check** the recording before anyone drives it (:func:`check_recording`): the path
   builder's screening (jumps rejected, holes judged, float stretches; a hole no spline can
   be trusted across refuses the recording, :mod:`optnav.planners.recording`), then against
   the scenario: a recording run that did not end at the route's end (stuck, or cut short:
   :func:`check_recording_run`), a recording that does not start and end where the route
   does, or one that lies outside the field (:func:`check_recording`) is refused
   (ConfigError, one line) before any trial follows it — given waypoints before anything is
   written. What was found goes to ``recording_check.json``;
   ``waypoints.csv``: the recording;
3. for each :class:`Arm` (a controller), trials 1 … N with seeds seed+1 … seed+N on the
   recording's field (one field seed: the same plants, terrain and gullies), with new sensor-noise
   and camera draws, every arm the same ones. Each trial's metrics get :func:`trial_extras` (the paper's measure: the logged
   GPS antenna track against the recorded path; the true track against it; contacts by place;
   the EKF's error) and the arm's own extras.

The experiments keep only what is theirs: the arms, the summary and its paper comparison,
the figures, and ``metrics.json`` (written last: its presence means the run finished).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from optnav.config import ConfigError
from optnav.experiments.episode import EpisodeResult, log_units, run_episode
from optnav.files import write_json, write_log_parquet
from optnav.figures.background import draw
from optnav.figures.runs import plot_run
from optnav.messages import Controller
from optnav.metrics import lateral_errors, mean_over_trials, rows_turns_means
from optnav.planners.global_path import GlobalPath

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

# A controller for each trial: a name in optnav.navigators.CONTROLLERS (the metrics name it so),
# a factory called once per trial (the metrics take the controller's own name), or None
# (scenario.controller.kind).
ControllerSpec = str | Callable[[], Controller] | None
Extras = Callable[[EpisodeResult], dict[str, Any]]


def fmt_cm(v: float | None) -> str:
    """A paper comparison's number: one decimal [cm], "n/a" when not measured."""
    return "n/a" if v is None else f"{v:.1f}"


def write_episode(result: EpisodeResult, out_dir: Path) -> dict[str, Any]:
    """Write an episode's artefacts into ``out_dir`` (a single-run folder); returns its metrics."""
    from optnav.io import write_waypoints_csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = result.scenario
    write_log_parquet(
        out_dir / "log.parquet",
        result.log,
        events=result.events,
        metadata={"scenario": scenario.to_json_dict(), "seed": result.metrics.get("seed")},
        units=log_units(result),
    )
    write_json(out_dir / "events.json", {"events": [[t, e] for t, e in result.events]})
    # what `optnav export --mcap` needs beyond the log: the GPS fixes and the plants touched
    write_log_parquet(out_dir / "gps.parquet", result.gps_fixes)
    touched = result.extras.get("contacted_plants", [])
    write_json(out_dir / "plants_touched.json", {"plants_touched": [int(i) for i in touched]})
    write_json(out_dir / "scenario.json", scenario.to_json_dict())
    if scenario.experiment.plots:  # beside the run inside optnav.figures.background.drawing, else now
        draw(plot_run, result, out_dir / "trajectory.png")
    if result.waypoints:
        write_waypoints_csv(out_dir / "waypoints.csv", result.waypoints)
    write_json(out_dir / "metrics.json", result.metrics)  # last: its presence means the run finished
    return result.metrics


@dataclass
class Trials:
    """One controller's trials: the episodes and their (extended) metrics, in seed order."""

    results: list[EpisodeResult] = field(default_factory=list)
    metrics: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The single-run keys holding the mean over trials (:func:`~optnav.metrics.mean_over_trials`),
        ``n_trials``, ``trials_completed`` (trials with ``route_completed``: driven to the route's
        end, however accurately; :mod:`optnav.experiments.completion`), ``trials_covered`` (trials
        with ``route_covered``: also ≥ 98 % of the route within 0.4 m, an accuracy threshold) and
        ``trials`` (each trial's metrics)."""
        out = mean_over_trials(self.metrics)
        out["n_trials"] = len(self.metrics)
        out["trials_completed"] = int(sum(bool(t.get("route_completed")) for t in self.metrics))
        out["trials_covered"] = int(sum(bool(t.get("route_covered")) for t in self.metrics))
        out["trials"] = self.metrics
        return out


def run_trials(
    scenario: Scenario,
    out_dir: Path,
    controller: ControllerSpec = None,
    *,
    first: int = 1,
    waypoints=None,
    extras: Extras | None = None,
    progress: bool = False,
) -> Trials:
    """``experiment.trials`` episodes, trial i = first … first + N − 1 with seed ``seed + i``
    into ``out_dir/trial_<i>/``; ``extras(result)`` is added to each trial's metrics."""
    out = Trials()
    for i in range(first, first + scenario.experiment.trials):
        ctrl = controller if controller is None or isinstance(controller, str) else controller()
        res = run_episode(scenario, controller=ctrl, seed=scenario.seed + i, progress=progress, waypoints=waypoints)
        if extras is not None:
            res.metrics.update(extras(res))
        write_episode(res, out_dir / f"trial_{i}")
        out.results.append(res)
        out.metrics.append(dict(res.metrics))
    return out


def recording_scenario(scenario: Scenario):
    """The scenario the reference driver records in: RTK fixed throughout if
    ``navigation.record_rtk_fixed`` (``sensors.gps.float_probability = 0``), else ``scenario``.

    A float stretch in a recording is a path offset of tens of centimetres that every trial
    would then faithfully follow into the crop. Every other fault of the receiver stays on —
    multipath jumps, outages, NaN fixes, wander — as a real recording run has them: the path
    builder's screening rejects the jumps and refuses what it cannot bridge — unless
    ``navigation.record_outages`` is off: then the scheduled outages are the trials' only.
    """
    nav = scenario.navigation
    update: dict = {}
    if nav.record_rtk_fixed:
        update["float_probability"] = 0.0
    if not nav.record_outages:
        update["outages"] = ()
    if not update:
        return scenario
    gps = scenario.sensors.gps.model_copy(update=update)
    return scenario.model_copy(update={"sensors": scenario.sensors.model_copy(update={"gps": gps})})


RECORDERS = {"truth": "reference", "operator": "operator"}  # navigation.recorder → controller


def record(scenario: Scenario, progress: bool = False) -> EpisodeResult:
    """The recording run over the route with seed ``scenario.seed``: the reference driver on the
    true pose, or the remote-control operator (``navigation.recorder``)."""
    driver = RECORDERS[scenario.navigation.recorder]
    return run_episode(recording_scenario(scenario), controller=driver, seed=scenario.seed, progress=progress)


RECORDING_END_TOLERANCE = 1.5  # [m] a recording must start and end this close to the route's start and end
FIELD_MARGIN = 10.0  # [m] ... and lie within the field's bounds (headlands included) widened by this


def check_recording_run(recording: EpisodeResult, what: str = "recording") -> None:
    """Refuse (ConfigError, one line) a recording run that stopped other than at the route's
    end (``stuck: …``, ``max_time``): no trial follows an incomplete recording."""
    if recording.stop_reason != "route end reached":
        raise ConfigError(
            f"{what}: the recording run did not reach the route's end: it stopped after "
            f"{recording.metrics.get('sim_time_s', float('nan')):.1f} s and "
            f"{recording.metrics.get('distance_m', float('nan')):.1f} m with '{recording.stop_reason}'; "
            "no trial follows an incomplete recording"
        )


def check_recording(path: GlobalPath, scenario: Scenario, what: str = "recording") -> dict[str, Any]:
    """Refuse (ConfigError, one line) a recording the trials cannot follow; returns what was checked.

    ``path``: the recording in the field frame (its screening already ran: ``path.report``).
    Refused: a fix outside the field's bounds + :data:`FIELD_MARGIN`; a recording that starts
    or ends more than :data:`RECORDING_END_TOLERANCE` from the route's start or end (incomplete).
    """
    from optnav.sim2d.field import field_geometry
    from optnav.sim2d.route import coverage_route

    fld = field_geometry(scenario.field)
    xmin, ymin, xmax, ymax = fld.bounds
    xy = np.asarray(path.fixes_xy, dtype=float)
    out = np.hypot(np.maximum(0.0, np.maximum(xmin - xy[:, 0], xy[:, 0] - xmax)),
                   np.maximum(0.0, np.maximum(ymin - xy[:, 1], xy[:, 1] - ymax)))
    k = int(np.argmax(out))
    if out[k] > FIELD_MARGIN:
        raise ConfigError(
            f"{what}: {int((out > FIELD_MARGIN).sum())} of {len(xy)} fixes lie outside the field (the farthest "
            f"{out[k]:,.0f} m beyond its bounds x {xmin:.1f} … {xmax:.1f} m, y {ymin:.1f} … {ymax:.1f} m, headlands included): "
            f"a recording of another place? (the field is at field.origin_lat = {scenario.field.origin_lat}, "
            f"field.origin_lon = {scenario.field.origin_lon})"
        )
    route = coverage_route(fld, scenario.route, scenario.vehicle)
    start_off = float(np.hypot(*(path.xy[0] - route.xy[0])))
    end_off = float(np.hypot(*(path.xy[-1] - route.xy[-1])))
    for label, off, pt in (("starts", start_off, path.xy[0]), ("ends", end_off, path.xy[-1])):
        if off > RECORDING_END_TOLERANCE:
            near = route.project(np.asarray(pt)[None, :])
            raise ConfigError(
                f"{what}: incomplete: it {label} {off:.1f} m from the route's {'start' if label == 'starts' else 'end'} "
                f"(nearest the route {float(near.s[0]):.1f} m into its {route.length:.1f} m; tolerance "
                f"{RECORDING_END_TOLERANCE} m): the trials would not cover the route"
            )
    return {"start_offset_m": start_off, "end_offset_m": end_off, "outside_field_m": float(out[k])}


def _route_labels(route, xy: np.ndarray) -> np.ndarray:
    """is_turn of the route point nearest each of (K, 2) points."""
    return np.asarray(route.is_turn, bool)[route.project(xy).index]


def paper_measure(result, desired_xy: np.ndarray) -> dict[str, Any]:
    """The paper's measure (Mwitta & Rains 2024, §2.6 / §3): ``desired_xy`` (the recorded path's
    spline, or the ideal centre line) sampled every 0.05 m, each sample's distance to the logged
    GPS antenna track (:attr:`EpisodeResult.antenna_xy`); keys ``paper_measure_*_cm``
    (:func:`optnav.metrics.rows_turns_means`, rows / turns by the route's nearest label)."""
    antenna = result.antenna_xy
    if len(antenna) < 2:
        return rows_turns_means(np.zeros(0), np.zeros(0, bool), "paper_measure")
    le = lateral_errors(desired_xy, antenna)
    return rows_turns_means(le.error, _route_labels(result.route, le.xy), "paper_measure")


def trial_extras(result, path: GlobalPath) -> dict[str, Any]:
    """Metrics a trial on a recorded path adds to the runner's: the paper's measure, the true
    track against the recording, contacts by place, the EKF's error.

    ``paper_measure_*_cm`` (:func:`paper_measure`): the logged GPS antenna track against the
    recorded path, as the paper measured it; ``true_vs_recording_*_cm``: the true rear-axle
    track against the recorded path (what the paper could not see). Both split rows / turns by
    the route's label nearest each sample, with ``*_mean_cm`` = (rows + turns) / 2 and
    ``*_weighted_mean_cm`` length-weighted (:func:`optnav.metrics.rows_turns_means`).
    """
    out: dict[str, Any] = paper_measure(result, path.xy)
    driven = result.driven_xy
    driven = driven[np.isfinite(driven).all(axis=1)]
    le = lateral_errors(path.xy, driven)
    out.update(rows_turns_means(le.error, _route_labels(result.route, le.xy), "true_vs_recording"))
    log = result.log
    cc = log["crop_contacts"].to_numpy()
    inc = np.diff(np.concatenate([[0.0], cc]))
    k = np.flatnonzero(inc > 0)
    if len(k):
        where = _route_labels(result.route, log[["x", "y"]].to_numpy()[k])
        out["crop_contacts_rows"] = int(inc[k][~where].sum())
        out["crop_contacts_turns"] = int(inc[k][where].sum())
    else:
        out["crop_contacts_rows"] = out["crop_contacts_turns"] = 0
    if "est_err_m" in log.columns and np.isfinite(log["est_err_m"]).any():
        out["est_err_mean_m"] = float(np.nanmean(log["est_err_m"]))
        out["est_err_max_m"] = float(np.nanmax(log["est_err_m"]))
        out["est_yaw_err_mean_deg"] = float(np.degrees(np.nanmean(log["est_yaw_err"])))
        for c in ("gps_fused", "gps_rejected", "gps_dropped"):
            out[f"ekf_{c}"] = int(log[c].iloc[-1])
    return out


@dataclass(frozen=True)
class Arm:
    """One controller's trials in :func:`record_then_trials`."""

    controller: ControllerSpec = None
    folder: str = ""  # its trials go to out_dir / folder / trial_<i>
    extras: Extras | None = None  # what the experiment adds to each trial's metrics, after trial_extras


@dataclass
class RecordedTrials:
    """What :func:`record_then_trials` produced."""

    waypoints: Any  # the recording (GPS fixes) or the given table
    recording: dict[str, Any] | None  # the recording run's metrics (None: waypoints were given)
    path: GlobalPath  # the recording in the field frame: the paper's measure and the figures
    arms: dict[str, Trials]


def record_then_trials(
    scenario: Scenario, out_dir: Path, arms: dict[str, Arm], progress: bool = False, waypoints=None
) -> RecordedTrials:
    """Record (unless ``waypoints`` is given), write ``waypoints.csv``, run every arm's trials."""
    from optnav.io import write_waypoints_csv
    from optnav.navigators.path_tracking import recorded_path
    from optnav.sim2d.field import field_geometry

    out_dir = Path(out_dir)
    geo = field_geometry(scenario.field).geo  # every trial's field has this georeference
    if waypoints is not None:  # refuse a bad recording before anything is written
        path = recorded_path(waypoints, geo, scenario.navigation.path)
        checked = check_recording(path, scenario, what="waypoints")
    out_dir.mkdir(parents=True, exist_ok=True)
    recording = None
    if waypoints is None:
        rec = record(scenario, progress)
        recording = write_episode(rec, out_dir / "recording")  # kept, refused or not: it shows what happened
        waypoints = rec.waypoints
        what = f"recording ({out_dir / 'recording'})"
        check_recording_run(rec, what)
        path = recorded_path(waypoints, geo, scenario.navigation.path, what=what)  # the trials' controllers reuse it
        checked = check_recording(path, scenario, what=what)
    write_json(out_dir / "recording_check.json", {**(path.report.to_json() if path.report else {}), **checked})
    write_waypoints_csv(out_dir / "waypoints.csv", waypoints)

    def extras_of(arm: Arm) -> Extras:
        return lambda res: {**trial_extras(res, path), **(arm.extras(res) if arm.extras else {})}

    done = {
        name: run_trials(scenario, out_dir / arm.folder, arm.controller, waypoints=waypoints,
                         extras=extras_of(arm), progress=progress)
        for name, arm in arms.items()
    }
    return RecordedTrials(waypoints=waypoints, recording=recording, path=path, arms=done)
