"""jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.

Float64 is switched on at import: mesh deflections of ~1e-8 m sit beside
r*theta terms of ~1e2 m, which float32 cannot resolve (MODEL.md Sec. 0).

XLA's CPU backend runs one computation on about one core, so, unless the user
has already chosen (XLA_FLAGS, or a JAX computation before this import), the host
is split into one XLA device per core (`jaxgear.devices`; JAXGEAR_DEVICES or the
CLI's --devices N set the count). Sweeps shard their independent work
(continuation chains, batches of points) across them, and across processes in a
distributed run; everything else stays on the first device as usual.
"""

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from jaxgear import devices as _devices  # noqa: E402

_devices.configure(strict=False)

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
