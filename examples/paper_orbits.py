"""Periodic orbits by continuation: the gear pair's frequency response and the transmission's bifurcations.

    .venv/bin/python examples/paper_orbits.py pair       # Kahraman-Singh pair: folds and grazings (seconds)
    .venv/bin/python examples/paper_orbits.py gear1      # 1st gear, 12300-14100 rpm: the hysteresis band (both branches)
    .venv/bin/python examples/paper_orbits.py gear2      # 2nd gear: 17000 rpm down and 3000 rpm up: how chaos is left and entered

Each writes results/examples/orbits_<name>.nc (the branch; gear1 also orbits_gear1_upper.nc, the
impacting branch followed down from 14100 rpm, and orbits_gear1_fold_low.nc, orbits_gear1_fold_high.nc,
the two branches' ends followed around their folds with a smooth dead zone) and .png (the branches over a brute-force sweep of
both directions) and prints the bifurcations found. The transmission's orbits are taken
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
from jaxgear import GearPair, GearPairParams, Params, TwoSpeed, bifurcation  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402
from jaxgear.plot import branch_figure  # noqa: E402
from jaxgear.studies.orbits import ShootingFailed, doubled_orbit, follow_branch  # noqa: E402

OUT = Path("results/examples")


def run(name):
    started = time.perf_counter()
    more = []
    if name == "pair":
        model = GearPair(GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02))
        branch = follow_branch(model, "frequency", 1.2, 0.6, ds=0.02, ds_max=0.05, progress=True)
        continued = time.perf_counter()
        sweep = bifurcation(model, param="frequency", values=np.linspace(0.6, 1.2, 121), sweep="both")
    elif name in ("gear1", "gear2"):
        gear = int(name[-1])
        start, stop = (12300.0, 14100.0) if gear == 1 else (17000.0, 15000.0)
        model = TwoSpeed(gear=gear, rpm=start)
        z = int(getattr(model.params, f"gear_teeth_{gear}"))
        branch = follow_branch(model, "rpm", start, stop, periods=z, ds=0.02, ds_max=0.05, max_points=200,
                               progress=True)
        if gear == 1:  # the hysteresis band's other side: the impacting branch, from above the band down
            upper = follow_branch(TwoSpeed(gear=1, rpm=stop), "rpm", stop, start, periods=z, ds=0.02, ds_max=0.05,
                                  max_points=200, progress=True)
            upper.attrs["label"] = "impacting branch, from 14100 rpm"
            more.append(upper)
            # the exact dead zone's map is too rough at the band's edges for the corrector; with a smooth dead zone
            # (width 0.05 s) and small enough steps both branches' ends are gone around: a fold each
            smooth = TwoSpeed(Params(deadzone="smooth", deadzone_width=0.05), gear=1, rpm=start)
            for b, near, toward, label in ((upper, 12670.0, start, "upper end, smooth dead zone (0.05 s)"),
                                           (branch, 13600.0, stop, "lower end, smooth dead zone (0.05 s)")):
                k = int(np.argmin(np.abs(b["rpm"].values - near)))
                r0 = float(b["rpm"].values[k])
                end = follow_branch(smooth, "rpm", r0, toward, periods=z, steps=int(b.attrs["steps"]),
                                    y0=b["section_state"].values[k], ds=0.01, ds_max=0.05, ds_min=1e-9, max_points=32,
                                    progress=True)
                end.attrs["label"] = label
                more.append(end)
        if gear == 2:  # the entry to chaos from below: the period-34 orbit from 3000 rpm up
            entry = follow_branch(TwoSpeed(gear=2, rpm=3000.0), "rpm", 3000.0, 4600.0, periods=z, ds=0.02,
                                  ds_max=0.05, max_points=150, progress=True)
            entry.attrs["label"] = "from 3000 rpm up (the entry)"
            more.append(entry)
        if "period-doubling" in [str(lab) for lab in branch["bifurcation"].values]:
            try:  # the branch born at the first doubling (where the doubling is smooth enough to switch)
                born = doubled_orbit(model, branch)
                branch.attrs["doubling_switch"] = (f"a period-{born.periods} orbit at rpm = {born.value:.6g}, "
                                                   f"leading |mu| {abs(born.multipliers[0]):.4g}")
            except ShootingFailed as err:
                branch.attrs["doubling_switch"] = f"refused: {err}"
        lo, hi = sorted((start, stop))
        continued = time.perf_counter()
        sweep = bifurcation(model, rpm=np.linspace(lo, hi, 61), sweep="both")
    else:
        raise SystemExit(f"unknown job {name!r}: pair, gear1 or gear2")
    elapsed = time.perf_counter() - started
    OUT.mkdir(parents=True, exist_ok=True)
    write_netcdf(branch, OUT / f"orbits_{name}.nc")
    every = [branch, *more]
    for b, part in zip(more, ("upper", "fold_low", "fold_high") if name == "gear1" else ("entry",)):
        write_netcdf(b, OUT / f"orbits_{name}_{part}.nc")
    if name == "gear2":  # the entry lies far below the exit's range: a figure of its own, over its own sweep
        lo, hi = 3000.0, 4600.0
        branch_figure(more[0], OUT / "orbits_gear2_entry.png", sweep=bifurcation(model, rpm=np.linspace(lo, hi, 41),
                                                                                  sweep="both"))
        more = []
    branch_figure(branch, OUT / f"orbits_{name}.png", sweep=sweep, more=more)
    param = branch.attrs["param"]
    print(f"{name}: {sum(b.sizes['point'] for b in every)} orbits in {continued - started:.0f} s, then the "
          f"sweep in {elapsed - (continued - started):.0f} s (compiles included)")
    for b in every:
        print(f"  from {param} = {b.attrs['start']:g}: {b.attrs['stop_reason']}")
        for label, value, stable, mods in zip(b["bifurcation"].values, b[param].values, b["stable"].values,
                                              b["multiplier_abs"].values):
            if label:
                print(f"    {label} at {param} = {value:.6g} (leading |mu| = {mods[0]:.4f}, stable after: {bool(stable)})")


if __name__ == "__main__":
    run(sys.argv[1] if len(sys.argv) > 1 else "pair")
