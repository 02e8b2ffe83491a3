"""Figures in the style of the paper's Figs. 8, 10, 12, 14: time history, phase portrait with Poincare points, FFT."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from jaxgear.io import mesh_names  # noqa: E402


def simulation_figure(ds: xr.Dataset, path: str | Path, *, shaft_periods: int = 2, max_order: float = 4.0) -> Path:
    """Two rows (active mesh, final-drive mesh) x three panels, saved to `path` (PNG, PDF, ...)."""
    gear = int(ds.attrs["gear"])
    names = mesh_names(gear)
    z_g = int(ds.attrs[f"param_gear_teeth_{gear}"])
    n_show = min(ds.sizes["time"], shaft_periods * z_g * int(ds.attrs["samples_per_period"]))
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    t = ds["time"].values[-n_show:]
    for row, name in enumerate(names):
        X, Xd = ds[name].values, ds[name + "_dot"].values
        ax = axes[row, 0]
        ax.plot(1e3 * t, X[-n_show:], lw=0.8)
        for level in (-1, 1):
            ax.axhline(level, color="0.6", lw=0.6, ls="--")
        ax.set(xlabel="t (ms)", ylabel=name, title=f"{name}: time history (last {shaft_periods} shaft periods)")
        ax = axes[row, 1]
        ax.plot(X, Xd, lw=0.3, color="C0", alpha=0.7)
        ax.plot(ds["poincare_" + name].values, ds["poincare_" + name + "_dot"].values, ".", ms=3, color="C3",
                label="Poincare (t = k T_h)")
        for level in (-1, 1):
            ax.axvline(level, color="0.6", lw=0.6, ls="--")
        ax.set(xlabel=name, ylabel=name + "_dot", title="phase portrait")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[row, 2]
        order = ds["order"].values
        keep = order <= max_order
        ax.plot(order[keep], ds["spectrum_" + name].values[keep], lw=0.8)
        ax.set(xlabel="f / f_h", ylabel="amplitude", title=f"FFT of {name}")
    status = ds.attrs.get("status", "ok")
    fig.suptitle(
        f"jaxgear: gear {gear} at {ds.attrs['rpm']:.0f} rpm (f_h = {ds.attrs['mesh_frequency_hz']:.1f} Hz)"
        f"   PPV {names[0]} = {float(ds['ppv_' + names[0]]):.3f}, RMS = {float(ds['rms_' + names[0]]):.3f}"
        + ("" if status == "ok" else f"   [{status.upper()}]")
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
