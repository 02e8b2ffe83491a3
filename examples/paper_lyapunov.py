"""Regenerate the paper's Lyapunov figures and a map of chaos over (speed x support stiffness).

    .venv/bin/python examples/paper_lyapunov.py fig16 [N]        # MLE vs speed, k_b = 1e6, 3.5e7, 8e9 N/m
    .venv/bin/python examples/paper_lyapunov.py fig17 [N]        # MLE vs speed, E = 20, 120, 300 um
    .venv/bin/python examples/paper_lyapunov.py map [N] [M]      # N speeds x M stiffnesses (default 256 x 64)

2nd gear, 1000-20000 rpm, every point from the static equilibrium. Figs. 16/17 use the default
transient and record (the specification, Sec. S5, docs/model.md); the map uses 60 + 68 (two shaft
periods) mesh periods per point to stay within half an hour on 2 cores (the exponents then carry
a finite-time scatter of roughly +-50 1/s, far below the 10^3 1/s of the chaotic band). Each run also writes the chaotic fraction
of the 3000-15000 rpm band against the parameter (the sensitivity of chaos to stiffness / STE).
"""

import sys
import time
from pathlib import Path

import numpy as np

import jaxgear

jaxgear.placement.configure()  # one XLA device per core, before JAX starts
from jaxgear import bifurcation  # noqa: E402
from jaxgear.analysis.chaos import chaotic_fraction  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402
from jaxgear.plot import chaos_map_figure, chaos_sensitivity_figure, mle_curves_figure  # noqa: E402

OUT = Path("results/examples")
BAND = (3000.0, 15000.0)


def run(name, n=None, m=None):
    started = time.perf_counter()
    if name == "fig16":
        ds = bifurcation(gear=2, rpm=np.linspace(1000, 20000, n or 200), param="bearing_stiffness",
                         values=np.array([1e6, 3.5e7, 8e9]), lyapunov=True, progress=True)
    elif name == "fig17":
        ds = bifurcation(gear=2, rpm=np.linspace(1000, 20000, n or 200), param="ste_amplitude",
                         values=np.array([20e-6, 120e-6, 300e-6]), lyapunov=True, progress=True)
    elif name == "map":
        ds = bifurcation(gear=2, rpm=np.linspace(1000, 20000, n or 256), param="bearing_stiffness",
                         values=np.geomspace(1e6, 8e9, m or 64), lyapunov=True, transient=60, periods=68,
                         progress=True)
    else:
        raise SystemExit(f"unknown figure {name!r}: fig16, fig17 or map")
    elapsed = time.perf_counter() - started
    OUT.mkdir(parents=True, exist_ok=True)
    write_netcdf(ds, OUT / f"{name}.nc")
    if name == "map":
        chaos_map_figure(ds, OUT / f"{name}.png")
    else:
        mle_curves_figure(ds, OUT / f"{name}.png")
    frac = chaotic_fraction(ds, BAND)
    chaos_sensitivity_figure(frac, OUT / f"{name}_chaotic_fraction.png", band=BAND)
    param = ds.attrs["param"]
    print(f"{name}: {ds.attrs['n_points']} points in {elapsed:.0f} s (wall, compile included); "
          f"{ds.attrs['n_failed']} failed")
    for v, f, lo, hi in zip(frac[param].values, frac["chaotic_fraction"].values, frac["first_chaotic_rpm"].values,
                            frac["last_chaotic_rpm"].values):
        print(f"  {param} = {v:.4g}: chaotic fraction of {BAND[0]:.0f}-{BAND[1]:.0f} rpm = {f:.2f} "
              f"(first {lo:.0f}, last {hi:.0f} rpm)")


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[2:]]
    run(sys.argv[1], *args)
