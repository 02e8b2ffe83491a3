"""jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.

Float64 is switched on at import: mesh deflections of ~1e-8 m sit beside
r*theta terms of ~1e2 m, which float32 cannot resolve (MODEL.md Sec. 0).

XLA's CPU backend runs one computation on about one core, so, unless the user
has already chosen (XLA_FLAGS, or JAX imported first), the host is split into
one XLA device per core (JAXGEAR_DEVICES overrides the count). Sweeps shard
their independent work (continuation chains, batches of points) across them;
everything else stays on the first device as usual.
"""

import os as _os
import sys as _sys

if "jax" not in _sys.modules and "xla_force_host_platform_device_count" not in _os.environ.get("XLA_FLAGS", ""):
    _n = _os.environ.get("JAXGEAR_DEVICES") or str(len(_os.sched_getaffinity(0)) if hasattr(_os, "sched_getaffinity") else (_os.cpu_count() or 1))
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={int(_n)}").strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from jaxgear.params import Params, ParameterError  # noqa: E402
from jaxgear.models.twospeed import (  # noqa: E402
    TwoSpeed,
    assemble,
    static_equilibrium,
    vector_field,
)
from jaxgear.simulate import Simulation, simulate  # noqa: E402

__all__ = [
    "Params",
    "ParameterError",
    "TwoSpeed",
    "assemble",
    "static_equilibrium",
    "vector_field",
    "Simulation",
    "simulate",
]
__version__ = "0.1.0"
