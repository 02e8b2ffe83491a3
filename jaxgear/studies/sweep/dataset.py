"""The sweep's result as a labelled `xarray.Dataset`: Poincare samples, PPV/RMS, regimes, exponents.

Arrays from the engine come as (direction, n_values, n_speeds, [member], ...); the dataset drops
the axes a sweep does not have (one direction, no parameter, no speed axis) and names the rest:
`direction`, the parameter, the speed axis, `member`, `sample`. Regimes come from the Poincare
samples (`jaxgear.analysis.classify`), refined to 'chaotic' by the maximal exponent when it was
propagated; failed points are NaN with status 'diverged', the others untouched.

Units: every observable is a pure number (`units: "1"`) whose meaning the model states
(`Model.observable_meaning`): its variables and the ones derived from it say it in their
`long_name` ("PPV of x_m2 / s (s = 40 um, half backlash)") and in `meaning` (the text alone,
for figures); where the model gives a physical scale, `physical_scale` and `physical_units`
say that value x physical_scale is the quantity in physical_units (the deflection in m). This is
deliberately not CF's `scale_factor`, which readers would apply on reading.

Band summaries (`band_summaries`): a sweep over (parameter x speed) also holds, per parameter
value, the mean over the speed band of each PPV/RMS (`band_mean_<name>`), the chaotic fraction
of the band (with exponents) and the points counted (`band_points`), failed points left out.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from jaxgear.analysis import classify
from jaxgear.models import Model
from jaxgear.studies.sweep.grid import Grid

__all__ = ["sweep_dataset", "point_regimes", "band_summaries", "observable_meaning", "observable_attrs", "AXIS_NAMES"]

AXIS_NAMES = {"rpm": "input (pinion) speed"}
_UNIT_WORDS = {"rev/min": "rpm"}


def observable_meaning(model: Model, name: str, param: str | None = None) -> tuple[str, float | None, str]:
    """`model.observable_meaning(name)` as it holds over a sweep of `param`.

    Where the swept parameter changes the meaning (a sweep of the twospeed model's backlash
    changes s), the text keeps the quantity and says that its scale varies, and no scale is given.
    Whether it does is asked of the model at values of its own (its value x 1.5, / 1.5, + 1), not
    at the sweep's: every chunk of a chunked map gets the same attributes.
    """
    text, scale, unit = model.observable_meaning(name)
    scale = None if scale is None else float(scale)
    if param is not None:
        try:
            base = float(model.value(param))
        except Exception:  # not a scalar of the model's own: nothing to probe
            return text, scale, unit
        for value in (base * 1.5, base / 1.5, base + 1.0):
            try:
                other_text, other_scale, other_unit = model.replace(**{param: value}).observable_meaning(name)
            except Exception:  # a value the model cannot take: another probe says it
                continue
            other_scale = None if other_scale is None else float(other_scale)
            if (other_text, other_scale, other_unit) != (text, scale, unit):
                return f"{text.split(' (')[0]} (its scale varies with {param})", None, unit
    return text, scale, unit


def observable_attrs(meaning: tuple[str, float | None, str], long_name: str, *, scaled: bool = True) -> dict:
    """Attributes of a variable of an observable: `long_name` (`long_name` with "{}" replaced by the meaning's
    text), `units` "1", `meaning` and, where `scaled` and the meaning has a scale, `physical_scale` and
    `physical_units` (value x physical_scale is the quantity in physical_units)."""
    text, scale, unit = meaning
    attrs = {"units": "1", "long_name": long_name.format(text), "meaning": text}
    if scaled and scale is not None:
        attrs["physical_scale"] = float(scale)
        attrs["physical_units"] = str(unit)
    return attrs


def _band_text(ds: xr.Dataset, axis: str) -> str:
    """'6000-10000 rpm': the speed band of `ds` (its end points and unit)."""
    v = np.asarray(ds[axis].values, dtype=float)
    unit = str(ds[axis].attrs.get("units", ""))
    unit = _UNIT_WORDS.get(unit, unit)
    if not unit or unit in ("1", "-"):
        return f"{axis} = {v.min():g}-{v.max():g}"
    return f"{v.min():g}-{v.max():g} {unit}"


def band_summaries(ds: xr.Dataset) -> xr.Dataset:
    """`ds` with per-parameter summaries over its speed band: `band_mean_<v>` for each `ppv_*`/`rms_*`
    variable, `band_points` and (where the sweep has exponents) `chaotic_fraction`.

    For a sweep over (parameter x speed), the speed axis having at least two speeds; any other
    dataset is returned as it is. The band is the whole speed axis (and the members of an
    ensemble). `band_mean_<v>`: the mean of the finite values over the band's points that did not
    fail (`status` 'ok'); NaN where all failed. `band_points`: the points that did not fail.
    `chaotic_fraction`: the share of those whose `regime` is 'chaotic' (NaN where none is left).
    Works on a finished dataset (a merged chunked map too) and gives the same result when applied
    again (the summaries are recomputed from the points).
    """
    param, axis = ds.attrs.get("param"), ds.attrs.get("speed_axis") or None
    if not param or not axis or param not in ds.dims or axis not in ds.dims or ds.sizes[axis] < 2:
        return ds
    over = [d for d in (axis, "member") if d in ds.dims]
    band = _band_text(ds, axis)
    ok = ds["status"] == "ok" if "status" in ds else xr.ones_like(ds[f"ppv_{observable_names(ds)[0]}"], dtype=bool)
    points = ok.sum(over)
    out = ds.copy()
    for name in [str(n) for n in ds.data_vars if str(n).startswith(("ppv_", "rms_")) and axis in ds[n].dims]:
        var = ds[name]
        good = ok & np.isfinite(var)
        total = var.where(good, 0.0).sum(over)
        count = good.sum(over)
        mean = (total / count.where(count > 0)).astype(float)
        attrs = {k: v for k, v in var.attrs.items() if k in ("units", "meaning", "physical_scale", "physical_units")}
        attrs["long_name"] = f"mean over {band} of {var.attrs.get('long_name', name)}"
        out[f"band_mean_{name}"] = mean.assign_attrs(attrs)
    out["band_points"] = points.astype(np.int64).assign_attrs(
        units="1", long_name=f"points over {band} that did not fail (those the band means and fraction count)")
    if "mle" in ds and "regime" in ds:
        chaotic = ((ds["regime"] == "chaotic") & ok).sum(over)
        out["chaotic_fraction"] = (chaotic / points.where(points > 0)).astype(float).assign_attrs(
            units="1", long_name=f"fraction of the points over {band} that are chaotic (of those that did not fail)")
    return out


def observable_names(ds: xr.Dataset) -> list[str]:
    """The observables of a sweep's dataset (its `observables` attribute)."""
    return [n for n in str(ds.attrs.get("observables", "")).split(",") if n]


def point_regimes(model: Model, res: dict, n_record: int, lyapunov: bool):
    """Each point's regime label, period (in forcing periods, 0: none) and, with `lyapunov`, its maximal exponent
    (per unit of time and per period; else None): from the Poincare samples of all observables
    (`classify.classify`), 'chaotic' where the model's threshold says so. `res`: the engine's arrays by
    name (`poincare` (..., P, k), `finite`, `log_stretch`, `period`), any leading shape."""
    ok = np.asarray(res["finite"], dtype=bool)
    Y = np.asarray(res["poincare"])
    flat_Y = Y.reshape((-1,) + Y.shape[-2:])
    labels = [classify.classify(y, bool(g)) for y, g in zip(flat_Y, ok.reshape(-1))]
    regime = np.array([classify.regime_label(*lab) for lab in labels], dtype=object).reshape(ok.shape)
    period = np.array([lab[1] for lab in labels]).reshape(ok.shape)
    mle = per_period = None
    if lyapunov:
        per_period = np.where(ok, np.asarray(res["log_stretch"]).sum(axis=-1) / n_record, np.nan)
        mle = per_period / np.asarray(res["period"])
        chaotic = np.asarray(model.is_chaotic(np.nan_to_num(mle), np.nan_to_num(per_period))) & ok
        regime = np.where(chaotic, "chaotic", regime)
    return regime, period, mle, per_period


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
        meaning = observable_meaning(model, name, param)
        data[name] = (dims + ["sample"], shape(P), observable_attrs(meaning, "{} at the Poincare section"))
        data[name + "_dot"] = (dims + ["sample"], shape(Pd),
                               observable_attrs(meaning, "rate of {} at the Poincare section", scaled=False))
        data["ppv_" + name] = (dims, shape(mask(mx - mn)), observable_attrs(meaning, "PPV of {}"))
        data["rms_" + name] = (dims, shape(mask(np.sqrt(ms))), observable_attrs(meaning, "RMS (mean included) of {}"))
        data["mean_" + name] = (dims, shape(mask(mean)), observable_attrs(meaning, "mean of {}"))
    regime, period, mle, per_period = point_regimes(model, res, n_record, lyapunov)
    Y = np.asarray(res["poincare"])
    if lyapunov:
        data["mle"] = (dims, shape(mle), {"units": model.exponent_unit,
                                          "long_name": "maximal Lyapunov exponent over the record"})
        data["mle_per_period"] = (dims, shape(per_period), {"units": "1", "long_name": "mle x forcing period"})
    status = np.where(ok, "ok", "diverged").astype(object)
    data["regime"] = (dims, shape(regime).astype(str),
                      {"long_name": "periodic-n | quasi-periodic | irregular | chaotic (with mle) | failed"})
    data["period"] = (dims, shape(period), {"units": "1",
                                            "long_name": "period of the Poincare sequence in forcing periods (0: none)"})
    data["status"] = (dims, shape(status).astype(str), {"long_name": "ok | diverged"})
    if "transient" in res:
        data["transient_periods"] = (dims, shape(np.asarray(res["transient"])),
                                     {"units": "1", "long_name": "forcing periods of transient run (fewer than the "
                                      "maximum where the section settled)"})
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
    return band_summaries(xr.Dataset(data, coords=coords, attrs=attrs))
