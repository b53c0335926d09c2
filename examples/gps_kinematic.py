"""Follow a recorded GPS path with pure pursuit + PID on a plain kinematic bicycle (no simulator)."""
import numpy as np
from optnav.geo import GeoReference
from optnav.models import VehicleParams, kinematic_rhs, rk4_step
from optnav.planners import PID, GlobalPath, PurePursuit, PurePursuitConfig
geo = GeoReference(31.471987, -83.527951)                         # field origin (Tifton, GA)
s = np.linspace(0.0, 3 * np.pi, 300)                              # a recorded S-shaped run ...
lat, lon = geo.to_latlon(4 * s, 2 * np.sin(s))                    # ... as GPS fixes [deg]
path = GlobalPath.from_latlon(np.column_stack([lat, lon]), geo)   # → UTM → cubic spline, 3 cm
veh, dt = VehicleParams(), 0.05
pp, pid = PurePursuit(PurePursuitConfig(lookahead=0.8), veh), PID()
x, v, hint, errs = np.array([0.0, 0.5, 0.0]), 0.0, 0, []          # start 0.5 m off the path
for _ in range(4000):
    out, proj = pp.track(x, path, speed=v, hint=hint, dt=dt)      # δ and target speed k/|δ|
    if proj.s >= path.length - 0.05: break                          # noqa: E701 (end of the path)
    hint, u = proj.index, pid.step(out.speed, v, dt)              # motor command in [-1, 1]
    v += dt * (400 * u - 200 * v - 35) / 90                       # DC motor: F·u − b·v − rolling
    x = rk4_step(kinematic_rhs, x, np.array([v, out.steer]), dt, veh.wheelbase)
    errs.append(abs(proj.lateral))
print(f"{len(errs) * dt:.0f} s; lateral error after 5 s: mean {100 * np.mean(errs[100:]):.1f} cm, max {100 * np.max(errs[100:]):.1f} cm")
