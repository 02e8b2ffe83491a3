"""Results to files: datasets, netCDF-4, JSON, the zarr store of a long map, provenance.

* `datasets`: a simulation's and a shift's results as labelled `xarray.Dataset`s.
* `netcdf`, `jsonfile`: atomic writes (a temporary file, then rename); process 0 only.
* `store`: a long map run in chunks into a zarr store, resumable after a kill (`run_chunked`).
* `provenance`: the version, command line and time every result file carries.

(Progress on the terminal is `jaxgear.progress`, used by the studies below this layer too.)
"""

from jaxgear.io.datasets import shift_dataset, simulation_dataset
from jaxgear.io.jsonfile import plain, write_json
from jaxgear.io.netcdf import read_netcdf, write_netcdf

__all__ = ["simulation_dataset", "shift_dataset", "write_netcdf", "read_netcdf", "write_json", "plain"]
