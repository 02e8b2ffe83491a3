"""Results as labelled xarray Datasets, written to netCDF (scipy's netCDF3 backend, no C library needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from jaxgear.models import twospeed
from jaxgear.params import FIELD_INFO, Params
from jaxgear.simulate import STATUS, Simulation


def mesh_names(gear: int) -> tuple[str, str]:
    """Names of the two active meshes' dimensionless displacements, e.g. ('Xm2', 'Xm0')."""
    return f"Xm{gear}", "Xm0"


def simulation_dataset(sim: Simulation, params: Params, **settings) -> xr.Dataset:
    """Time series, Poincare samples, spectra, PPV/RMS and the parameters of one simulation.

    `settings` (solver, transient periods, ...) are stored as attributes.
    """
    names = mesh_names(sim.gear)
    X, Xdot = np.asarray(sim.X), np.asarray(sim.Xdot)
    PX, PXdot = np.asarray(sim.poincare_X), np.asarray(sim.poincare_Xdot)
    t = np.asarray(sim.t)
    f_h = float(sim.mesh_frequency[0]) / (2 * np.pi)  # Hz
    ok = sim.ok
    data = {}
    order, amps = (np.asarray(a) for a in sim.spectrum())
    coords = {
        "order": ("order", order, {"units": "1", "long_name": "f / f_hn"}),
        "time": ("time", t, {"units": "s", "long_name": "time"}),
        "period": ("period", np.arange(PX.shape[0]), {"long_name": "mesh period index k, t_k = t_0 + k T_hn"}),
        "coordinate": ("coordinate", np.array(twospeed.COORDINATES)),
        "state": ("state", np.array([c for c in twospeed.COORDINATES] + [c + "_dot" for c in twospeed.COORDINATES])),
    }
    for j, name in enumerate(names):
        label = "active stage" if j == 0 else "final drive"
        data[name] = ("time", X[:, j], {"units": "1", "long_name": f"x_m/s, {label} mesh"})
        data[name + "_dot"] = ("time", Xdot[:, j], {"units": "1", "long_name": f"xdot_m/(s omega_c), {label} mesh"})
        data["poincare_" + name] = ("period", PX[:, j], {"units": "1", "long_name": f"{name} at t_k"})
        data["poincare_" + name + "_dot"] = ("period", PXdot[:, j], {"units": "1", "long_name": f"{name}_dot at t_k"})
        data["spectrum_" + name] = ("order", amps[:, j], {"units": "1", "long_name": f"amplitude spectrum of {name}"})
        for measure, values, text in (("ppv", sim.ppv, "peak-to-peak"), ("rms", sim.rms, "RMS (mean included)"),
                                      ("rms_ac", sim.rms_ac, "RMS of the fluctuation")):
            value = float(values[j]) if ok else np.nan
            data[f"{measure}_{name}"] = ((), value, {"units": "1", "long_name": f"{text} of {name} over the record"})
    from jaxgear.objectives import AXES, BODY_NAMES, from_simulation

    for name in [f"rms_acc_{a}_{b}" for b in BODY_NAMES for a in AXES] + [f"rms_acc_{a}" for a in AXES] + ["rms_acc"]:
        value = from_simulation(sim, name) if ok else np.nan
        data[name] = ((), value, {"units": "m/s^2", "long_name": f"{name}: RMS translational acceleration over the record"})
    data["q"] = (("time", "coordinate"), np.asarray(sim.y[:, :20]), {"units": "rad or m", "long_name": "coordinates"})
    data["qdot"] = (("time", "coordinate"), np.asarray(sim.y[:, 20:]), {"units": "rad/s or m/s", "long_name": "rates"})
    data["final_state"] = ("state", np.asarray(sim.final_y), {"long_name": "state at the end, for continuation"})
    data["status"] = ((), int(sim.status), {"long_name": "0 ok, 1 diverged, 2 max_steps", "flag_meanings": STATUS[int(sim.status)]})
    attrs = dict(
        model="twospeed",
        gear=sim.gear,
        rpm=float(sim.rpm),
        mesh_frequency_hz=f_h,
        final_mesh_frequency_hz=float(sim.mesh_frequency[1]) / (2 * np.pi),
        steps_per_period=sim.steps_per_period,
        samples_per_period=sim.samples_per_period,
        final_time_s=float(sim.final_t),
        status=STATUS[int(sim.status)],
        **{k: _attr(v) for k, v in settings.items()},
    )
    for name, value in params.to_dict().items():
        attrs[f"param_{name}"] = _attr(value)
        attrs[f"param_{name}_units"] = FIELD_INFO[name]["unit"]
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _attr(value):
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, list):
        return str(value)
    if value is None:
        return "none"
    return value


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write atomically (a temporary file, then rename), so an interrupted write never leaves half a file.

    In a distributed run only process 0 writes (every process holds the same results).
    """
    from jaxgear import devices

    path = Path(path)
    if not devices.is_leader():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    ds.to_netcdf(tmp, engine="scipy")
    tmp.replace(path)
    return path
