"""Result files: netCDF-4 (HDF5), compressed, with CF-style provenance; earlier netCDF-3 files still read."""

import numpy as np
import xarray as xr

from jaxgear.io import read_netcdf, write_netcdf
from jaxgear.io.provenance import set_command_line, version


def _result():
    rpm = np.linspace(1000.0, 2000.0, 50)
    return xr.Dataset({"ppv_Xm2": ("rpm", np.sin(rpm / 300.0), {"units": "1", "long_name": "PPV of X_m2"}),
                       "regime": ("rpm", np.where(rpm > 1500, "chaotic", "period-1")),
                       "status": ((), 0)},
                      coords={"rpm": ("rpm", rpm, {"units": "rev/min"})}, attrs={"param_bearing_stiffness": 1e8})


def test_results_are_compressed_netcdf4_with_their_provenance(tmp_path):
    path = tmp_path / "r.nc"
    set_command_line(["bifurcation", "--rpm", "1000:2000:50", "--out", str(path)])
    try:
        write_netcdf(_result(), path)
    finally:
        set_command_line(None)
    assert path.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"  # HDF5, i.e. netCDF-4
    with xr.open_dataset(path) as ds:  # xarray's own reader, no engine named
        assert ds["ppv_Xm2"].encoding["zlib"] and ds["ppv_Xm2"].encoding["complevel"] == 4
        assert ds["ppv_Xm2"].attrs["units"] == "1" and ds["rpm"].attrs["units"] == "rev/min"
        assert ds.attrs["Conventions"].startswith("CF-") and ds.attrs["jaxgear_version"] == version()
        assert ds.attrs["source"] == f"jaxgear {version()}"
        assert ds.attrs["history"].endswith(f"jaxgear bifurcation --rpm 1000:2000:50 --out {path}")
        assert ds.attrs["param_bearing_stiffness"] == 1e8
    back = read_netcdf(path)
    names = ["ppv_Xm2", "regime", "status"]
    xr.testing.assert_equal(back[names], _result()[names])  # values, dims, coordinates
    assert all(back[n].attrs == _result()[n].attrs for n in names)


def test_a_result_written_again_keeps_its_history(tmp_path):
    write_netcdf(_result(), tmp_path / "a.nc")
    first = read_netcdf(tmp_path / "a.nc")
    write_netcdf(first, tmp_path / "b.nc")
    lines = read_netcdf(tmp_path / "b.nc").attrs["history"].splitlines()
    assert len(lines) == 2 and lines[1] == first.attrs["history"]


def test_netcdf3_files_of_earlier_versions_still_read(tmp_path):
    old = tmp_path / "old.nc"
    _result().to_netcdf(old, engine="scipy")  # what jaxgear wrote before 0.2
    assert old.read_bytes()[:3] == b"CDF"
    ds = read_netcdf(old)
    np.testing.assert_array_equal(ds["ppv_Xm2"].values, _result()["ppv_Xm2"].values)
    assert list(ds["regime"].values[:2]) == ["period-1", "period-1"]


def test_a_result_opens_lazily_as_dask_arrays(tmp_path):
    write_netcdf(_result(), tmp_path / "m.nc")
    with xr.open_dataset(tmp_path / "m.nc", chunks={}) as ds:
        assert ds["ppv_Xm2"].chunks is not None  # dask: nothing read yet
        np.testing.assert_array_equal(ds["ppv_Xm2"].mean().compute(), _result()["ppv_Xm2"].mean())


def test_json_results_say_where_they_came_from(tmp_path):
    import json

    from jaxgear.io import write_json

    write_json({"objective": "rms_Xm2", "value": float("nan")}, tmp_path / "s.json")
    data = json.loads((tmp_path / "s.json").read_text())
    assert data["value"] is None and data["provenance"]["jaxgear_version"] == version()
    assert data["provenance"]["history"].split(": ", 1)[1]  # the command line
