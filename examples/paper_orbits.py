"""Periodic orbits by continuation: the gear pair's frequency response and the transmission's bifurcations.

    .venv/bin/python examples/paper_orbits.py pair       # Kahraman-Singh pair: folds and grazings (seconds)
    .venv/bin/python examples/paper_orbits.py gear1      # 1st gear, 12300-14100 rpm: the hysteresis band
    .venv/bin/python examples/paper_orbits.py gear2      # 2nd gear, 17000 rpm down: how the periodic motion ends

Each writes results/examples/orbits_<name>.nc (the branch) and .png (the branch over a brute-force
sweep of both directions) and prints the bifurcations found. The transmission's orbits are taken
over one intermediate-shaft revolution (z_gn mesh periods: the period common to both meshes'
forcing), so the period map is z_gn * 128 RK4 steps and each Newton step propagates 41 tangents
through it (docs/continuation.md).
"""

import sys
import time
from pathlib import Path

import numpy as np

import jaxgear

jaxgear.placement.configure()  # one XLA device per core, before JAX starts (the brute-force sweeps use both)
from jaxgear import GearPair, GearPairParams, TwoSpeed, bifurcation  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402
from jaxgear.plot import branch_figure  # noqa: E402
from jaxgear.studies.orbits import follow_branch  # noqa: E402

OUT = Path("results/examples")


def run(name):
    started = time.perf_counter()
    if name == "pair":
        model = GearPair(GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02))
        branch = follow_branch(model, "frequency", 1.2, 0.6, ds=0.02, ds_max=0.05)
        sweep = bifurcation(model, param="frequency", values=np.linspace(0.6, 1.2, 121), sweep="both")
    elif name in ("gear1", "gear2"):
        gear = int(name[-1])
        start, stop = (12300.0, 14100.0) if gear == 1 else (17000.0, 15000.0)
        model = TwoSpeed(gear=gear, rpm=start)
        z = int(getattr(model.params, f"gear_teeth_{gear}"))
        branch = follow_branch(model, "rpm", start, stop, periods=z, ds=0.02, ds_max=0.05, max_points=200)
        lo, hi = sorted((start, stop))
        sweep = bifurcation(model, rpm=np.linspace(lo, hi, 61), sweep="both")
    else:
        raise SystemExit(f"unknown job {name!r}: pair, gear1 or gear2")
    elapsed = time.perf_counter() - started
    OUT.mkdir(parents=True, exist_ok=True)
    write_netcdf(branch, OUT / f"orbits_{name}.nc")
    branch_figure(branch, OUT / f"orbits_{name}.png", sweep=sweep)
    param = branch.attrs["param"]
    print(f"{name}: {branch.sizes['point']} orbits in {elapsed:.0f} s (with the sweep); {branch.attrs['stop_reason']}")
    for label, value, stable, mods in zip(branch["bifurcation"].values, branch[param].values, branch["stable"].values,
                                          branch["multiplier_abs"].values):
        if label:
            print(f"  {label} at {param} = {value:.6g} (leading |mu| = {mods[0]:.4f}, stable after: {bool(stable)})")


if __name__ == "__main__":
    run(sys.argv[1] if len(sys.argv) > 1 else "pair")
