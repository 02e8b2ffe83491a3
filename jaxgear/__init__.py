"""jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.

The front door: the models, their parameters and every study, for any model::

    import jaxgear as jg
    model = jg.TwoSpeed(jg.Params(bearing_stiffness=1e8), gear=2, rpm=4246.0)
    sim = jg.simulate(model)
    ds = jg.bifurcation(model, rpm=np.linspace(1000, 20000, 200), sweep="both", lyapunov=True)

What importing does: it switches JAX to float64 (`jax_enable_x64`), which the physics needs
(mesh deflections of ~1e-8 m sit beside r*theta terms of ~1e2 m, which float32 cannot
resolve; docs/model.md, specification S0), and nothing else (in the `jaxgear` command's own process it also
takes Ctrl-C from the first instant: `jaxgear.interrupt`). Placing work on devices is a separate, explicit
step: the command line splits the host into one XLA device per core (`--devices N`); in
Python call `jaxgear.placement.configure()` (one per core, or `configure(n)`) before JAX
computes anything, or work runs on JAX's default device.

Layout: `params` -> `physics` -> `models` -> `integrate`, `placement` -> `analysis` ->
`studies` -> `io`, `plot` -> `cli` (docs/architecture.md).
"""

from jaxgear.interrupt import take_early_interrupts

take_early_interrupts()  # only in the jaxgear command's own process (see jaxgear.interrupt)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from jaxgear.models import GearPair, Model, TwoSpeed  # noqa: E402
from jaxgear.models.gear_pair import GearPairParams  # noqa: E402
from jaxgear.models.twospeed import assemble, static_equilibrium, vector_field  # noqa: E402
from jaxgear.params import ParameterError, Params, ParameterSet, choice, harmonics, number  # noqa: E402
from jaxgear.studies.exponents import lyapunov  # noqa: E402
from jaxgear.studies.optimise import optimise  # noqa: E402
from jaxgear.studies.sensitivity import sensitivity  # noqa: E402
from jaxgear.studies.shift import shift  # noqa: E402
from jaxgear.studies.simulation import Simulation, simulate  # noqa: E402
from jaxgear.studies.sweep import bifurcation  # noqa: E402

__all__ = [
    "Model", "TwoSpeed", "GearPair", "Params", "GearPairParams", "ParameterSet", "ParameterError",
    "number", "choice", "harmonics", "assemble", "static_equilibrium", "vector_field",
    "Simulation", "simulate", "bifurcation", "lyapunov", "sensitivity", "optimise", "shift",
]
__version__ = "0.2.0"  # the source tree's; installed, jaxgear.io.provenance.version() reads the metadata
