"""What a periodic orbit by shooting costs, against the brute-force transient it replaces (same process).

1. The transmission in 2nd gear at 17000 rpm: one orbit of 34 mesh periods by `shoot` (Newton
   steps x the map with its 41 tangents), warm, against one point's default transient (0.1 s,
   `settle`) and against the default sweep point (transient + record) of `bifurcation`.
2. The gear pair of tests/test_orbits.py: the continued branch from Omega = 1.2 to 0.6 (with its
   folds and grazings located) against a brute-force sweep of 200 values in both directions.

Writes benchmarks/results/orbits.json. Ratios of times measured here, nothing asserted.

    .venv/bin/python benchmarks/orbit_bench.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

import jaxgear as jg
from jaxgear.studies.orbits import follow_branch, settle, shoot

HERE = Path(__file__).resolve().parent


def best(fn, repeats=3):
    fn()  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    rpm = 17000.0
    model = jg.TwoSpeed(gear=2, rpm=rpm)
    z, steps = int(model.params.gear_teeth_2), int(model.default_steps())
    guess = settle(model, "rpm", rpm, steps)
    t_transient, _ = best(lambda: settle(model, "rpm", rpm, steps))
    t_point, _ = best(lambda: jg.bifurcation(model, rpm=[rpm], sweep="independent"))
    t_shoot, orbit = best(lambda: shoot(model, "rpm", rpm, guess, periods=z, steps=steps))
    pair = jg.GearPair(jg.GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02))
    t_branch, branch = best(lambda: follow_branch(pair, "frequency", 1.2, 0.6, ds=0.02, ds_max=0.05), repeats=2)
    values = np.linspace(0.6, 1.2, 200)
    t_sweep, _ = best(lambda: jg.bifurcation(pair, param="frequency", values=values, sweep="both"), repeats=2)
    rows = dict(
        twospeed_orbit=dict(rpm=rpm, periods=z, steps=steps, newton_steps=orbit.iterations, shoot_s=t_shoot,
                            transient_s=t_transient, sweep_point_s=t_point, shoot_over_transient=t_shoot / t_transient,
                            shoot_over_sweep_point=t_shoot / t_point),
        gear_pair_branch=dict(orbits=int(branch.sizes["point"]), branch_s=t_branch, sweep_200x2_s=t_sweep,
                              branch_over_sweep=t_branch / t_sweep,
                              bifurcations=[f"{lab} {v:.6g}" for lab, v in zip(branch["bifurcation"].values,
                                                                             branch["frequency"].values) if lab]),
    )
    for name, row in rows.items():
        print(name, json.dumps(row))
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    (out / "orbits.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
