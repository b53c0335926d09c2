"""A / B of this pass's changes alone on the paper-hybrid trial (one recording; seed + 1): the new defaults
(dwa.backend = numba, perception.fit_backend = compiled) against the old DWA and fit (jax, numpy), every other
part the same (the compiled estimator and world, the mask-only camera), alternated, CPU time of the run loop."""
import json
import os
import sys
from optnav.experiments.episode import run_episode
from optnav.experiments.trials import record
from optnav.scenario import load_scenario

extra = sys.argv[2:]
sc = load_scenario("paper-hybrid", extra)
rec = record(sc)
arms = {"old (dwa jax, fit numpy)": ["dwa.backend=jax", "perception.fit_backend=numpy"], "new (dwa numba, fit compiled)": []}
scs = {k: load_scenario("paper-hybrid", [*extra, *v]) for k, v in arms.items()}
for s in scs.values():
    run_episode(s, seed=sc.seed + 1, waypoints=rec.waypoints, max_time=5.0)  # warm-up: JIT caches
out = {"command": " ".join(["python", *sys.argv]), "load_avg_start": os.getloadavg()[0], "runs": []}
for _rep in range(3):
    for k, s in scs.items():
        r = run_episode(s, seed=sc.seed + 1, waypoints=rec.waypoints)
        cpu, sim = r.extras["loop_cpu_s"], float(r.metrics["sim_time_s"])
        out["runs"].append({"arm": k, "loop_cpu_s": cpu, "sim_time_s": sim, "rtf_cpu": sim / cpu,
                            "us_per_tick_cpu": 1e6 * cpu / r.metrics["ticks"], "load_avg": os.getloadavg()[0],
                            "lateral_error_mean_cm": r.metrics["lateral_error_mean_cm"], "plants_touched": r.metrics["plants_touched"]})
        print(json.dumps(out["runs"][-1]), flush=True)
out["load_avg_end"] = os.getloadavg()[0]
for k in arms:
    rt = sorted(x["rtf_cpu"] for x in out["runs"] if x["arm"] == k)
    out.setdefault("median_rtf_cpu", {})[k] = rt[len(rt) // 2]
open(sys.argv[1], "w").write(json.dumps(out, indent=1) + "\n")
print(out["median_rtf_cpu"])
