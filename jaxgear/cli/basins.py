"""`jaxgear basins` and `jaxgear fractions`: which motion a model lands on from where, and how likely.

`basins` labels a 2-D grid of initial states on a slice through two state coordinates (or observables
and their rates: a mesh deflection and its rate), the others at the static equilibrium or a given
state; `fractions` gives the basin stability of each attractor over random initial states (a box, or
perturbations of the equilibrium or of a given state), at one point or along a parameter. Both find
the attractors first from a discovery sample, then label every state with an early stop per lane
(`jaxgear.studies.basins`). A grid larger than one chunk runs through the map's zarr store
(`jaxgear.io.store`): each chunk of rows is stored as it finishes and `--resume` continues a killed run.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from jaxgear.cli.options import (ConfigOpt, GearOpt, ModelOpt, OutOpt, OverwriteOpt, PlotOpt, SetOpt, StepsOpt,
                                 check_image, load_model, parse_axis)
from jaxgear.cli.results import EXIT_FAILED, FIG, NC, leader, model_file, progress_shown, writing
from jaxgear.errors import ParameterError

__all__ = ["basins_command", "fractions_command", "parse_slice", "parse_box"]

CHUNK_STATES = 16384  # a basin grid's default chunk: whole rows holding about this many initial states

RpmOpt = typer.Option(None, "--rpm", help="Input speed, rev/min (twospeed and described drivetrains).")
StateOpt = typer.Option(None, "--state", help="netCDF of `jaxgear simulate` whose final_state the other coordinates "
                        "keep (default: the static equilibrium).")
DiscoverOpt = typer.Option(32, "--discover", help="Initial states run first through the long transient to find the "
                           "attractors (the first of the grid or sample).")
TransientOpt = typer.Option(None, "--transient-periods", help="Forcing periods of each discovery run before its "
                            "record (default: four times the model's transient, at least 600).")
RecordOpt = typer.Option(None, "--periods", help="Forcing periods each discovery run records, the attractor's "
                         "section set (default: the model's record).")
ToleranceOpt = typer.Option(2e-3, "--tolerance", help="Distance (max norm, the observables' own units: half "
                            "backlashes) that makes two section points one.")
SettleOpt = typer.Option(16, "--settle", help="Consecutive periods near one attractor that label a state.")
MaxPeriodsOpt = typer.Option(3000, "--max-periods", help="Periods after which a state still unsettled is labelled "
                             "-2 (unresolved).")
LanesOpt = typer.Option(256, "--lanes", help="Initial states integrated side by side.")
RadiusOpt = typer.Option(None, "--radius", help="Neighbourhood of an attractor's section points (observable units) "
                         "a state must stay in for --settle periods (default: a quarter of the attractors' smallest "
                         "separation, at most 50 tolerances).")


def parse_slice(text: str) -> list[tuple[str, np.ndarray]]:
    """'NAME_A:A0:A1:NA,NAME_B:B0:B1:NB' -> [(NAME_A, values), (NAME_B, values)]."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2:
        raise ParameterError(f"--slice {text!r} is not NAME_A:A0:A1:NA,NAME_B:B0:B1:NB (two coordinates)")
    out = []
    for part in parts:
        name, _, axis = part.partition(":")
        if not name or axis.count(":") != 2:
            raise ParameterError(f"--slice {part!r} is not NAME:A0:A1:N (a coordinate, its range and points)")
        values = parse_axis(axis, f"--slice {name}")
        if len(values) < 2 or not values[0] < values[-1]:
            raise ParameterError(f"--slice {part!r} is not allowed: need A0 < A1 and N >= 2 points")
        out.append((name, values))
    return out


def parse_box(text: str) -> dict[str, tuple[float, float]]:
    """'NAME:LOW:HIGH,NAME:LOW:HIGH' -> {NAME: (LOW, HIGH)}."""
    box = {}
    for part in (p.strip() for p in text.split(",")):
        name, *bounds = part.split(":")
        try:
            lo, hi = (float(b) for b in bounds)
        except ValueError:
            raise ParameterError(f"--box {part!r} is not NAME:LOW:HIGH") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ParameterError(f"--box {part!r} is not allowed: need finite LOW < HIGH")
        if name in box:
            raise ParameterError(f"--box names {name!r} twice: give each coordinate once")
        box[name] = (lo, hi)
    return box


def _check_run(discover: int, tolerance: float, settle: int, max_periods: int, lanes: int, radius,
               **counts) -> None:
    """The run's numbers, at the door: each refused in one line naming its option and range, before any compile."""
    from jaxgear.params import check_integer

    check_integer("--discover", discover, 1)
    check_integer("--settle", settle, 1)
    check_integer("--max-periods", max_periods, settle)
    check_integer("--lanes", lanes, 1)
    for name, (value, low) in counts.items():
        if value is not None:
            check_integer(f"--{name.replace('_', '-')}", value, low)
    for name, value in (("--tolerance", tolerance), ("--radius", radius)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ParameterError(f"{name} = {value:g} is not allowed: must be a number > 0 (the observables' units: "
                                 "half backlashes for the gear models)")


def _base(m, state: Optional[Path]):
    from jaxgear.studies import basins

    if state is None:
        return basins.base_state(m)
    from jaxgear.io.netcdf import read_netcdf

    ds = read_netcdf(state)
    if "final_state" not in ds:
        raise ParameterError(f"--state {state}: no final_state in it (write one with `jaxgear simulate --out`)")
    names = [str(s) for s in ds["state"].values] if "state" in ds.coords else []
    if names != list(m.state_names):
        raise ParameterError(f"--state {state}: its state ({len(names)} entries) is not the {m.name} model's "
                             f"({len(m.state_names)}: {', '.join(m.state_names[:3])}, ...)")
    return basins.base_state(m, ds["final_state"].values)


def _runs(m, transient, record) -> tuple[int, int]:
    from jaxgear.params import check_integer

    # four times the model's transient: near a fold the slowest mode decays slowly, and a discovery run not yet on
    # its attractor would found a twin of it (the 1st gear at 13150 rpm: three "attractors" at twice, two at four)
    n_t = max(600, 4 * int(np.max(m.default_transient()))) if transient is None else check_integer(
        "--transient-periods", transient, 1)
    n_r = int(m.default_record()) if record is None else check_integer("--periods", record, 4)
    return n_t, n_r


def _model(model, config, set_, gear, rpm):
    m = load_model(model, config, set_, gear=gear, rpm=rpm)
    if m.speed_axis is not None and rpm is None:
        raise ParameterError(f"--rpm is required for the {m.name} model (input speed, rev/min)")
    return m


def _report(ds, out: Path) -> None:
    for a in range(ds.sizes["attractor"]):
        period = int(ds["period"].values[a])
        typer.echo(f"  attractor {a}: S = {float(ds['fraction'].values[a]):.4f} +- "
                   f"{float(ds['fraction_error'].values[a]):.4f}  period {period if period else 'none (aperiodic)'}  "
                   f"mean section " + " ".join(f"{n} {v:.4g}" for n, v in zip(
                       ds["section"].values, ds["feature"].values[a][: ds.sizes["section"]])))
    typer.echo(f"  failed {ds.attrs['failed_fraction']:.4f}, unresolved {ds.attrs['unresolved_fraction']:.4f}; "
               f"{ds.attrs['mean_periods']:.1f} periods per state (early stop); wrote {out}")


def _failed(ds) -> None:
    n = ds.attrs["states"]
    bad = round(ds.attrs["failed_fraction"] * n)
    if bad:
        typer.echo(f"warning: {bad} of {n} initial states diverged or failed (label -1, counted in failed_fraction)",
                   err=True)
        raise typer.Exit(EXIT_FAILED)


def basins_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[float] = RpmOpt,
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    slice_: str = typer.Option(..., "--slice", help="Two coordinates and their grids: NAME_A:A0:A1:NA,NAME_B:B0:B1:NB "
                               "(state entries, e.g. x,x_dot, or observables and their rates, e.g. Xm1,Xm1_rate)."),
    state: Optional[Path] = StateOpt,
    discover: int = DiscoverOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = RecordOpt,
    tolerance: float = ToleranceOpt,
    settle: int = SettleOpt,
    max_periods: int = MaxPeriodsOpt,
    lanes: int = LanesOpt,
    radius: Optional[float] = RadiusOpt,
    steps: Optional[int] = StepsOpt,
    chunk: Optional[int] = typer.Option(None, "--chunk", help="Rows of the slice's second axis per stored chunk "
                                        "(default: about 16384 states)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted grid from its stored chunks "
                                "(<out>.zarr)."),
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    overwrite: bool = OverwriteOpt,
):
    """Basins of attraction on a 2-D slice of initial states: label over the two axes, and the attractor table.

    Labels: the attractor a state settles on (0, 1, ...), -1 diverged or failed, -2 unresolved within
    --max-periods. Exit 3 if any state diverged (the result is written)."""
    from jaxgear.io.netcdf import write_netcdf
    from jaxgear.io.store import run_chunked
    from jaxgear.studies import basins

    m = _model(model, config, set_, gear, rpm)
    check_image(plot)
    _check_run(discover, tolerance, settle, max_periods, lanes, radius, chunk=(chunk, 1))
    axes = parse_slice(slice_)
    y = _base(m, state)
    (name_a, va), (name_b, vb) = axes
    states = basins.slice_states(m, axes, y)  # every name checked here, before any compile
    n_t, n_r = _runs(m, transient_periods, periods)
    inputs = [config, model_file(model), state]
    with writing({"--out": out, "--plot": plot}, inputs, overwrite=overwrite, kinds={"--out": NC, "--plot": FIG}):
        t0 = time.perf_counter()
        att = basins.find_attractors(m, states[np.linspace(0, len(states) - 1, min(discover, len(states))).astype(int)],
                                     transient=n_t, record=n_r, steps=steps, tolerance=tolerance)
        typer.echo(f"{m.label()}: {len(att)} attractor(s) from {min(discover, len(states))} states "
                   f"({n_t} + {n_r} periods each)", err=True)
        digest = hashlib.sha256(np.ascontiguousarray(np.concatenate([np.ravel(p) for p in att.points]))).hexdigest()
        settings = dict(model=m.name, options=m.options(), params=m.params.to_dict(), slice=slice_,
                        state=np.asarray(y).tolist(), tolerance=tolerance, settle=settle, max_periods=max_periods,
                        steps=steps, radius=radius, attractors=digest[:16], command="basins")
        width = len(va)

        def run(rows):
            import xarray as xr

            part = basins.slice_states(m, [(name_a, va), (name_b, np.asarray(rows))], y)
            res = basins.basin_labels(m, part, att, settle=settle, max_periods=max_periods, lanes=lanes, steps=steps,
                                      discover=0, radius=radius)
            shape = (len(rows), width)
            return xr.Dataset({"label": ((name_b, name_a), np.asarray(res.labels).reshape(shape)),
                               "periods": ((name_b, name_a), np.asarray(res.periods).reshape(shape))},
                              coords={name_b: np.asarray(rows), name_a: va})

        rows = max(1, CHUNK_STATES // width) if chunk is None else chunk
        grid = run_chunked(run, name_b, vb, width, rows, out, json.loads(json.dumps(settings, default=str)),
                           resume=resume, progress=progress_shown())
        if grid is None:  # a distributed run's other processes: process 0 writes
            return
        labels = grid["label"].values.ravel()
        used = grid["periods"].values.ravel()
        res = basins.BasinLabels(labels=labels, periods=used, attractors=att,
                                 radius=basins.neighbourhood(att) if radius is None else radius)
        left = np.flatnonzero(labels == basins.UNRESOLVED)
        if left.size and discover:  # an attractor of a small basin the discovery sample missed: find it, label again
            again = basins.basin_labels(m, states[left], att, settle=settle, max_periods=max_periods, lanes=lanes,
                                        steps=steps, discover=discover, radius=res.radius)
            if len(again.attractors) > len(att):
                labels, used = labels.copy(), used.copy()
                labels[left] = np.asarray(again.labels)
                used[left] += np.asarray(again.periods)
                res = basins.BasinLabels(labels=labels, periods=used, attractors=again.attractors, radius=again.radius)
        ds = basins.basins_dataset(m, res, axes, y, settle=settle, max_periods=max_periods,
                                   seconds=time.perf_counter() - t0)
        if leader():
            write_netcdf(ds, out)
            typer.echo(f"{m.label()}: basins of {len(labels)} initial states ({len(vb)} x {len(va)}), "
                       f"{len(res.attractors)} attractor(s), {ds.attrs['elapsed_s']:.1f} s")
            _report(ds, out)
            if plot is not None:
                from jaxgear.studies.basin_figures import basins_figure

                basins_figure(ds, plot)
                typer.echo(f"wrote {plot}")
    _failed(ds)


def fractions_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[float] = RpmOpt,
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    param: Optional[str] = typer.Option(None, "--param", help="Along a parameter (or rpm): the attractors and their "
                                        "fractions at each value, one id per attractor throughout."),
    values: Optional[str] = typer.Option(None, "--values", help="Its values: A:B:N[:log]."),
    samples: int = typer.Option(256, "--samples", help="Random initial states."),
    box: Optional[str] = typer.Option(None, "--box", help="Draw them uniformly from NAME:LOW:HIGH,... (coordinates as "
                                      "in basins --slice; the rest at the equilibrium or --state)."),
    size: float = typer.Option(1.0, "--size", help="Without --box: perturbations of the equilibrium (or --state) "
                               "this many times the model's (transmission: meshes within +-2 half backlashes)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random initial states."),
    state: Optional[Path] = StateOpt,
    discover: int = DiscoverOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = RecordOpt,
    tolerance: float = ToleranceOpt,
    settle: int = SettleOpt,
    max_periods: int = MaxPeriodsOpt,
    lanes: int = LanesOpt,
    radius: Optional[float] = RadiusOpt,
    steps: Optional[int] = StepsOpt,
    match: float = typer.Option(0.1, "--match", help="Along --param: feature distance (observable units) within "
                                "which an attractor keeps the previous value's id."),
    branch: Optional[Path] = typer.Option(None, "--branch", help="netCDF of `jaxgear continuation` along the same "
                                          "parameter: its bifurcations marked in the figure."),
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    overwrite: bool = OverwriteOpt,
):
    """Basin stability: each attractor's share of random initial states, with its standard error sqrt(S (1-S)/N).

    Along --param: fraction and fraction_error over (NAME, attractor), the births, deaths and merges in
    the `events` attribute. Exit 3 if any state diverged (the result is written)."""
    from jaxgear.io.netcdf import read_netcdf, write_netcdf
    from jaxgear.studies import basins

    if (param is None) != (values is None):
        raise ParameterError("--param and --values go together: give both or neither")
    m = load_model(model, config, set_, gear=gear, rpm=rpm)
    if m.speed_axis is not None and rpm is None and param != m.speed_axis:
        raise ParameterError(f"--rpm is required for the {m.name} model (input speed, rev/min), or --param "
                             f"{m.speed_axis}")
    check_image(plot)
    _check_run(discover, tolerance, settle, max_periods, lanes, radius, samples=(samples, 1), seed=(seed, 0))
    if param is not None:
        from jaxgear.models.base import check_distinct

        axis_values = check_distinct(param, m.check_values(m.check_axis(param), parse_axis(values, "--values")))
    # the initial states: about the model at the first value of the axis (its equilibrium, if no --state)
    y = _base(m if param is None else m.with_values({param: float(axis_values[0])}), state)
    if box is not None:
        states = basins.box_states(m, parse_box(box), samples, seed, y)
        how = f"uniform in the box {box}, seed {seed}"
    else:
        states = basins.perturbed_states(m, samples, seed, size=size, state=y)
        how = f"perturbations of {'the state of ' + str(state) if state else 'the static equilibrium'} (size {size:g}), seed {seed}"
    n_t, n_r = _runs(m, transient_periods, periods)
    trace = read_netcdf(branch) if branch is not None else None
    inputs = [config, model_file(model), state, branch]
    with writing({"--out": out, "--plot": plot}, inputs, overwrite=overwrite, kinds={"--out": NC, "--plot": FIG}):
        t0 = time.perf_counter()
        run = dict(settle=settle, max_periods=max_periods, lanes=lanes, steps=steps, discover=discover, radius=radius)
        if param is None:
            att = basins.find_attractors(m, states[:discover], transient=n_t, record=n_r, steps=steps,
                                         tolerance=tolerance)
            res = basins.basin_labels(m, states, att, **run)
            ds = basins.fractions_dataset(m, res, settle=settle, max_periods=max_periods, how=how,
                                          seconds=time.perf_counter() - t0)
        else:
            ds = basins.fractions_along(m, param, axis_values, states, sample=discover, transient=n_t, record=n_r,
                                        tolerance=tolerance, match=match, progress=progress_shown(), **run)
            ds.attrs.update(initial_states=how, elapsed_s=time.perf_counter() - t0, settle_periods=settle,
                            max_periods=max_periods, failed_fraction=float(ds["failed_fraction"].max()))
        if leader():
            write_netcdf(ds, out)
            if param is None:
                typer.echo(f"{m.label()}: {len(states)} initial states ({how}), {ds.sizes['attractor']} attractor(s), "
                           f"{ds.attrs['elapsed_s']:.1f} s")
                _report(ds, out)
            else:
                typer.echo(f"{m.name}: {ds.sizes['attractor']} attractor id(s) along {param} at {len(axis_values)} "
                           f"values, {len(states)} states each, {ds.attrs['elapsed_s']:.1f} s; "
                           f"{ds.attrs['events'] or 'no births or deaths'}")
                for v, row, err, fail in zip(ds[param].values, ds["fraction"].values, ds["fraction_error"].values,
                                             ds["failed_fraction"].values):
                    typer.echo(f"  {param} {v:10.5g}: " + "  ".join(f"{s:.3f}+-{e:.3f}" for s, e in zip(row, err))
                               + (f"  failed {fail:.3f}" if fail else ""))
                typer.echo(f"wrote {out}")
            if plot is not None:
                from jaxgear.studies.basin_figures import fractions_figure

                fractions_figure(ds, plot, branch=trace)
                typer.echo(f"wrote {plot}")
    if param is None:
        _failed(ds)
    elif ds.attrs["failed_fraction"]:
        typer.echo(f"warning: initial states diverged or failed at {int((ds['failed_fraction'] > 0).sum())} of "
                   f"{ds.sizes[param]} values (failed_fraction)", err=True)
        raise typer.Exit(EXIT_FAILED)
