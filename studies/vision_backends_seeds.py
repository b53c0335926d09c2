"""paper-hybrid on the full field, one recording, trial seeds seed+1 … seed+N: the old DWA and mask fit
(dwa.backend = jax, perception.fit_backend = numpy) against the compiled ones, per seed metrics as JSON.

    python studies/vision_backends_seeds.py OUT.json [N]
"""
import json
import os
import sys
import numpy as np
from optnav.experiments.episode import run_episode
from optnav.experiments.trials import paper_measure, record
from optnav.planners.global_path import GlobalPath
from optnav.scenario import load_scenario

n = int(sys.argv[2]) if len(sys.argv) > 2 else 4
sc = load_scenario("paper-hybrid", [])
rec = record(sc)
path = GlobalPath.from_waypoints(rec.waypoints, rec.field.geo, sc.navigation.path)
arms = {"old": ["dwa.backend=jax", "perception.fit_backend=numpy"], "new": []}
out = {"command": " ".join(["python", *sys.argv]), "load_avg_start": os.getloadavg()[0], "seeds": {}}
for k, extra in arms.items():
    s2 = load_scenario("paper-hybrid", extra)
    rows = []
    for i in range(1, n + 1):
        r = run_episode(s2, seed=sc.seed + i, waypoints=rec.waypoints)
        row = {"seed": sc.seed + i, "paper_measure_mean_cm": paper_measure(r, path.xy)["paper_measure_mean_cm"],
               "plants_touched": r.metrics["plants_touched"], "route_coverage": r.metrics["route_coverage"],
               "sim_time_s": r.metrics["sim_time_s"], "mode_share_dwa": r.metrics.get("mode_share_dwa")}
        rows.append(row)
        print(k, json.dumps(row), flush=True)
    out["seeds"][k] = rows
    out.setdefault("means", {})[k] = {m: float(np.mean([x[m] for x in rows])) for m in ("paper_measure_mean_cm", "plants_touched", "route_coverage", "sim_time_s")}
out["load_avg_end"] = os.getloadavg()[0]
open(sys.argv[1], "w").write(json.dumps(out, indent=1) + "\n")
print(json.dumps(out["means"]))
