"""Time to answer of the continuation figures: settled points stopping early and chains cut into verified pieces.

    .venv/bin/python benchmarks/continuation_bench.py [--quick]

For each grid (the `make run` map: 2nd gear, 200 speeds both ways with the maximal exponent; the
1st-gear Figs. 7/9 grid: 200 speeds both ways; Fig. 15: 200 values of k0/A_k at 11100 rpm both
ways), in the same process:

* the baseline: one chain per direction with the fixed transient (`chain="sequential"`,
  `settle=False`, the code before issue 27's items 1 and 2);
* settled points alone (`chain="sequential"`, `settle=True`);
* the default (`chain="auto"`, `settle=True`): the layout's choice of pieces, verified at the seams.

Each is run once to compile (on 4 points of the grid), then timed. Reported: seconds and ratios to
the baseline, the pieces and seams recomputed, whether every point keeps its regime, the largest
relative PPV/RMS change over the periodic points, and per regime the mean transient periods run
against the fixed ones. Writes benchmarks/results/continuation.json. Nothing is asserted.
"""

import json
import os
import platform
import sys
import time
from pathlib import Path

import jaxgear as jg

jg.placement.configure()  # one XLA device per core, before JAX starts
import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxgear import bifurcation  # noqa: E402

GRIDS = {
    "make_run": dict(gear=2, rpm=np.linspace(1000, 20000, 200), lyapunov=True),
    "fig07_09": dict(gear=1, rpm=np.linspace(1000, 20000, 200)),
    "fig15": dict(gear=2, rpm=11100.0, param="tvms_ratio", values=np.linspace(3.33, 20, 200)),
}
WAYS = {
    "baseline": dict(chain="sequential", settle=False),
    "settled": dict(chain="sequential", settle=True),
    "default": dict(chain="auto", settle=True),
}


def _small(kw):
    """The same sweep on 4 points of its axis (to compile first)."""
    kw = dict(kw)
    if "values" in kw:
        kw["values"] = kw["values"][:4]
    else:
        kw["rpm"] = kw["rpm"][:4]
    return kw


def _compare(base, ds):
    regime_same = bool(np.array_equal(base["regime"].values, ds["regime"].values))
    periodic = np.char.startswith(base["regime"].values.astype(str), "periodic")
    worst = {}
    for name in [v for v in ds.data_vars if v.startswith(("ppv_", "rms_"))]:
        a, b = base[name].values[periodic], ds[name].values[periodic]
        worst[name] = float(np.nanmax(np.abs(b / a - 1))) if a.size else 0.0
    per_regime = {}
    for regime in np.unique(base["regime"].values):
        where = base["regime"].values == regime
        per_regime[str(regime)] = dict(points=int(where.sum()),
                                       transient_fixed=float(base["transient_periods"].values[where].mean()),
                                       transient_run=float(ds["transient_periods"].values[where].mean()))
    return dict(regimes_identical=regime_same, regime_differences=int((base["regime"].values != ds["regime"].values).sum()),
                periodic_points=int(periodic.sum()), largest_relative_change_periodic=worst, per_regime=per_regime)


def main(quick=False):
    rows = {}
    for name, kw in GRIDS.items():
        if quick:
            kw = dict(kw, **({"values": kw["values"][::8]} if "values" in kw else {"rpm": kw["rpm"][::8]}))
        kw = dict(kw, sweep="both")
        row, base = {}, None
        for way, opts in WAYS.items():
            bifurcation(**_small(kw), **opts)
            started = time.perf_counter()
            ds = bifurcation(**kw, **opts)
            seconds = time.perf_counter() - started
            entry = dict(seconds=seconds, pieces=int(ds.attrs["chain_pieces"]),
                         seams_recomputed=int(ds.attrs["seams_recomputed"]), passes=int(ds.attrs["chain_passes"]))
            if base is None:
                base = ds
            else:
                entry.update(speedup=row["baseline"]["seconds"] / seconds, **_compare(base, ds))
            row[way] = entry
            print(f"{name} {way}: {seconds:.1f} s, {entry['pieces']} piece(s) per direction, "
                  f"{entry['seams_recomputed']} seam(s) recomputed"
                  + (f", {entry['speedup']:.2f}x the baseline, regimes identical: {entry['regimes_identical']}"
                     if way != "baseline" else ""), flush=True)
        rows[name] = row
    meta = dict(machine=platform.machine(), processor=platform.processor(), cpus=os.cpu_count(),
                python=sys.version.split()[0], jax=jax.__version__, devices=[str(d) for d in jax.devices()],
                date=time.strftime("%Y-%m-%d %H:%M"), quick=quick)
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "continuation.json").write_text(json.dumps(dict(meta=meta, grids=rows), indent=1))


if __name__ == "__main__":
    main("--quick" in sys.argv[1:])
