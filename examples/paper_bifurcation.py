"""Regenerate the paper's bifurcation figures at the paper's resolution or finer.

    .venv/bin/python examples/paper_bifurcation.py fig07_09 [N]   # 1st gear, X_m1 (Fig. 7) and X_m0 (Fig. 9)
    .venv/bin/python examples/paper_bifurcation.py fig11_13 [N]   # 2nd gear, X_m2 (Fig. 11) and X_m0 (Fig. 13)
    .venv/bin/python examples/paper_bifurcation.py fig15 [N]      # 2nd gear at 11100 rpm over k0/A_k in 3.33-20

Speeds 1000-20000 rpm (N points, default 200 as in the paper, the specification's Sec. S6 in
docs/model.md), forward and backward continuation, each point from its neighbour's final state;
the TVMS-ratio map sweeps k0/A_k both ways at 11100 rpm. Writes results/examples/<name>.nc and .png and prints the time.
"""

import sys
import time
from pathlib import Path

import numpy as np

import jaxgear

jaxgear.placement.configure()  # one XLA device per core, before JAX starts
from jaxgear import bifurcation  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402
from jaxgear.plot import bifurcation_figure  # noqa: E402

OUT = Path("results/examples")


def run(name, n):
    started = time.perf_counter()
    if name == "fig07_09":
        ds = bifurcation(gear=1, rpm=np.linspace(1000, 20000, n), sweep="both", progress=True)
    elif name == "fig11_13":
        ds = bifurcation(gear=2, rpm=np.linspace(1000, 20000, n), sweep="both", progress=True)
    elif name == "fig15":
        ds = bifurcation(gear=2, rpm=11100.0, param="tvms_ratio", values=np.linspace(3.33, 20, n), sweep="both", progress=True)
    else:
        raise SystemExit(f"unknown figure {name!r}: fig07_09, fig11_13 or fig15")
    elapsed = time.perf_counter() - started
    OUT.mkdir(parents=True, exist_ok=True)
    write_netcdf(ds, OUT / f"{name}.nc")
    bifurcation_figure(ds, OUT / f"{name}.png")
    regimes = {str(k): int(v) for k, v in zip(*np.unique(ds["regime"].values, return_counts=True))}
    print(f"{name}: {ds.attrs['n_points']} points in {elapsed:.0f} s (wall, compile included); "
          f"{ds.attrs['n_failed']} failed; regimes {regimes}")


if __name__ == "__main__":
    run(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 200)
