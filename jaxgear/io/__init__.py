"""Results to files: datasets, netCDF-4, JSON, the zarr store of a long map, provenance.

* `datasets`: a simulation's and a shift's results as labelled `xarray.Dataset`s.
* `netcdf`, `jsonfile`: atomic writes (a temporary file, then rename); process 0 only.
* `store`: a long map run in chunks into a zarr store, resumable after a kill (`run_chunked`).
* `provenance`: the version, command line and time every result file carries.

(Progress on the terminal is `jaxgear.progress`, used by the studies below this layer too.)
The names below load their module (xarray, netCDF) when first used: the command line reads `files` and
`provenance` before any work, and those import neither.
"""

import importlib

_PUBLIC = {"simulation_dataset": "datasets", "shift_dataset": "datasets", "write_netcdf": "netcdf",
           "read_netcdf": "netcdf", "write_json": "jsonfile", "plain": "jsonfile"}

__all__ = ["simulation_dataset", "shift_dataset", "write_netcdf", "read_netcdf", "write_json", "plain"]


_MODULES = ("datasets", "files", "jsonfile", "netcdf", "provenance", "stamp", "store")


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(f"jaxgear.io.{_PUBLIC[name]}"), name)
    elif name in _MODULES:
        value = importlib.import_module(f"jaxgear.io.{name}")
    else:
        raise AttributeError(f"module 'jaxgear.io' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_MODULES))
