"""The sweep's result as a labelled `xarray.Dataset`: Poincare samples, PPV/RMS, regimes, exponents.

Arrays from the engine come as (direction, n_values, n_speeds, [member], ...); the dataset drops
the axes a sweep does not have (one direction, no parameter, no speed axis) and names the rest:
`direction`, the parameter, the speed axis, `member`, `sample`. Regimes come from the Poincare
samples (`jaxgear.analysis.classify`), refined to 'chaotic' by the maximal exponent when it was
propagated; failed points are NaN with status 'diverged', the others untouched.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from jaxgear.analysis import classify
from jaxgear.models import Model
from jaxgear.studies.sweep.grid import Grid

__all__ = ["sweep_dataset", "AXIS_NAMES"]

AXIS_NAMES = {"rpm": "input (pinion) speed"}


def sweep_dataset(model: Model, grid: Grid, param, res: dict, sweep, directions, n_record, elapsed,
                  attractor_tolerance, lyapunov) -> xr.Dataset:
    """res: arrays of shape (direction, n_values, n_speeds, [member], ...)."""
    names = model.observables
    values, speeds = grid.values, grid.speeds
    ok = np.asarray(res["finite"], dtype=bool)
    lead_dims, coords = [], {}
    if directions is not None and sweep == "both":
        lead_dims.append("direction")
        coords["direction"] = ("direction", np.array(directions), {"long_name": "sweep direction of the continuation"})
    if param is not None:
        lead_dims.append(param)
        coords[param] = (param, values, {"units": model.axis_unit(param), "long_name": param.replace("_", " ")})
    axis = model.speed_axis
    if axis is not None:
        lead_dims.append(axis)
        coords[axis] = (axis, speeds, {"units": model.axis_unit(axis), "long_name": AXIS_NAMES.get(axis, axis)})

    drop = {0: sweep != "both", 1: param is None, 2: axis is None}

    def shape(a):
        """(direction, n_values, n_speeds, ...) -> the dataset's leading dims (length-1 axes of no meaning dropped)."""
        return a[tuple(0 if drop[ax] else slice(None) for ax in range(3))]

    ensemble = sweep == "ensemble"
    member_dims = ["member"] if ensemble else []
    dims = lead_dims + member_dims
    data = {}
    mask = lambda a: np.where(ok, a, np.nan)  # noqa: E731
    for j, name in enumerate(names):
        P = np.where(ok[..., None], res["poincare"][..., j], np.nan)
        Pd = np.where(ok[..., None], res["poincare_rate"][..., j], np.nan)
        mx, mn = res["maximum"][..., j], res["minimum"][..., j]
        mean, ms = res["mean"][..., j], res["mean_square"][..., j]
        data[name] = (dims + ["sample"], shape(P), {"units": "1", "long_name": f"{name} at the Poincare section"})
        data[name + "_dot"] = (dims + ["sample"], shape(Pd), {"units": "1", "long_name": f"{name}_dot at the Poincare section"})
        data["ppv_" + name] = (dims, shape(mask(mx - mn)), {"units": "1", "long_name": f"peak-to-peak {name}"})
        data["rms_" + name] = (dims, shape(mask(np.sqrt(ms))), {"units": "1", "long_name": f"RMS of {name} (mean included)"})
        data["mean_" + name] = (dims, shape(mask(mean)), {"units": "1", "long_name": f"mean of {name}"})
    # regimes from the Poincare samples of all observables
    Y = np.asarray(res["poincare"])
    flat_Y = Y.reshape((-1,) + Y.shape[-2:])
    flat_ok = ok.reshape(-1)
    labels = [classify.classify(y, bool(g)) for y, g in zip(flat_Y, flat_ok)]
    regime = np.array([classify.regime_label(*lab) for lab in labels], dtype=object).reshape(ok.shape)
    period = np.array([lab[1] for lab in labels]).reshape(ok.shape)
    if lyapunov:
        per_period = np.where(ok, res["log_stretch"].sum(axis=-1) / n_record, np.nan)
        mle = per_period / res["period"]
        chaotic = np.asarray(model.is_chaotic(np.nan_to_num(mle), np.nan_to_num(per_period))) & ok
        regime = np.where(chaotic, "chaotic", regime)
        data["mle"] = (dims, shape(mle), {"units": model.exponent_unit,
                                          "long_name": "maximal Lyapunov exponent over the record"})
        data["mle_per_period"] = (dims, shape(per_period), {"units": "1", "long_name": "mle x forcing period"})
    status = np.where(ok, "ok", "diverged").astype(object)
    data["regime"] = (dims, shape(regime).astype(str),
                      {"long_name": "periodic-n | quasi-periodic | irregular | chaotic (with mle) | failed"})
    data["period"] = (dims, shape(period), {"units": "1",
                                            "long_name": "period of the Poincare sequence in forcing periods (0: none)"})
    data["status"] = (dims, shape(status).astype(str), {"long_name": "ok | diverged"})
    if ensemble:
        K = ok.shape[-1]
        flat_runs = Y.reshape((-1, K) + Y.shape[-2:])
        flat_okK = ok.reshape(-1, K)
        counts, members = zip(*[classify.count_attractors(r, g, attractor_tolerance) for r, g in zip(flat_runs, flat_okK)])
        counts = np.array(counts).reshape(ok.shape[:-1])
        data["n_attractors"] = (lead_dims, shape(counts), {"long_name": "distinct attractors among the members"})
        data["attractor"] = (dims, shape(np.array(members).reshape(ok.shape)), {"long_name": "attractor label of each member (-1 failed)"})
    attrs = dict(model=model.name, observables=",".join(names), speed_axis=axis or "", sweep=sweep,
                 record_periods=n_record, lyapunov=int(lyapunov),
                 elapsed_s=elapsed, n_points=int(ok.size), n_failed=int((~ok).sum()),
                 steps_per_period_min=int(grid.steps.min()), steps_per_period_max=int(grid.steps.max()))
    attrs.update(model.options())
    if param is not None:
        attrs["param"] = param
    attrs.update(model.params.attributes())
    return xr.Dataset(data, coords=coords, attrs=attrs)
