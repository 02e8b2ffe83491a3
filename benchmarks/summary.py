"""The `make bench` table: every figure of this run's benchmarks, beside the performance targets.

Reads what the benchmark scripts of this `make bench` wrote in benchmarks/results/ (each one
measured its ratios against a baseline in its own process), prints one table and writes
benchmarks/results/latest.json: machine, versions, date, every figure, and each target with
the measured value and whether it was met. Nothing is asserted: a target missed is reported,
with the reason in benchmarks/README.md.

    .venv/bin/python benchmarks/summary.py
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def _load(name):
    path = RESULTS / name
    return json.loads(path.read_text()) if path.exists() else None


def targets(compare, fig11, cost, devices=None, width=None, figures=None, drivetrain=None, continuation=None):
    """(what, measured, target, met) for each of the performance issue's targets that was measured."""
    rows = []
    if compare:
        r = compare["rates"]
        dop = next(v for k, v in r.items() if k.startswith("scipy DOP853"))
        rows.append(("jaxgear / scipy DOP853 (points/s, matched accuracy)", dop["jaxgear_speedup"], ">= 300"))
        rows.append(("jaxgear / numba RK4 prange", r["numba prange"]["jaxgear_speedup"], ">= 3"))
        rows.append(("sweep on 1 device / hand-written lax.scan RK4 (time)", compare["sweep_1_device_over_scan"],
                     "<= 1.25"))
        rows.append(("2 devices / 1 device, the comparison work (speed-up)", compare["devices_speedup"], ">= 1.8"))
        if "processes_speedup" in compare:
            rows.append(("2 processes x 1 device / 1 device (speed-up)", compare["processes_speedup"], ">= 1.8"))
        rows.append(("Lyapunov / state-only sweep (time)", compare["lyapunov_over_state_only"], "<= 2"))
        rows.append(("compile, batched sweep (s)", r["jaxgear"]["compile_s"], "< 10"))
    if cost:
        for row in cost["rows"]:
            rows.append((f"diffrax stepping / hand-written scan, gear {row['gear']}, {row['rpm']:.0f} rpm",
                         row["diffrax_over_scan"], "<= 1.25"))
            rows.append((f"whole simulate / hand-written scan, gear {row['gear']}, {row['rpm']:.0f} rpm",
                         row["simulate_over_scan"], "<= 1.25"))
    if devices:
        for case, what in (("speed", "speed sweep, 128 steps/period"), ("map", "2-D map speed x bearing stiffness"),
                           ("map+mle", "2-D map with the MLE")):
            if case in devices["cases"]:
                rows.append((f"2 devices / 1 device, {what} (speed-up)", devices["cases"][case]["speedup"], ">= 1.8"))
    if width:
        best = max(width["widths"].values(), key=lambda r: r["fraction_of_core_peak"])
        rows.append(("wide batch, best width: % of one core's nominal peak", 100 * best["fraction_of_core_peak"],
                     ">= 30"))
    if drivetrain:
        for case, what in (("speed", "speed sweep"), ("map", "2-D map speed x half-shaft stiffness")):
            if case in drivetrain["cases"]:
                rows.append((f"described / hand-written transmission, {what} (speed, t_hand / t_described)",
                             drivetrain["cases"][case]["ratio"], ">= 0.95"))
    if continuation:
        for grid, what in (("make_run", "`make run` map, 400 points with the MLE"), ("fig07_09", "Figs. 7/9 grid"),
                           ("fig15", "Fig. 15 grid")):
            if grid in continuation["grids"]:
                g = continuation["grids"][grid]
                if grid == "make_run":
                    rows.append((f"{what}, the default (s)", g["default"]["seconds"], "< 25"))
                rows.append((f"{what}: baseline / default (speed-up)", g["default"]["speedup"], ">= 1"))
    if figures and figures.get("complete"):
        rows.append(("the paper's figure set, Figs 6-17 (s, wall)", figures["total_s"], "< 300"))
    if fig11:
        f = fig11["fig11_both_directions"]
        rows.append(("Fig. 11, 1024 speeds x 2 directions, one chain each, fixed transient (s)", f["sweep"]["seconds"],
                     "< 60"))
        if "default" in f:
            rows.append(("Fig. 11, 1024 speeds x 2 directions, the default (s)", f["default"]["seconds"], "< 60"))
        rows.append(("Lyapunov / state-only, continuation sweep (time)", f["lyapunov_over_state_only"]["ratio"], "<= 2"))
        rows.append(("compile + 4-speed warm-up, Fig. 11 continuation (s)", f["sweep"]["compile_and_small_sweep_s"],
                     "< 10"))
    out = []
    for what, value, goal in rows:
        op, bound = goal.split()
        bound = float(bound)
        met = {">=": value >= bound, "<=": value <= bound, "<": value < bound}[op]
        out.append(dict(what=what, measured=value, target=goal, met=bool(met)))
    return out


def markdown(compare, fig11, goals, meta):
    """The performance tables of docs/performance.md (The latest `make bench`), from this run's figures."""
    lines = [f"Measured on {meta.get('cpu_line', meta.get('cpu'))}, {meta['date']}.", "",
             "| method (same work, one process) | points/s | RHS evaluations/s | GFLOP/s | % of peak | jaxgear is |",
             "|---|---|---|---|---|---|"]
    for k, v in compare["rates"].items():
        lines.append(f"| {k} | {v['points_per_s']:.2f} | {v['rhs_per_s']:.3g} | {v['gflops']:.2f} | "
                     f"{100 * v['fraction_of_peak']:.2f} | {v['jaxgear_speedup']:.2f}x |")
    lines += ["", "| target | measured | goal | met |", "|---|---|---|---|"]
    for g in goals:
        lines.append(f"| {g['what']} | {g['measured']:.2f} | {g['target']} | {'yes' if g['met'] else '**no**'} |")
    if fig11:
        f = fig11["fig11_both_directions"]
        lines += ["", f"Fig. 11, {f['n_speeds']} speeds x 2 directions: {f['sweep']['seconds']:.0f} s "
                  f"({f['sweep']['steps'] / 1e6:.0f} M RK4 steps, {f['sweep']['us_per_step']:.2f} us per step), "
                  f"peak RSS {f['peak_rss_gb']:.2f} GB."]
    return "\n".join(lines)


def main():
    compare, fig11 = _load("compare.json"), _load("fig11.json")
    cost, width, gradient = _load("simulate_cost.json"), _load("batch_width.json"), _load("gradient.json")
    devices, figures, drivetrain = _load("devices.json"), _load("figures.json"), _load("drivetrain.json")
    continuation = _load("continuation.json")
    import jax
    import numpy as np

    versions = dict(python=sys.version.split()[0], jax=jax.__version__, numpy=np.__version__)
    try:
        import diffrax, equinox, numba, scipy  # noqa: E401

        versions.update(diffrax=diffrax.__version__, equinox=equinox.__version__, scipy=scipy.__version__,
                        numba=numba.__version__)
    except ImportError:
        pass
    from flops import cpu_line, machine_peak

    peak = machine_peak()
    meta = dict(date=time.strftime("%Y-%m-%d %H:%M %Z"), machine=platform.machine(), system=platform.system(),
                cpu=peak["cpu"], cores=os.cpu_count(), vector=peak["vector"], float64_lanes=peak["float64_lanes"],
                ghz_nominal=peak["ghz"], cpu_line=cpu_line(peak), versions=versions)
    print(f"measured on: {meta['cpu_line']} ({meta['date']})")
    goals = targets(compare, fig11, cost, devices, width, figures, drivetrain, continuation)
    latest = dict(meta=meta, targets=goals, compare=compare, fig11=fig11, simulate_cost=cost, batch_width=width,
                  gradient=gradient, devices=devices, figures=figures, drivetrain=drivetrain, continuation=continuation)
    if compare:
        print(f"\nSame work, one process ({compare['work']['points']} speeds x "
              f"{compare['work']['transient'] + compare['work']['record']} periods, accuracy {compare['work']['tolerance']:g}):")
        print(f"{'method':<40} {'points/s':>9} {'RHS/s':>10} {'GFLOP/s':>8} {'% peak':>7} {'jaxgear is':>11}")
        for k, v in compare["rates"].items():
            print(f"{k:<40} {v['points_per_s']:9.2f} {v['rhs_per_s']:10.3g} {v['gflops']:8.2f} "
                  f"{100 * v['fraction_of_peak']:7.2f} {v['jaxgear_speedup']:10.2f}x")
    if fig11:
        f = fig11["fig11_both_directions"]
        print(f"\nFig. 11, {f['n_speeds']} speeds x 2 directions: {f['sweep']['seconds']:.0f} s "
              f"({f['sweep']['us_per_step']:.2f} us/step), peak RSS {f['peak_rss_gb']:.2f} GB")
    if width:
        print("\nvmap width profile (1 core): " + ", ".join(
            f"{w}: {r['us_per_step_per_point']:.2f} us ({100 * r['fraction_of_core_peak']:.1f} %)"
            for w, r in width["widths"].items()))
    print(f"\n{'target':<62} {'measured':>9} {'goal':>8}  met")
    for g in goals:
        print(f"{g['what']:<62} {g['measured']:9.2f} {g['target']:>8}  {'yes' if g['met'] else 'NO'}")
    if compare:
        print("\nMarkdown (docs/performance.md, The latest `make bench`):\n")
        print(markdown(compare, fig11, goals, meta))
    path = RESULTS / "latest.json"
    path.write_text(json.dumps(latest, indent=1, default=float) + "\n")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
