"""jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.

Float64 is switched on at import: mesh deflections of ~1e-8 m sit beside
r*theta terms of ~1e2 m, which float32 cannot resolve (MODEL.md Sec. 0).
"""

import jax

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
