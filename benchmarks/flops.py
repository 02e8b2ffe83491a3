"""FLOPs of one RK4 step of the 20-DOF vector field, and the machine's peak, for FLOP-rate fractions.

The count is XLA's own (`compiled.cost_analysis()["flops"]`) for one compiled RK4 step of
`twospeed.vector_field`: what the CPU is asked to do, dense 20x20 couplings included, not a
hand count of the nonzero terms. Transcendentals (the TVMS/STE harmonics' sin/cos) are
reported apart and not counted as FLOPs.

Peak: cores x clock x FLOPs per cycle per core, with FLOPs per cycle = 2 (FMA) x 2 (FMA units)
x the float64 lanes of the widest vector extension (AVX-512: 8, AVX2: 4, SSE2/NEON: 2). The
clock is /proc/cpuinfo's nominal MHz; turbo and AVX-512 down-clocking move the true peak by
tens of percent, so the fraction is an order-of-magnitude figure, stated with its assumptions.
"""

from __future__ import annotations

import os
import re

import jaxgear  # noqa: F401  (x64)
import jax

from jaxgear.models import twospeed
from jaxgear.params import Params


def rk4_step_cost(gear: int = 2, rpm: float = 3000.0) -> dict:
    """XLA's FLOP and transcendental counts of one RHS evaluation and of one RK4 step."""
    m = twospeed.prepare(twospeed.assemble(Params(), gear, rpm))
    y = twospeed.static_equilibrium(m)
    f = twospeed.vector_field
    h = float(m.mesh_period) / 128

    def step(t, y):
        k1 = f(t, y, m)
        k2 = f(t + h / 2, y + h / 2 * k1, m)
        k3 = f(t + h / 2, y + h / 2 * k2, m)
        k4 = f(t + h, y + h * k3, m)
        return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def cost(fn):
        c = jax.jit(fn).lower(0.1, y).compile().cost_analysis()
        c = c[0] if isinstance(c, (list, tuple)) else c
        return float(c.get("flops", 0.0)), float(c.get("transcendentals", 0.0))

    rhs_flops, rhs_trans = cost(lambda t, y: f(t, y, m))
    step_flops, step_trans = cost(step)
    return dict(rhs_flops=rhs_flops, rhs_transcendentals=rhs_trans, rk4_step_flops=step_flops,
                rk4_step_transcendentals=step_trans)


def machine_peak(cores: int | None = None) -> dict:
    """Nominal float64 peak of the cores this process may use (see the module docstring)."""
    cores = cores or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
    flags, mhz, model = "", None, "unknown"
    try:
        text = open("/proc/cpuinfo").read()
        flags = re.search(r"^flags\s*:(.*)$", text, re.M).group(1)
        mhz = float(re.search(r"^cpu MHz\s*:\s*([\d.]+)", text, re.M).group(1))
        model = re.search(r"^model name\s*:\s*(.*)$", text, re.M).group(1).strip()
    except (OSError, AttributeError):
        pass
    lanes = 8 if " avx512f" in flags else 4 if " avx2" in flags else 2
    vector = {8: "AVX-512", 4: "AVX2"}.get(lanes, "SSE2/NEON")
    per_cycle = 2 * 2 * lanes
    ghz = (mhz or 0.0) / 1e3
    return dict(cpu=model, cores=cores, ghz=ghz, vector=vector, float64_lanes=lanes, flops_per_cycle_per_core=per_cycle,
                peak_gflops=cores * ghz * per_cycle,
                assumption="2 FMA units per core, nominal clock, widest vector extension")


def cpu_line(peak: dict | None = None) -> str:
    """The machine in one line, as every timing names it: model, cores, vector width, nominal clock."""
    p = peak or machine_peak()
    return (f"{p['cpu']}, {p['cores']} cores, {p['vector']} ({p['float64_lanes']} float64 lanes), "
            f"{p['ghz']:.1f} GHz nominal")


if __name__ == "__main__":
    import sys

    if "--cpu" in sys.argv[1:]:  # `make bench` starts with this line: the machine its numbers belong to
        print(f"make bench on: {cpu_line()}")
    else:
        print(rk4_step_cost())
        print(machine_peak())
