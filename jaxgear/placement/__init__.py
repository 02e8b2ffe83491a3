"""Where the work runs: XLA devices and processes (`devices`), and how a sweep's points are batched (`layout`).

`configure(n)` splits this host into n CPU devices (call it before JAX computes anything; the
command line does it for you from `--devices`, default one per core); `initialize(...)` joins a
multi-process run over JAX's distributed runtime. Both load `devices` (and JAX) when first used.
"""

__all__ = ["configure", "initialize"]


def __getattr__(name: str):
    if name not in __all__:
        raise AttributeError(f"module 'jaxgear.placement' has no attribute {name!r}")
    from jaxgear.placement import devices

    return getattr(devices, name)
