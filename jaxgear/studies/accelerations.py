"""RMS vibration accelerations of the shafts over speed, in both gears: the paper's Fig. 6 quantity.

For each gear and input speed, the RMS over the record (after the transient, every RK4 step)
of the translational accelerations (x, y radial; z axial) of the gear bodies: input shaft =
the active pinion p_n, intermediate shaft = the final-drive pinion p0 (and the active wheel
g_n), output = the final-drive wheel g0 (docs/model.md, specification S6 and Sec. 9 item 25). The paper
measured 500-3000 rpm in 250 rpm steps; its values are not public, only the trends (largest at
1750 rpm, dips at 750, 1500 and 2500 rpm). One compiled call per gear (`objectives.band_values`,
mode 'moments'); the numbers are those `jaxgear simulate` reports as `rms_acc_<axis>_<body>`.
Gears and speeds are refused in one line when repeated (a dataset's axis holds each value once).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from jaxgear.models.base import check_distinct
from jaxgear.models.twospeed import BODY_NAMES, TwoSpeed
from jaxgear.params import ParameterError, Params
from jaxgear.studies import objectives

__all__ = ["shaft_accelerations", "SHAFTS"]

# shaft label -> body of `twospeed.BODY_NAMES`
SHAFTS = {"input": "p", "intermediate": "p0", "intermediate_wheel": "g", "output": "g0"}


def shaft_accelerations(params: Params | None = None, *, gears=(1, 2), rpm=None) -> xr.Dataset:
    """RMS accelerations (m/s^2) over dims (gear, rpm, shaft, axis), with PPV/RMS of the meshes' flags."""
    p = Params() if params is None else params
    rpm = np.arange(500.0, 3001.0, 250.0) if rpm is None else rpm
    if not isinstance(p, Params):
        raise ParameterError(f"the Fig. 6 survey is of the twospeed transmission: it takes Params, got {type(p).__name__}")
    gears = [gears] if isinstance(gears, (int, np.integer)) else list(gears)
    if not gears:
        raise ParameterError("gears: give at least one gear (1, 2 or both)")
    models = [TwoSpeed(p, gear=g) for g in gears]
    gears = [m.gear for m in models]
    check_distinct("gear", np.asarray(gears, dtype=float))
    rpm = models[0].check_speeds(rpm)
    rms = np.empty((len(gears), len(rpm), len(SHAFTS), 3))
    ok_all = np.empty((len(gears), len(rpm)), dtype=bool)
    for i, model in enumerate(models):
        band = objectives.make_band(model, rpm)
        ms, ok, _ = objectives.band_values(model, band, "", mode="moments")
        n_obs = len(model.observables)
        acc = np.sqrt(np.asarray(ms)[:, n_obs:]).reshape(len(rpm), len(BODY_NAMES), 3)
        for k, body in enumerate(SHAFTS.values()):
            rms[i, :, k, :] = acc[:, BODY_NAMES.index(body), :]
        ok_all[i] = ok
    rms = np.where(ok_all[:, :, None, None], rms, np.nan)
    ds = xr.Dataset(
        {"rms_acceleration": (("gear", "rpm", "shaft", "axis"), rms,
                              {"units": "m/s^2", "long_name": "RMS translational acceleration over the record"}),
         "status": (("gear", "rpm"), np.where(ok_all, "ok", "diverged").astype(object))},
        coords={"gear": gears, "rpm": ("rpm", rpm, {"units": "rev/min"}), "shaft": list(SHAFTS),
                "axis": ["x", "y", "z"]},
        attrs=dict(model="twospeed", quantity="Fig. 6", body_of_shaft=str(SHAFTS),
                   motor_torque=float(p.motor_torque)),
    )
    ds["status"] = ds["status"].astype(str)
    return ds
