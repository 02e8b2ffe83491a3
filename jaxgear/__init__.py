"""jaxgear: differentiable, vectorised simulation of nonlinear gear-transmission dynamics.

The front door: the models, their parameters and every study, for any model::

    import jaxgear as jg
    model = jg.TwoSpeed(jg.Params(bearing_stiffness=1e8), gear=2, rpm=4246.0)
    sim = jg.simulate(model)
    ds = jg.bifurcation(model, rpm=np.linspace(1000, 20000, 200), sweep="both", lyapunov=True)

What importing does: it switches JAX to float64 (`jax_enable_x64`), which the physics needs
(mesh deflections of ~1e-8 m sit beside r*theta terms of ~1e2 m, which float32 cannot
resolve; docs/model.md, specification S0), and nothing else: the names below are loaded when first
used (PEP 562), so that `import jaxgear` and the command line's `--version`, `--help` and refused
mistakes do not wait for JAX (docs/performance.md, start-up). JAX already imported is switched at once;
JAX not yet imported is switched the moment it is (a one-time import hook, `_Float64WhenImported`), by
whichever module imports it, in this process only. So every array of jaxgear's, and of a JAX imported
after jaxgear, is float64 (in the `jaxgear` command's own process
importing also takes Ctrl-C from the first instant: `jaxgear.interrupt`). Placing work on devices is a
separate, explicit step: the command line splits the host into one XLA device per core (`--devices N`);
in Python call `jaxgear.placement.configure()` (one per core, or `configure(n)`) before JAX computes
anything, or work runs on JAX's default device.

Layout: `params` -> `physics` -> `models` -> `integrate`, `placement` -> `analysis` ->
`studies` -> `io`, `plot` -> `cli` (docs/architecture.md).
"""

import importlib
import importlib.abc
import importlib.util
import sys

from jaxgear.interrupt import take_early_interrupts

take_early_interrupts()  # only in the jaxgear command's own process (see jaxgear.interrupt)


class _Float64WhenImported(importlib.abc.MetaPathFinder):
    """Finds `jax` as the other finders do, and switches it to float64 as soon as its package has run (once)."""

    def find_spec(self, name, path=None, target=None):
        if name != "jax":
            return None
        sys.meta_path.remove(self)  # from here on JAX is found as if this hook never was
        spec = importlib.util.find_spec("jax")
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            module.config.update("jax_enable_x64", True)

        spec.loader.exec_module = exec_module
        return spec


if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
elif not any(isinstance(f, _Float64WhenImported) for f in sys.meta_path):
    sys.meta_path.insert(0, _Float64WhenImported())

# public name -> the module that defines it (loaded on first use)
_PUBLIC = {
    "Model": "jaxgear.models", "TwoSpeed": "jaxgear.models", "GearPair": "jaxgear.models",
    "GearPairParams": "jaxgear.models.gear_pair",
    "assemble": "jaxgear.models.twospeed", "static_equilibrium": "jaxgear.models.twospeed",
    "vector_field": "jaxgear.models.twospeed",
    "ParameterError": "jaxgear.errors",
    "Params": "jaxgear.params", "ParameterSet": "jaxgear.params", "choice": "jaxgear.params",
    "harmonics": "jaxgear.params", "number": "jaxgear.params",
    "lyapunov": "jaxgear.studies.exponents", "optimise": "jaxgear.studies.optimise",
    "sensitivity": "jaxgear.studies.sensitivity", "shift": "jaxgear.studies.shift",
    "Simulation": "jaxgear.studies.simulation", "simulate": "jaxgear.studies.simulation",
    "bifurcation": "jaxgear.studies.sweep",
}
_SUBPACKAGES = ("analysis", "cli", "drivetrain", "errors", "integrate", "interrupt", "io", "models", "params",
                "physics", "placement", "plot", "progress", "studies", "units")

__all__ = [
    "Model", "TwoSpeed", "GearPair", "Params", "GearPairParams", "ParameterSet", "ParameterError",
    "number", "choice", "harmonics", "assemble", "static_equilibrium", "vector_field",
    "Simulation", "simulate", "bifurcation", "lyapunov", "sensitivity", "optimise", "shift",
]
__version__ = "0.2.0"  # the source tree's; installed, jaxgear.io.provenance.version() reads the metadata


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"jaxgear.{name}")
    else:
        raise AttributeError(f"module 'jaxgear' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))
