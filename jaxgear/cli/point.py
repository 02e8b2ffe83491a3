"""`jaxgear params` and `jaxgear simulate`: a model's parameters, and one operating point in detail."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from jaxgear.cli.options import (ConfigOpt, GearOpt, ModelOpt, OutOpt, OverwriteOpt, PeriodsOpt, PlotOpt, SetOpt,
                                 StepsOpt, TransientOpt, check_image, load_model, load_params)
from jaxgear.cli.results import EXIT_FAILED, FIG, NC, draw, model_file, working, writing, physical_text
from jaxgear.io.files import check_outputs, lock, write_atomic
from jaxgear.errors import ParameterError


def params(config: Optional[Path] = ConfigOpt, set_: list[str] = SetOpt, toml: Optional[Path] = typer.Option(
        None, "--toml", help="Also write the parameters to this TOML file."), model: str = ModelOpt,
        overwrite: bool = OverwriteOpt):
    """Print every parameter with its value, unit and meaning."""
    from jaxgear.params import field_info

    check_outputs({"--toml": toml}, [config, model_file(model)], overwrite=overwrite, kinds={"--toml": "toml"})
    p = load_params(model, config, set_)
    values = p.to_dict()
    infos = field_info(type(p))
    width = max(map(len, values))
    for name, value in values.items():
        info = infos[name]
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        doc = info["doc"] + (f" (= {math.degrees(value):.4g} deg)" if info["unit"] == "rad" and value else "")
        typer.echo(f"{name:<{width}}  {shown:>12}  {info['unit']:<10}  {doc}")
    if toml is not None:
        with lock([toml]):
            write_atomic(toml, lambda tmp: tmp.write_text(p.toml()))
        typer.echo(f"wrote {toml}", err=True)


def simulate(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[float] = typer.Option(None, "--rpm", help="Input (pinion) speed, rev/min (twospeed)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = PeriodsOpt,
    steps: Optional[int] = StepsOpt,
    samples: int = typer.Option(32, "--samples-per-period", help="Time-series samples per period."),
    solver: str = typer.Option("rk4", "--solver", help="rk4 (default), tsit5, dopri5, dopri8."),
    adaptive: bool = typer.Option(False, "--adaptive", help="Adaptive (PID) steps with --rtol/--atol."),
    rtol: float = typer.Option(1e-8, "--rtol"),
    atol: float = typer.Option(1e-12, "--atol"),
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    objective: list[str] = typer.Option([], "--objective", help="Also print this objective to 15 digits (repeatable; see jaxgear sensitivity)."),
    overwrite: bool = OverwriteOpt,
):
    """Simulate one operating point from the model's initial state; write netCDF and a figure."""
    from jaxgear.io import simulation_dataset, write_netcdf
    from jaxgear.studies.simulation import simulate as run

    m = load_model(model, config, set_, gear=gear, rpm=rpm)
    if m.speed_axis is not None and rpm is None:
        raise ParameterError(f"--rpm is required for the {m.name} model (input speed, rev/min)")
    check_image(plot)
    for name in objective:
        m.check_objective(name)
    with writing({"--out": out, "--plot": plot}, [config, model_file(model)], overwrite=overwrite,
                  kinds={"--out": NC, "--plot": FIG}):
        with working(f"simulate {m.label()}"):
            sim = run(m, transient=transient_periods, periods=periods, steps=steps, samples_per_period=samples,
                      solver=solver, adaptive=adaptive, rtol=rtol, atol=atol)
        n_transient = int(m.default_transient()) if transient_periods is None else transient_periods
        ds = simulation_dataset(sim, solver=solver, adaptive=adaptive, rtol=rtol, atol=atol,
                                transient_periods=n_transient)
        write_netcdf(ds, out)
        draw("simulation_figure", ds, plot)
    freq = f", f_h = {ds.attrs['mesh_frequency_hz']:.2f} Hz" if "mesh_frequency_hz" in ds.attrs else ""
    typer.echo(f"{m.label()}{freq}, {sim.steps_per_period} steps/period, status {ds.attrs['status']}")
    for name in m.observables:
        text, scale, unit = m.observable_meaning(name)
        typer.echo(f"  {name}: PPV {physical_text(float(ds['ppv_' + name]), scale, unit, '.10g')}  "
                   f"RMS {physical_text(float(ds['rms_' + name]), scale, unit, '.10g')}  "
                   f"min {float(ds[name].min()):.4f}  max {float(ds[name].max()):.4f}  [{name} = {text}]")
    if m.extra_outputs:
        units = dict(zip(m.outputs, m.output_units))
        typer.echo("  RMS of " + "; ".join(f"{e} {float(ds['rms_' + e]):.6g} {units[e]}".rstrip()
                                           for e in m.extra_outputs))
    for name in objective:
        text, scale, unit = m.objective_meaning(name)
        typer.echo(f"  {name} = {physical_text(sim.objective(name), scale, unit, '.15g')}  [{text}]")
    typer.echo(f"wrote {out}")
    if not sim.ok:
        typer.echo(f"error: the simulation {ds.attrs['status'].replace('_', ' ')} (results kept in {out} with "
                   f"status={ds.attrs['status']}); try more --steps or --adaptive", err=True)
        raise typer.Exit(EXIT_FAILED)
