"""Time to solution of the paper's Fig. 11 sweep, against a Python loop of `simulate` in the same process.

The sweep is timed as one chain per direction with the fixed transient (the baseline of issue 27's
items 1 and 2), then as the default (settled points stop early, verified pieces side by side).

    .venv/bin/python benchmarks/bifurcation_bench.py [N]     # default N = 1024 speeds, both directions

Also: the cost of propagating the maximal Lyapunov exponent relative to the state-only sweep.

Baseline: the same continuation done the obvious way, a Python loop calling `jaxgear.simulate`
point after point (each from its neighbour's final state), timed on a subset of the speeds and
compared per integration step. Both use the same integrator, step and transients, so the ratio
is the cost of the sweep machinery versus per-point dispatch. Writes
benchmarks/results/fig11.json (machine, versions, every figure). Nothing is asserted.
"""

import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import jaxgear as jg

jg.placement.configure()  # one XLA device per core, before JAX starts
import jax
import numpy as np

from jaxgear import bifurcation


def total_steps(p, gear, rpm):
    model = jg.TwoSpeed(p, gear)
    steps = model.default_steps({"rpm": rpm})
    steps = 32 * np.ceil(steps / 32)
    fresh = model.default_transient({"rpm": rpm[:1]}, False)[0]
    cont = model.default_transient({"rpm": rpm}, True)
    record = model.default_record()
    trans = np.concatenate([[fresh], cont[1:]])
    return float(np.sum(steps * (trans + record)))


def loop_baseline(p, gear, rpm):
    """Continuation by a Python loop over simulate (the way a user without the sweep would write it)."""
    model = jg.TwoSpeed(p, gear)
    y, t = None, 0.0
    for i, r in enumerate(rpm):
        kw = {} if y is None else dict(y0=y, t0=t * rpm[i - 1] / r,
                                       transient=int(model.default_transient({"rpm": [r]}, True)[0]))
        sim = jg.simulate(p, gear=gear, rpm=float(r), **kw)
        y, t = sim.final_y, float(sim.final_t)
    jax.block_until_ready(y)


def main(n=1024):
    p, gear = jg.Params(), 2
    rpm = np.linspace(1000, 20000, n)
    # warm-up: compile once on a small sweep (same shapes except the chain length)
    started = time.perf_counter()
    bifurcation(gear=gear, rpm=rpm[:4], sweep="both")
    compile_s = time.perf_counter() - started
    started = time.perf_counter()
    ds = bifurcation(gear=gear, rpm=rpm, sweep="both", chain="sequential", settle=False)
    sweep_s = time.perf_counter() - started
    # the default: settled points stop early and the chains run in verified pieces where the layout finds that
    # quicker (its program has other shapes than the 4-speed warm-up's: its compile is inside this time)
    started = time.perf_counter()
    default = bifurcation(gear=gear, rpm=rpm, sweep="both")
    default_s = time.perf_counter() - started
    same = bool(np.array_equal(default["regime"].values, ds["regime"].values))
    steps = 2 * total_steps(p, gear, rpm)
    subset = rpm[:: max(1, n // 8)][:8]
    loop_baseline(p, gear, subset[:2])  # compile
    started = time.perf_counter()
    loop_baseline(p, gear, subset)
    loop_s = time.perf_counter() - started
    loop_steps = total_steps(p, gear, subset)
    # cost of the Lyapunov exponent relative to the state-only sweep (same points, compiled first)
    few = np.linspace(1000, 20000, 32)
    bifurcation(gear=gear, rpm=few[:2], lyapunov=True)
    bifurcation(gear=gear, rpm=few[:2])
    started = time.perf_counter()
    bifurcation(gear=gear, rpm=few)
    state_s = time.perf_counter() - started
    started = time.perf_counter()
    bifurcation(gear=gear, rpm=few, lyapunov=True)
    lyap_s = time.perf_counter() - started
    rows = dict(
        sweep=dict(points=2 * n, seconds=sweep_s, steps=steps, us_per_step=1e6 * sweep_s / steps,
                   compile_and_small_sweep_s=compile_s, failed=int(ds.attrs["n_failed"]),
                   how="one chain per direction, fixed transient"),
        default=dict(seconds=default_s, speedup=sweep_s / default_s, pieces=int(default.attrs["chain_pieces"]),
                     seams_recomputed=int(default.attrs["seams_recomputed"]), regimes_identical=same,
                     regime_differences=int((default["regime"].values != ds["regime"].values).sum()),
                     transient_periods_run=float(default["transient_periods"].values.sum()),
                     transient_periods_fixed=float(ds["transient_periods"].values.sum())),
        python_loop_of_simulate=dict(points=len(subset), seconds=loop_s, steps=loop_steps,
                                     us_per_step=1e6 * loop_s / loop_steps),
        peak_rss_gb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
        ratio_loop_over_sweep_per_step=(loop_s / loop_steps) / (sweep_s / steps),
        extrapolated_loop_seconds_for_full_sweep=loop_s / loop_steps * steps,
        lyapunov_over_state_only=dict(points=len(few), state_s=state_s, lyapunov_s=lyap_s, ratio=lyap_s / state_s),
    )
    meta = dict(machine=platform.machine(), processor=platform.processor(), cpus=os.cpu_count(),
                python=sys.version.split()[0], jax=jax.__version__, devices=[str(d) for d in jax.devices()],
                date=time.strftime("%Y-%m-%d %H:%M"))
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / "fig11.json").write_text(json.dumps(dict(meta=meta, fig11_both_directions=dict(n_speeds=n, **rows)), indent=1))
    print(f"Fig. 11 sweep, {n} speeds x 2 directions: {sweep_s:.1f} s ({rows['sweep']['us_per_step']:.2f} us/step, "
          f"{steps / 1e6:.1f} M steps); compile + 4-speed warm-up {compile_s:.1f} s")
    d = rows["default"]
    print(f"the default (settled points stop early, {d['pieces']} verified pieces per direction, "
          f"{d['seams_recomputed']} seams recomputed): {default_s:.1f} s, {d['speedup']:.2f}x; "
          f"regimes identical: {same} ({d['regime_differences']} differ)")
    print(f"Python loop of simulate: {rows['python_loop_of_simulate']['us_per_step']:.2f} us/step -> "
          f"{rows['extrapolated_loop_seconds_for_full_sweep']:.0f} s for the same sweep "
          f"(sweep is {rows['ratio_loop_over_sweep_per_step']:.2f}x faster per step)")
    print(f"Lyapunov exponent alongside: {lyap_s:.1f} s vs {state_s:.1f} s state only on {len(few)} speeds "
          f"-> {lyap_s / state_s:.2f}x")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1024)
