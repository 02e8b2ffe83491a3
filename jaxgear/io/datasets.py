"""Results as labelled `xarray.Dataset`s with units and every parameter as attributes, ready for netCDF.

* `simulation_dataset`: one operating point of any model (series, Poincare samples, spectra,
  every objective of the model, the final state, the status).
* `shift_dataset`: a gear shift's transient with its numbers.

(A sweep's dataset is the sweep's own return value: `jaxgear.studies.sweep.dataset`.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr

from jaxgear.models.synchronized import Schedule
from jaxgear.params import Params, attribute_value
from jaxgear.studies.shift import ShiftResult
from jaxgear.studies.simulation import STATUS, Simulation
from jaxgear.studies.sweep.dataset import observable_attrs, observable_meaning

__all__ = ["simulation_dataset", "shift_dataset"]

MEASURE_WORDS = {"ppv": "PPV", "rms": "RMS (mean included)", "rms_ac": "RMS about the mean"}


def _measure_of(objective: str, observables) -> tuple[str | None, str | None]:
    """('ppv' | 'rms' | 'rms_ac', observable) of an objective of an observable, else (None, None)."""
    for kind in sorted(MEASURE_WORDS, key=len, reverse=True):  # rms_ac_ before rms_
        rest = objective[len(kind) + 1:] if objective.startswith(kind + "_") else None
        if rest in observables:
            return kind, rest
    return None, None


def simulation_dataset(sim: Simulation, **settings) -> xr.Dataset:
    """Time series, Poincare samples, spectra, objectives and the parameters of one simulation.

    `settings` (solver, transient periods, ...) are stored as attributes.
    """
    model = sim.model
    names = model.observables
    X, Xdot = np.asarray(sim.X), np.asarray(sim.Xdot)
    PX, PXdot = np.asarray(sim.poincare_X), np.asarray(sim.poincare_Xdot)
    t = np.asarray(sim.t)
    ok = sim.ok
    order, amps = (np.asarray(a) for a in sim.spectrum())
    state_names = list(model.state_names)
    coords = {
        "order": ("order", order, {"units": "1", "long_name": "f / f_forcing (the stroboscopic frequency 1/T)"}),
        "time": ("time", t, {"units": model.time_unit, "long_name": "time"}),
        "period": ("period", np.arange(PX.shape[0]), {"units": "1", "long_name": "period index k, t_k = t_0 + k T"}),
        "state": ("state", np.array(state_names), {"long_name": "state component (coordinates, then rates)"}),
    }
    data = {}
    meanings = {name: observable_meaning(model, name) for name in names}
    for j, name in enumerate(names):
        meaning = meanings[name]
        data[name] = ("time", X[:, j], observable_attrs(meaning, "{}"))
        data[name + "_dot"] = ("time", Xdot[:, j], observable_attrs(meaning, "rate of {}", scaled=False))
        data["poincare_" + name] = ("period", PX[:, j], observable_attrs(meaning, "{} at t_k"))
        data["poincare_" + name + "_dot"] = ("period", PXdot[:, j],
                                             observable_attrs(meaning, "rate of {} at t_k", scaled=False))
        data["spectrum_" + name] = ("order", amps[:, j], observable_attrs(meaning, "amplitude spectrum of {}"))
    physical = {}
    for objective in model.objective_names():
        value = float(model.objective(objective, sim.moments, sim.arrays)) if ok else np.nan
        kind, name = _measure_of(objective, names)
        if name is None:
            data[objective] = ((), value, {"units": model.objective_unit(objective),
                                           "long_name": f"{objective} over the record"})
            continue
        meaning = meanings[name]
        data[objective] = ((), value, observable_attrs(meaning, MEASURE_WORDS[kind] + " of {} over the record"))
        text, scale, unit = meaning
        if scale is not None and str(unit).isidentifier():  # the same number in metres, beside it
            physical[f"{objective}_{unit}"] = ((), value * scale, {
                "units": str(unit), "long_name": f"{MEASURE_WORDS[kind]} of {text.split(' / ')[0]} over the record "
                                                 f"({objective} x {scale:g} {unit})"})
    data.update(physical)
    y = np.asarray(sim.y)
    coordinates = model.coordinates
    if coordinates is not None:
        n = len(coordinates)
        coords["coordinate"] = ("coordinate", np.array(coordinates), {"long_name": "generalised coordinate"})
        # one variable over coordinates of several kinds (translations, rotations): each in its own SI unit
        data["q"] = (("time", "coordinate"), y[:, :n], {"long_name": "coordinates (SI: m or rad each)"})
        data["qdot"] = (("time", "coordinate"), y[:, n:], {"long_name": "rates (SI: m/s or rad/s each)"})
    else:
        data["y"] = (("time", "state"), y, {"long_name": "state"})
    data["final_state"] = ("state", np.asarray(sim.final_y), {"long_name": "state at the end, for continuation"})
    status = int(sim.status)
    data["status"] = ((), status, {"units": "1", "long_name": "0 ok, 1 diverged, 2 max_steps",
                                   "flag_meanings": STATUS[status]})
    attrs = dict(model=model.name, label=model.label(), observables=",".join(names),
                 steps_per_period=sim.steps_per_period,
                 samples_per_period=sim.samples_per_period, period=float(sim.period),
                 final_time=float(sim.final_t), status=STATUS[status])
    attrs.update({k: attribute_value(v) for k, v in model.options().items()})
    attrs.update({k: attribute_value(v) for k, v in model.describe(sim.arrays).items()})
    attrs.update({k: attribute_value(v) for k, v in settings.items()})
    attrs.update(model.params.attributes())
    return xr.Dataset(data, coords=coords, attrs=attrs)


def shift_dataset(res: ShiftResult, params: Params):
    """The transient as an xarray Dataset (time series; the shift's numbers and all parameters as attributes)."""
    s = res.series
    units = dict(motor_speed="rad/s", sleeve_speed="rad/s", pinion_speed="rad/s", side_speed="rad/s",
                 wheel_speed="rad/s", cone_torque="N m", motor_torque="N m", output_torque="N m")
    names = dict(motor_speed="motor speed", sleeve_speed="synchronizer sleeve speed",
                 pinion_speed="pinion speed (slot of the engaged or engaging gear)",
                 side_speed="momentum-weighted speed of the new gear's pinion side",
                 wheel_speed="vehicle (wheel) speed", cone_torque="cone friction torque T_S on the pinion",
                 motor_torque="motor torque T_m", output_torque="half-shaft (output) torque")
    data = {k: ("time", s[k], {"units": units[k], "long_name": names[k]}) for k in units}
    backlash = float(params.backlash)
    data["X_stage"] = ("time", s["x_m"][:, 0] / backlash, {"units": "1", "long_name": "x_m / s of the engaged stage"})
    data["X_final"] = ("time", s["x_m"][:, 1] / backlash, {"units": "1", "long_name": "x_m0 / s, final drive"})
    data["force_stage"] = ("time", s["mesh_force"][:, 0], {"units": "N", "long_name": "mesh force, engaged stage"})
    data["force_final"] = ("time", s["mesh_force"][:, 1], {"units": "N", "long_name": "mesh force, final drive"})
    data["mode"] = ("time", s["mode"].astype(np.int32), {"long_name": "0 old gear engaged, 1 sleeve slipping, 2 new gear engaged"})
    attrs = dict(model="twospeed shift", gear_from=res.gear_from, gear_to=res.gear_to, rpm=res.rpm,
                 synchronised=int(res.synchronised))
    for f in dataclasses.fields(Schedule):
        attrs[f"schedule_{f.name}_s"] = float(getattr(res.schedule, f.name))
    for key in ("sync_time", "rigid_sync_time", "slip_at_engage", "lock_time", "output_torque_before",
                "output_torque_after", "output_torque_min", "torque_dip", "torque_hole", "momentum_error"):
        v = getattr(res, key)
        attrs[key] = float(v) if math.isfinite(v) else -1.0
    for key in ("peak_mesh_force", "peak_lock_force", "steady_mesh_force"):
        attrs[key + "_stage"], attrs[key + "_final"] = (float(v) for v in getattr(res, key))
    attrs.update(params.attributes())
    return xr.Dataset(data, coords={"time": ("time", s["t"], {"units": "s"})}, attrs=attrs)
