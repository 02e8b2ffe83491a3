"""Figures of results: one operating point, bifurcation diagrams, exponent maps, tuning, shifts, Fig. 6.

Every figure is drawn from a result's Dataset (or result object), whatever the model: the
observables are named in the dataset's `observables` attribute.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from jaxgear.io.files import write_atomic  # noqa: E402


def _save(fig, path: str | Path) -> Path:
    """Save through `io.files.write_atomic` (the format from the file's suffix), then close the figure."""
    path = Path(path)
    try:
        write_atomic(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip(".").lower() or "png", dpi=110))
    finally:
        plt.close(fig)
    return path


def observable_names(ds: xr.Dataset) -> list[str]:
    """The observables of a result dataset (its `observables` attribute)."""
    return [n for n in str(ds.attrs["observables"]).split(",") if n]


def simulation_figure(ds: xr.Dataset, path: str | Path, *, periods: int | None = None, max_order: float = 4.0) -> Path:
    """One row per observable x three panels (time history, phase portrait with Poincare points, FFT), saved to `path`.

    `periods`: how many periods of the record the time history shows (default the model's
    `display_periods`, two shaft turns for the twospeed model, else 8).
    """
    names = observable_names(ds)
    periods = int(ds.attrs.get("display_periods", 8)) if periods is None else periods
    n_show = min(ds.sizes["time"], periods * int(ds.attrs["samples_per_period"]))
    fig, axes = plt.subplots(len(names), 3, figsize=(13, 3.5 * len(names) + 0.5), constrained_layout=True,
                             squeeze=False)
    seconds = ds["time"].attrs.get("units") == "s"
    t = ds["time"].values[-n_show:] * (1e3 if seconds else 1.0)
    for row, name in enumerate(names):
        X, Xd = ds[name].values, ds[name + "_dot"].values
        ax = axes[row, 0]
        ax.plot(t, X[-n_show:], lw=0.8)
        for level in (-1, 1):
            ax.axhline(level, color="0.6", lw=0.6, ls="--")
        ax.set(xlabel="t (ms)" if seconds else "t", ylabel=name, title=f"{name}: time history (last {periods} periods)")
        ax = axes[row, 1]
        ax.plot(X, Xd, lw=0.3, color="C0", alpha=0.7)
        ax.plot(ds["poincare_" + name].values, ds["poincare_" + name + "_dot"].values, ".", ms=3, color="C3",
                label="Poincare (t = k T)")
        for level in (-1, 1):
            ax.axvline(level, color="0.6", lw=0.6, ls="--")
        ax.set(xlabel=name, ylabel=name + "_dot", title="phase portrait")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[row, 2]
        order = ds["order"].values
        keep = order <= max_order
        ax.plot(order[keep], ds["spectrum_" + name].values[keep], lw=0.8)
        ax.set(xlabel="f / f_forcing", ylabel="amplitude", title=f"FFT of {name}")
    status = ds.attrs.get("status", "ok")
    freq = f" (f_h = {ds.attrs['mesh_frequency_hz']:.1f} Hz)" if "mesh_frequency_hz" in ds.attrs else ""
    fig.suptitle(
        f"jaxgear {ds.attrs['model']}: {ds.attrs['label']}{freq}"
        f"   PPV {names[0]} = {float(ds['ppv_' + names[0]]):.3f}, RMS = {float(ds['rms_' + names[0]]):.3f}"
        + ("" if status == "ok" else f"   [{status.upper()}]")
    )
    return _save(fig, path)


def bifurcation_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """Bifurcation diagram(s) with PPV and RMS beneath (the paper's layout); forward blue, backward red.

    The horizontal axis is the sweep axis (speed, or the parameter when one speed is given);
    for a 2-D sweep the PPV of the first observable is drawn as a colour map instead.
    """
    names = observable_names(ds)
    param = ds.attrs.get("param")
    speed = ds.attrs.get("speed_axis") or None
    axes_2d = [d for d in (speed, param) if d and d in ds.dims and ds.sizes[d] > 1]
    if len(axes_2d) == 2:
        fig, ax = plt.subplots(figsize=(10, 6), constrained_layout=True)
        ppv = ds["ppv_" + names[0]]
        if "direction" in ppv.dims:
            ppv = ppv.isel(direction=0)
        mesh = ax.pcolormesh(ds[speed].values, ds[param].values, ppv.transpose(param, speed).values, shading="nearest")
        fig.colorbar(mesh, ax=ax, label=f"PPV {names[0]}")
        ax.set(xlabel="input speed (rpm)", ylabel=param, title=f"PPV of {names[0]} ({ds.attrs['sweep']})")
        return _save(fig, path)
    axis = axes_2d[0] if axes_2d else (speed if speed in ds.dims else param)
    other = [d for d in (speed, param) if d and d in ds.dims and d != axis]
    sel = {d: 0 for d in other}
    directions = list(ds["direction"].values) if "direction" in ds.dims else [ds.attrs["sweep"]]
    colours = {"forward": "C0", "backward": "C3"}
    with_mle = "mle" in ds
    rows = 4 if with_mle else 3
    fig, axes = plt.subplots(rows, len(names), figsize=(6.5 * len(names), 9 + 2 * with_mle), sharex=True,
                             squeeze=False, constrained_layout=True,
                             gridspec_kw=dict(height_ratios=[3, 1, 1] + [1] * with_mle))
    x = ds[axis].values
    for col, name in enumerate(names):
        for d, direction in enumerate(directions):
            sub = ds.isel(**sel, **({"direction": d} if "direction" in ds.dims else {}))
            P = sub[name]
            if "member" in P.dims:
                P = P.stack(s=("member", "sample")).transpose(axis, "s")
            c = colours.get(direction, "k")
            X = np.broadcast_to(x[:, None], P.shape)
            axes[0, col].plot(X.ravel(), P.values.ravel(), ".", ms=1.2, mew=0, color=c, alpha=0.5, rasterized=True)
            ppv, rms = sub["ppv_" + name], sub["rms_" + name]
            if "member" in ppv.dims:
                ppv, rms = ppv.max("member"), rms.max("member")
            axes[1, col].plot(x, ppv.values, color=c, lw=1, label=direction)
            axes[2, col].plot(x, rms.values, color=c, lw=1, label=direction)
            if with_mle:
                mle = sub["mle"]
                if "member" in mle.dims:
                    mle = mle.max("member")
                axes[3, col].plot(x, mle.values, color=c, lw=1, label=direction)
        for level in (-1, 1):
            axes[0, col].axhline(level, color="0.6", lw=0.6, ls="--")
        axes[0, col].set(ylabel=f"{name} (Poincare)", title=f"bifurcation diagram of {name}")
        axes[1, col].set(ylabel=f"PPV {name}")
        axes[2, col].set(ylabel=f"RMS {name}")
        if with_mle:
            axes[3, col].axhline(0.0, color="0.6", lw=0.6)
            axes[3, col].set(ylabel=f"MLE ({ds['mle'].attrs['units']})")
        axes[-1, col].set(xlabel="input speed (rpm)" if axis == "rpm" else axis)
        axes[1, col].legend(fontsize=8)
    where = ", ".join(f"{d} = {ds[d].values[0]:g}" for d in other)
    gear = f"gear {ds.attrs['gear']}, " if "gear" in ds.attrs else ""
    fig.suptitle(f"jaxgear {ds.attrs['model']}: {gear}{ds.attrs['sweep']} sweep over {axis}"
                 + (f" ({where})" if where else "") + f", {ds.attrs['n_points']} points in {ds.attrs['elapsed_s']:.0f} s")
    return _save(fig, path)


def branch_figure(branch: xr.Dataset, path: str | Path, *, sweep: xr.Dataset | None = None,
                  more: tuple | list = ()) -> Path:
    """A continued branch of periodic orbits: PPV of each observable against the parameter.

    Stable parts solid, unstable dashed, bifurcation points marked and labelled; a brute-force
    sweep (`bifurcation(..., sweep='both')`) of the same axis, if given, drawn beneath as dots
    (forward blue, backward red), so the branch shows where the jumps of the sweeps come from.
    `more`: other branches of the same axis (the period-2N branch born at a period doubling),
    each in a colour of its own, styled the same way, named by `attrs['label']` (default: its period).
    """
    param = branch.attrs["param"]
    names = [v[len("ppv_"):] for v in branch.data_vars if v.startswith("ppv_")]
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 3.6 * len(names)), sharex=True, squeeze=False,
                             constrained_layout=True)
    marks = {"fold": ("o", "C2"), "period-doubling": ("s", "C1"), "neimark-sacker": ("D", "C4"),
             "branch-point": ("v", "C6"), "grazing": ("^", "C5")}
    for row, name in enumerate(names):
        ax = axes[row, 0]
        if sweep is not None and f"ppv_{name}" in sweep:
            ppv = sweep[f"ppv_{name}"]
            axis = param if param in ppv.dims else ppv.dims[-1]
            directions = list(sweep["direction"].values) if "direction" in ppv.dims else ["forward"]
            for d, direction in enumerate(directions):
                y = ppv.isel(direction=d) if "direction" in ppv.dims else ppv
                ax.plot(sweep[axis].values, np.ravel(y.values), ".", ms=3, alpha=0.6,
                        color={"forward": "C0", "backward": "C3"}.get(direction, "k"), label=f"sweep {direction}")
        shown = set()
        for b, colour in zip([branch, *more], ["k", "C1", "C4", "C6", "C8"]):
            xb, yb, sb = b[param].values, b[f"ppv_{name}"].values, b["stable"].values
            for i in range(len(xb) - 1):  # each segment in the style of its stability
                style = "-" if sb[i] and sb[i + 1] else "--"
                ax.plot(xb[i : i + 2], yb[i : i + 2], style, color=colour, lw=1.2)
            for label, (marker, mark_colour) in marks.items():
                at = b["bifurcation"].values == label
                if at.any():
                    ax.plot(xb[at], yb[at], marker, color=mark_colour, ms=7,
                            label=None if label in shown else label)
                    shown.add(label)
                    for xi, yi in zip(xb[at], yb[at]):
                        ax.annotate(f"{label} {xi:.4g}", (xi, yi), textcoords="offset points", xytext=(4, 4),
                                    fontsize=7)
            if b is not branch:
                ax.plot([], [], "-", color=colour, label=b.attrs.get("label", f"period-{b.attrs.get('periods', '?')} branch"))
        ax.plot([], [], "-", color="k", label="stable orbit")
        ax.plot([], [], "--", color="k", label="unstable orbit")
        ax.set(ylabel=f"PPV {name}")
        ax.legend(fontsize=7, loc="best")
    period = branch.attrs.get("periods", 1)
    axes[-1, 0].set(xlabel=param)
    axes[0, 0].set_title(f"{branch.attrs.get('model', '')}: period-{period} orbits by continuation "
                         f"({branch.attrs.get('stop_reason', '').split(':')[0]})", fontsize=9)  # the why is in attrs
    return _save(fig, path)


def chaos_map_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """Colour map of the maximal Lyapunov exponent over (parameter, speed), chaotic region outlined.

    A map with one axis (a model without a speed axis) is drawn as the exponent's curve.
    """
    if "rpm" not in ds.dims:
        return mle_curves_figure(ds, path)
    param = ds.attrs["param"]
    mle = ds["mle"]
    if "direction" in mle.dims:
        mle = mle.isel(direction=0)
    chaotic = (ds["regime"] == "chaotic")
    if "direction" in chaotic.dims:
        chaotic = chaotic.isel(direction=0)
    x = ds["rpm"].values if "rpm" in ds.dims else np.arange(1)
    y = ds[param].values
    Z = mle.transpose(param, "rpm").values
    fig, ax = plt.subplots(figsize=(10, 5.5), constrained_layout=True)
    lim = np.nanmax(np.abs(Z)) if np.isfinite(Z).any() else 1.0
    mesh = ax.pcolormesh(x, y, Z, shading="nearest", cmap="RdBu_r", vmin=-lim, vmax=lim)
    fig.colorbar(mesh, ax=ax, label=f"MLE ({ds['mle'].attrs['units']})")
    C = chaotic.transpose(param, "rpm").values.astype(float)
    if 0 < C.sum() < C.size and len(x) > 1 and len(y) > 1:
        ax.contour(x, y, C, levels=[0.5], colors="k", linewidths=1.0)
    if len(y) > 2 and np.all(y > 0) and y.max() / y.min() > 20:
        ax.set_yscale("log")
    gear = f"gear {ds.attrs['gear']}, " if "gear" in ds.attrs else ""
    ax.set(xlabel="input speed (rpm)", ylabel=param,
           title=f"jaxgear: maximal Lyapunov exponent, {gear}chaotic region outlined "
                 f"({ds.attrs['n_points']} points, {ds.attrs['elapsed_s']:.0f} s)")
    return _save(fig, path)


def chaos_sensitivity_figure(frac: xr.Dataset, path: str | Path, *, band=None) -> Path:
    """Chaotic fraction of a speed band, and its first/last chaotic speeds, against the map's parameter."""
    param = frac.attrs["param"]
    v = frac[param].values
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    a1.plot(v, frac["chaotic_fraction"].values, "o-")
    a1.set(ylabel="chaotic fraction", ylim=(-0.05, 1.05),
           title="share of the speed band that is chaotic" + (f" ({band[0]:g}-{band[1]:g} rpm)" if band else ""))
    a2.plot(v, frac["first_chaotic_rpm"].values, "v-", label="first chaotic speed")
    a2.plot(v, frac["last_chaotic_rpm"].values, "^-", label="last chaotic speed")
    a2.set(xlabel=param, ylabel="rpm")
    a2.legend(fontsize=8)
    if np.all(v > 0) and v.max() / v.min() > 20:
        a2.set_xscale("log")
    return _save(fig, path)


def mle_curves_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """Maximal Lyapunov exponent over speed, one curve per value of the map's parameter (Figs. 16-17 style)."""
    param = ds.attrs.get("param")
    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    mle = ds["mle"]
    if "direction" in mle.dims:
        mle = mle.isel(direction=0)
    if "rpm" not in ds.dims:
        ax.plot(ds[param].values, mle.values, lw=1)
    elif param is None:
        ax.plot(ds["rpm"].values, mle.values, lw=1)
    else:
        for i, v in enumerate(ds[param].values):
            ax.plot(ds["rpm"].values, mle.isel({param: i}).values, lw=1, label=f"{param} = {v:g}")
        ax.legend(fontsize=8)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set(xlabel="input speed (rpm)" if "rpm" in ds.dims else param, ylabel=f"MLE ({ds['mle'].attrs['units']})",
           title=f"jaxgear: maximal Lyapunov exponent ({ds.attrs['n_points']} points, {ds.attrs['elapsed_s']:.0f} s)")
    return _save(fig, path)


def optimisation_figure(res, path: str | Path, *, grid=None) -> Path:
    """The objective at every evaluation of an `Optimisation` against the (first) tuned parameter.

    `grid` = (values, objectives) of a brute-force scan, drawn underneath for comparison.
    """
    name = res.parameters[0]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    if grid is not None:
        a1.plot(grid[0], grid[1], "-", color="0.6", lw=1, marker=".", label=f"grid ({len(grid[0])} evaluations)")
    x = np.array([h["values"][name] for h in res.history])
    J = np.array([h["objective"] for h in res.history])
    a1.plot(x, J, "o", ms=5, mfc="none", label=f"L-BFGS-B ({res.evaluations} evaluations)")
    a1.plot([res.final["values"][name]], [res.final["objective"]], "*", ms=14, color="C3", label="optimum")
    a1.plot([res.initial["values"][name]], [res.initial["objective"]], "s", ms=7, color="k", label="initial")
    lo, hi = res.bounds[name]
    where = f" over {min(res.rpm):g}-{max(res.rpm):g} rpm ({len(res.rpm)} speeds)" if res.rpm else f" ({res.model})"
    a1.set(xlabel=name, ylabel=res.objective, xlim=(lo, hi), title=f"{res.objective}{where}")
    if hi / lo > 20:
        a1.set_xscale("log")
    a1.legend(fontsize=8)
    a2.plot(np.arange(1, len(J) + 1), np.minimum.accumulate(J), "o-")
    a2.set(xlabel="evaluation", ylabel=f"best {res.objective} so far", title="convergence")
    return _save(fig, path)


def shift_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """A shift on one time axis: speeds, torques, mesh displacements and forces, the phases shaded."""
    t = ds["time"].values
    a = ds.attrs
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True, constrained_layout=True)
    lock = a["lock_time"] if a["synchronised"] else t[-1]
    phases = [(a["schedule_ramp_down_s"], a["schedule_release_s"], "torque ramp-down", "0.85"),
              (a["schedule_release_s"], a["schedule_engage_s"], "neutral", "0.93"),
              (a["schedule_engage_s"], lock, "synchronising", "#f3e3c3"),
              (lock, lock + a["schedule_ramp_up_s"], "ramp-up", "#d8e8f3")]
    for ax in axes:
        for t0, t1, label, colour in phases:
            ax.axvspan(t0, t1, color=colour, lw=0, label=label if ax is axes[0] else None)
    ax = axes[0]
    for name, style in (("motor_speed", "-"), ("sleeve_speed", "--"), ("side_speed", "-"), ("pinion_speed", ":")):
        ax.plot(t, ds[name].values, style, lw=1, label=ds[name].attrs["long_name"])
    ax.set(ylabel="rad/s", title=f"shift {a['gear_from']} -> {a['gear_to']} from {a['rpm']:g} rpm: "
           + (f"synchronised in {1e3 * a['sync_time']:.1f} ms (rigid {1e3 * a['rigid_sync_time']:.1f} ms)"
              if a["synchronised"] else "not synchronised"))
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1]
    ax.plot(t, ds["motor_torque"].values, lw=1, label="motor torque")
    ax.plot(t, 10 * ds["cone_torque"].values, lw=1, label="cone torque x 10")
    ax.plot(t, ds["output_torque"].values, lw=0.8, label="output (half-shaft) torque")
    ax.set(ylabel="N m", title=f"torque dip {a['torque_dip']:.0f} N m, below half for {1e3 * a['torque_hole']:.0f} ms")
    ax.legend(fontsize=7)
    ax = axes[2]
    ax.plot(t, ds["X_stage"].values, lw=0.6, label="X, engaged stage")
    ax.plot(t, ds["X_final"].values, lw=0.6, label="X_m0, final drive")
    for v in (-1, 1):
        ax.axhline(v, color="0.4", lw=0.5, ls="--")
    ax.set(ylabel="x_m / s")
    ax.legend(fontsize=7)
    ax = axes[3]
    ax.plot(t, ds["force_stage"].values / 1e3, lw=0.6, label="engaged stage")
    ax.plot(t, ds["force_final"].values / 1e3, lw=0.6, label="final drive")
    ax.set(ylabel="mesh force (kN)", xlabel="time (s)",
           title=f"peak after the lock {a['peak_lock_force_stage'] / 1e3:.1f} / {a['peak_lock_force_final'] / 1e3:.1f} kN, "
                 f"steady {a['steady_mesh_force_stage'] / 1e3:.1f} / {a['steady_mesh_force_final'] / 1e3:.1f} kN")
    ax.legend(fontsize=7)
    return _save(fig, path)


def accelerations_figure(ds: xr.Dataset, path: str | Path) -> Path:
    """Fig. 6 style: RMS acceleration against speed, one panel per axis, a line per shaft and gear."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharex=True, constrained_layout=True)
    rpm = ds["rpm"].values
    for a, ax in zip(ds["axis"].values, axes):
        for g in ds["gear"].values:
            for shaft, style in (("input", "o-"), ("intermediate", "s-"), ("output", "^-")):
                v = ds["rms_acceleration"].sel(gear=g, shaft=shaft, axis=a).values
                ax.semilogy(rpm, v, style, ms=4, lw=1, color=f"C{int(g) - 1}", alpha=1.0 if shaft == "input" else 0.7,
                            label=f"gear {g}, {shaft}")
        ax.set(xlabel="input speed (rpm)", ylabel="RMS acceleration (m/s^2)", title=f"{a} direction")
        for r in (750, 1500, 1750, 2500):
            ax.axvline(r, color="0.8", lw=0.6, zorder=0)
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle("jaxgear: shaft vibration accelerations (paper Fig. 6 quantity; grey lines: the paper's peak 1750 and dips 750/1500/2500 rpm)",
                 fontsize=9)
    return _save(fig, path)
