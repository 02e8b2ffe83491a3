"""Results to netCDF-4/HDF5 files (`h5netcdf`), compressed, with CF-style attributes, written atomically.

Every numeric variable is stored zlib-compressed (level 4, byte shuffle: lossless). Float64
samples of irregular motion hardly compress (the paper's Fig. 16 result: 5.9 MB as netCDF-3,
5.2 MB; Figs. 11/13: 3.95 -> 3.40 MB), and HDF5's own structure adds ~50 kB to a small file;
what netCDF-4 brings is chunked, lazily read, unlimited-size files that every tool of the
field opens. Every file carries CF's `Conventions`, `source` and `history` (the
jaxgear version and the command line: `jaxgear.io.provenance`) beside the model's parameters
that the dataset's own attributes hold. Reading accepts what earlier versions wrote too
(netCDF-3 through scipy), by the file's signature.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from jaxgear.io.files import write_atomic
from jaxgear.io.provenance import attributes

__all__ = ["write_netcdf", "read_netcdf", "COMPRESSION"]

COMPRESSION = {"zlib": True, "complevel": 4, "shuffle": True}


def _encoding(ds: xr.Dataset) -> dict:
    """Compression for each numeric variable (text and 0-d values are stored as they are)."""
    return {name: dict(COMPRESSION) for name, var in ds.variables.items()
            if var.ndim > 0 and np.issubdtype(var.dtype, np.number)}


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write `ds` as compressed netCDF-4 through `files.write_atomic`: an interrupted or failed write never
    leaves half a file and never touches a previous one. In a distributed run only process 0 writes.

    The provenance attributes are added to a copy (`ds` itself is not changed); a `history` the
    dataset already has (a result read back and written again) is kept, the new line first.
    """
    ds = ds.copy(deep=False)
    ds.attrs = dict(ds.attrs)
    made = attributes()
    if ds.attrs.get("history"):
        made["history"] = f"{made['history']}\n{ds.attrs['history']}"
    ds.attrs.update(made)
    encoding = _encoding(ds)
    for var in ds.variables.values():  # encodings read from another file (netCDF-3, zarr) do not carry over
        var.encoding = {k: v for k, v in var.encoding.items()
                        if k == "_FillValue" or (k == "dtype" and np.issubdtype(v, np.number))}
    return write_atomic(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding))


def read_netcdf(path: str | Path) -> xr.Dataset:
    """A result file read whole into memory (and closed): netCDF-4 (this version) or netCDF-3 (earlier ones)."""
    with open(path, "rb") as handle:
        magic = handle.read(4)
    engine = "scipy" if magic[:3] == b"CDF" else "h5netcdf"
    with xr.open_dataset(path, engine=engine) as ds:
        return ds.load()
