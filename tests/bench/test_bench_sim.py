"""`optnav bench sim --camera oracle`: what the JSON reports (not how fast: speed is not tested)."""

from __future__ import annotations

import argparse

from optnav.bench import sim


def test_camera_bench_reports_the_fastest_repeat_and_every_repeat():
    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    args = parser.parse_args(["--camera", "oracle", "--row-length", "8", "--repeats", "2"])
    out = sim.run_camera(args)
    each = out["real_time_factor_each"]
    assert len(each) == 2 and all(r > 0 for r in each)
    assert out["real_time_factor"] == max(each)  # the fastest episode's loop is the one reported
    assert out["sim_time_s"] > 0 and out["frames"] > 0
