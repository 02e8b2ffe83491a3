"""The studies every model runs through: `simulation`, `sweep` (bifurcation maps), `exponents` (Lyapunov),
`orbits` (shooting and continuation of periodic orbits), `objectives`, `sensitivity`, `optimise`, `shift`,
`accelerations`. Each is imported where it is used; the main functions are re-exported by `jaxgear`."""

import importlib
import pkgutil

_MODULES = tuple(m.name for m in pkgutil.iter_modules(__path__))


def __getattr__(name: str):  # `jaxgear.studies.sweep` after `import jaxgear`: the study loaded on first use
    if name not in _MODULES:
        raise AttributeError(f"module 'jaxgear.studies' has no attribute {name!r}")
    return importlib.import_module(f"jaxgear.studies.{name}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULES))
