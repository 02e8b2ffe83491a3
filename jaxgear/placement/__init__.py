"""Where the work runs: XLA devices and processes (`devices`), and how a sweep's points are batched (`layout`).

`configure(n)` splits this host into n CPU devices (call it before JAX computes anything; the
command line does it for you from `--devices`, default one per core); `initialize(...)` joins a
multi-process run over JAX's distributed runtime. Both load `devices` (and JAX) when first used.
"""

import importlib

__all__ = ["configure", "initialize"]
_MODULES = ("compile_cache", "devices", "layout", "memory")


def __getattr__(name: str):
    if name in __all__:
        value = getattr(importlib.import_module("jaxgear.placement.devices"), name)
    elif name in _MODULES:
        value = importlib.import_module(f"jaxgear.placement.{name}")
    else:
        raise AttributeError(f"module 'jaxgear.placement' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_MODULES))
