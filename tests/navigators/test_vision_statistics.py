"""Issue 29's numerical policy for the camera paths: the compiled DWA (``dwa.backend = "numba"``,
float64) and the compiled mask fit (``perception.fit_backend = "compiled"``) change plans at
float32 round-off against the JAX planner and the NumPy fit. Over 8 trial seeds the means of the
paper's measure, plants touched and completion must move by < 1 % (or less than the seed spread,
the standard error of the reference's mean), for ``paper-hybrid`` (on one recording) and for
``paper-vision``, both with the error-model camera, on a reduced field.

The compiled estimator and world are on in both arms (``tests/estimation/test_fast_kernels.py`` holds them
to their references): what differs is the DWA and the mask fit alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

SMALL = ["field.n_plots=1", "field.row_length=10.0", "experiment.plots=false"]
OLD = {"dwa": "jax", "fit": "numpy"}
NEW = {"dwa": "numba", "fit": "compiled"}


def _arm(sc, arm: dict):
    return sc.model_copy(update={"dwa": sc.dwa.model_copy(update={"backend": arm["dwa"]}),
                                 "perception": sc.perception.model_copy(update={"fit_backend": arm["fit"]})})


def _assert_close(stats: dict[str, np.ndarray], names: tuple[str, ...]) -> None:
    ref, new = stats["old"], stats["new"]
    assert np.isfinite(ref).all() and np.isfinite(new).all()
    for j, name in enumerate(names):
        m_ref, m_new = ref[:, j].mean(), new[:, j].mean()
        spread = ref[:, j].std(ddof=1) / math.sqrt(len(ref))
        assert abs(m_new - m_ref) <= max(0.01 * abs(m_ref), spread), (name, m_ref, m_new, spread)


def hybrid_stats() -> tuple[dict[str, np.ndarray], int]:
    """paper-hybrid, reduced field, one recording, trial seeds seed+1 … seed+8: per arm an (8, 3) array
    of (paper's measure [cm], plants touched, route coverage), and the ticks the DWA drove."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import paper_measure, record
    from optnav.planners.global_path import GlobalPath
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-hybrid", [*SMALL, "route.n_paths=2"])
    rec = record(sc)
    path = GlobalPath.from_waypoints(rec.waypoints, rec.field.geo, sc.navigation.path)
    stats, dwa_ticks = {}, 0
    for name, arm in (("old", OLD), ("new", NEW)):
        s2 = _arm(sc, arm)
        rows = []
        for i in range(1, 9):
            r = run_episode(s2, seed=sc.seed + i, waypoints=rec.waypoints)
            pm = paper_measure(r, path.xy)["paper_measure_mean_cm"]
            rows.append((pm, r.metrics["plants_touched"], r.metrics["route_coverage"]))
            dwa_ticks += int((r.log["mode"] == "dwa").sum())
        stats[name] = np.array(rows, dtype=float)
    return stats, dwa_ticks


def vision_stats() -> dict[str, np.ndarray]:
    """paper-vision, reduced field, seeds seed … seed+7: per arm an (8, 3) array of (paper's measure over
    the row [cm], plants touched, row fraction driven)."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.vision_runs import run_summary
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-vision", SMALL)
    stats = {}
    for name, arm in (("old", OLD), ("new", NEW)):
        s2 = _arm(sc, arm)
        rows = []
        for i in range(8):
            summary = run_summary(run_episode(s2, seed=sc.seed + i))
            rows.append((summary["paper_measure_rows_mean_cm"], summary["plants_touched"], summary["row_fraction_driven"]))
        stats[name] = np.array(rows, dtype=float)
    return stats


NAMES = ("paper measure", "plants touched", "completion")


@pytest.mark.slow
def test_hybrid_eight_seed_statistics_do_not_move():
    stats, dwa_ticks = hybrid_stats()
    assert dwa_ticks > 1000  # the DWA drove the rows (it is what changed)
    assert stats["old"][:, 2].min() > 0.8  # the runs drive the route
    _assert_close(stats, NAMES)


@pytest.mark.slow
def test_vision_eight_seed_statistics_do_not_move():
    stats = vision_stats()
    assert stats["old"][:, 2].min() > 0.8
    _assert_close(stats, NAMES)


if __name__ == "__main__":  # the means and spreads, as JSON: python tests/navigators/test_vision_statistics.py OUT.json
    import json
    import sys

    out = {}
    for kind, stats in (("paper-hybrid", hybrid_stats()[0]), ("paper-vision", vision_stats())):
        out[kind] = {arm: {n: {"mean": float(a[:, j].mean()), "sem": float(a[:, j].std(ddof=1) / math.sqrt(len(a))),
                               "runs": a[:, j].tolist()} for j, n in enumerate(NAMES)} for arm, a in stats.items()}
    text = json.dumps({"command": "python tests/navigators/test_vision_statistics.py " + " ".join(sys.argv[1:]), "old": OLD, "new": NEW,
                       "scenarios": out}, indent=1)
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as fh:
            fh.write(text + "\n")
    print(text)
