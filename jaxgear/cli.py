"""The `jaxgear` command line.

User mistakes (bad parameters, unreadable configs, bad options) end with one
line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Optional

import typer
from typer.exceptions import Abort, TyperException

from jaxgear.params import ParameterError, Params

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="jaxgear: differentiable, vectorised simulation of the two-speed EV transmission.",
    no_args_is_help=True,
)

EXIT_USAGE, EXIT_FAILED = 2, 3


@app.callback()
def setup(
    devices: Optional[int] = typer.Option(None, "--devices", help="XLA devices this host is split into (default: one per core; a GPU is used when present)."),
    distributed: bool = typer.Option(False, "--distributed", help="Join a multi-process run (jax.distributed): from the cluster's environment, or from the three options below."),
    coordinator: Optional[str] = typer.Option(None, "--coordinator", help="Distributed: host:port of process 0."),
    num_processes: Optional[int] = typer.Option(None, "--num-processes", help="Distributed: how many processes."),
    process_id: Optional[int] = typer.Option(None, "--process-id", help="Distributed: this process's index, 0 .. N-1."),
):
    """Placement of the work, before any command computes (see docs/performance.md)."""
    from jaxgear import devices as placement

    if devices is not None:
        placement.configure(devices)
    if distributed or coordinator is not None or num_processes is not None or process_id is not None:
        placement.initialize(coordinator, num_processes, process_id)
        if not placement.is_leader():  # process 0 reports and writes the files; the others compute
            sys.stdout = open(os.devnull, "w")


def load_params(config: Optional[Path], sets: list[str]) -> Params:
    """Parameters from an optional TOML file, then `--set name=value` overrides."""
    base = Params.from_toml(config) if config is not None else Params()
    return _apply_sets(base, sets)


ConfigOpt = typer.Option(None, "--config", help="TOML file of parameters (name = value).")
SetOpt = typer.Option([], "--set", help="Override a parameter: --set bearing_stiffness=1e8 (repeatable).")


@app.command()
def params(config: Optional[Path] = ConfigOpt, set_: list[str] = SetOpt, toml: Optional[Path] = typer.Option(
        None, "--toml", help="Also write the parameters to this TOML file."),
        model: str = typer.Option("twospeed", "--model", help="twospeed (default) or gear_pair.")):
    """Print every parameter with its value, unit and meaning."""
    from jaxgear.models import get_model
    from jaxgear.params import field_info

    cls = get_model(model).params_cls
    p = _apply_sets(cls.from_toml(config) if config is not None else cls(), set_)
    values = p.to_dict()
    infos = field_info(cls)
    width = max(map(len, values))
    for name, value in values.items():
        info = infos[name]
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        doc = info["doc"] + (f" (= {math.degrees(value):.4g} deg)" if info["unit"] == "rad" and value else "")
        typer.echo(f"{name:<{width}}  {shown:>12}  {info['unit']:<10}  {doc}")
    if toml is not None:
        p.to_toml(toml)
        typer.echo(f"wrote {toml}", err=True)


@app.command()
def simulate(
    model: str = typer.Option("twospeed", "--model", help="twospeed (default) or gear_pair."),
    gear: int = typer.Option(2, "--gear", help="Engaged gear: 1 or 2."),
    rpm: Optional[float] = typer.Option(None, "--rpm", help="Input (pinion) speed, rev/min (twospeed)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = typer.Option(None, "--transient-periods", help="Mesh periods discarded (default max(0.1 s, 300 T_h))."),
    periods: Optional[int] = typer.Option(None, "--periods", help="Mesh periods recorded (default max(300, 4 z_g), whole shaft periods)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per mesh period (default: h <= 2 us in gear 1, 1 us in gear 2)."),
    samples: int = typer.Option(32, "--samples-per-period", help="Time-series samples per mesh period."),
    solver: str = typer.Option("rk4", "--solver", help="rk4 (default), tsit5, dopri5, dopri8."),
    adaptive: bool = typer.Option(False, "--adaptive", help="Adaptive (PID) steps with --rtol/--atol."),
    rtol: float = typer.Option(1e-8, "--rtol"),
    atol: float = typer.Option(1e-12, "--atol"),
    out: Path = typer.Option(..., "--out", help="netCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write (PNG/PDF/SVG)."),
    objective: list[str] = typer.Option([], "--objective", help="Also print this objective to 15 digits (repeatable; see jaxgear sensitivity)."),
):
    """Simulate one operating point from the static equilibrium; write netCDF and a figure."""
    from jaxgear import io
    from jaxgear.models import get_model
    from jaxgear.simulate import simulate as run, transient_periods as default_transient

    if get_model(model).name == "gear_pair":
        return _simulate_pair(config, set_, transient_periods, periods, steps, samples, out, plot, objective)
    if rpm is None:
        raise ParameterError("--rpm is required for the twospeed model (input speed, rev/min)")
    p = load_params(config, set_)
    _check_image(plot)
    from jaxgear.objectives import check_objective

    for name in objective:
        check_objective(name, gear)
    sim = run(p, gear=gear, rpm=rpm, transient=transient_periods, periods=periods, steps=steps,
              samples_per_period=samples, solver=solver, adaptive=adaptive, rtol=rtol, atol=atol)
    n_transient = default_transient(p, gear, rpm) if transient_periods is None else transient_periods
    ds = io.simulation_dataset(sim, p, solver=solver, adaptive=adaptive, rtol=rtol, atol=atol,
                               transient_periods=n_transient)
    io.write_netcdf(ds, out)
    names = io.mesh_names(gear)
    typer.echo(f"gear {gear}, {rpm:g} rpm, f_h = {ds.attrs['mesh_frequency_hz']:.2f} Hz, "
               f"{sim.steps_per_period} steps/period, status {ds.attrs['status']}")
    for name in names:
        typer.echo(f"  {name}: PPV {float(ds['ppv_' + name]):.10g}  RMS {float(ds['rms_' + name]):.10g}  "
                   f"min {float(ds[name].min()):.4f}  max {float(ds[name].max()):.4f}")
    typer.echo("  RMS acceleration (m/s^2), x y z: " + "; ".join(
        f"{b} " + " ".join(f"{float(ds[f'rms_acc_{a}_{b}']):.6g}" for a in "xyz") for b in ("p", "g", "p0", "g0")))
    for name in objective:
        from jaxgear.objectives import from_simulation

        typer.echo(f"  {name} = {from_simulation(sim, name):.15g}")
    typer.echo(f"wrote {out}")
    _plot("simulation_figure", ds, plot)
    if not sim.ok:
        typer.echo(f"error: the simulation {ds.attrs['status'].replace('_', ' ')} (results kept in {out} with "
                   f"status={ds.attrs['status']}); try more --steps or --adaptive", err=True)
        raise typer.Exit(EXIT_FAILED)


def _simulate_pair(config, sets, transient, periods, steps, samples, out, plot, objective):
    from jaxgear import io
    from jaxgear.models.gear_pair import GearPairParams
    from jaxgear.pair import PAIR_OBJECTIVES, simulate_pair

    _check_image(plot)
    for name in objective:
        if name not in PAIR_OBJECTIVES:
            raise ParameterError(f"objective {name!r} is not available for gear_pair: choose one of "
                                 f"{', '.join(PAIR_OBJECTIVES)}")
    base = GearPairParams.from_toml(config) if config is not None else GearPairParams()
    p = _apply_sets(base, sets)
    ds = simulate_pair(p, transient=transient, periods=periods, steps=steps, samples_per_period=samples)
    io.write_netcdf(ds, out)
    typer.echo(f"gear_pair at Omega = {p.frequency:g}: PPV {float(ds['ppv_X']):.10g}  RMS {float(ds['rms_X']):.10g}  "
               f"min {float(ds['X'].min()):.4f}  max {float(ds['X'].max()):.4f}  (non-impact amplitude "
               f"{ds.attrs['non_impact_amplitude']:.6g}), status {ds.attrs['status']}")
    for name in objective:
        typer.echo(f"  {name} = {float(ds[name]):.15g}")
    typer.echo(f"wrote {out}")
    _plot("pair_simulation_figure", ds, plot)
    if ds.attrs["status"] != "ok":
        typer.echo(f"error: the simulation diverged (results kept in {out}); try more --steps", err=True)
        raise typer.Exit(EXIT_FAILED)


def parse_axis(text: str, name: str):
    """'A:B:N' -> N values from A to B inclusive; 'A:B:N:log' -> log-spaced; 'R' -> [R]."""
    import numpy as np

    parts = text.split(":")
    log = len(parts) == 4 and parts[3] == "log"
    try:
        if len(parts) == 1:
            return np.array([float(parts[0])])
        if len(parts) == 3 or log:
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            a = b = n = None
    except ValueError:
        a = b = n = None
    if n is not None and n >= 1:
        if not log:
            return np.linspace(a, b, n)
        if a > 0 and b > 0:
            return np.geomspace(a, b, n)
        raise ParameterError(f"{name} {text!r}: a log-spaced axis needs positive end points")
    raise ParameterError(f"{name} {text!r} is not a value or a range A:B:N[:log] (N points from A to B inclusive)")


@app.command()
def bifurcation(
    model: str = typer.Option("twospeed", "--model", help="twospeed (default) or gear_pair."),
    gear: int = typer.Option(2, "--gear", help="Engaged gear: 1 or 2 (twospeed)."),
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds: A:B:N (N points, inclusive) or one value R."),
    sweep: str = typer.Option("independent", "--sweep", help="independent | forward | backward | both | ensemble."),
    param: Optional[str] = typer.Option(None, "--param", help="A second axis: any numeric parameter."),
    values: Optional[str] = typer.Option(None, "--values", help="Its values: A:B:N[:log] or one value."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = typer.Option(None, "--transient-periods", help="Periods discarded per point (default MODEL.md Sec. 5)."),
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods recorded per point."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per period (default: h <= 2 us gear 1, 1 us gear 2)."),
    chunks: Optional[int] = typer.Option(None, "--chunks", help="Continuation: pieces of the axis run side by side (default ceil(N/128))."),
    overlap: int = typer.Option(8, "--overlap", help="Continuation: points each chunk starts early (discarded)."),
    members: int = typer.Option(8, "--members", help="Ensemble: perturbed runs per point."),
    out: Path = typer.Option(..., "--out", help="netCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write."),
    strict: bool = typer.Option(False, "--strict", help="Exit non-zero if any point failed."),
    lyapunov: bool = typer.Option(False, "--lyapunov", help="Also propagate the maximal Lyapunov exponent."),
):
    """Bifurcation diagram, PPV and RMS over speeds and/or a parameter, in one compiled sweep."""
    from jaxgear import io
    from jaxgear.models import get_model
    from jaxgear.sweep import bifurcation as run

    spec = get_model(model)
    _check_image(plot)
    base = spec.params_cls.from_toml(config) if config is not None else spec.params_cls()
    p = _apply_sets(base, set_)
    rpm_values = parse_axis(rpm, "--rpm") if rpm is not None else None
    axis_values = parse_axis(values, "--values") if values is not None else None
    ds = run(p, model=model, gear=gear, rpm=rpm_values, param=param, values=axis_values, sweep=sweep,
             transient=transient_periods, periods=periods, steps=steps, chunks=chunks, overlap=overlap,
             members=members, lyapunov=lyapunov)
    io.write_netcdf(ds, out)
    typer.echo(f"{ds.attrs['n_points']} points ({sweep}) in {ds.attrs['elapsed_s']:.1f} s; "
               f"{ds.attrs['n_failed']} failed; wrote {out}")
    _plot("bifurcation_figure", ds, plot)
    if ds.attrs["n_failed"]:
        typer.echo(f"warning: {ds.attrs['n_failed']} of {ds.attrs['n_points']} points diverged (status=diverged, "
                   "values masked); try more --steps", err=True)
        if strict:
            raise typer.Exit(EXIT_FAILED)


# Options shared by the exponent commands.
ModelOpt = typer.Option("twospeed", "--model", help="twospeed (default) or gear_pair.")
GearOpt = typer.Option(2, "--gear", help="Engaged gear: 1 or 2 (twospeed).")
TransientOpt = typer.Option(None, "--transient-periods", help="Periods discarded per point.")
ExponentPeriodsOpt = typer.Option(None, "--periods", help="Periods the exponent is averaged over.")
StepsOpt = typer.Option(None, "--steps", help="Steps per period.")
OutOpt = typer.Option(..., "--out", help="netCDF file to write.")
StrictOpt = typer.Option(False, "--strict", help="Exit non-zero if any point failed.")


@app.command("lyapunov")
def lyapunov_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds: A:B:N or R."),
    param: Optional[str] = typer.Option(None, "--param", help="A second axis: any numeric parameter."),
    values: Optional[str] = typer.Option(None, "--values", help="Its values: A:B:N[:log] or one value."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = ExponentPeriodsOpt,
    steps: Optional[int] = StepsOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure to write."),
    strict: bool = StrictOpt,
):
    """Maximal Lyapunov exponent over speeds (every point from equilibrium): mle (1/s) and mle_per_period."""
    bifurcation(model=model, gear=gear, rpm=rpm, sweep="independent", param=param, values=values, config=config,
                set_=set_, transient_periods=transient_periods, periods=periods, steps=steps, chunks=None, overlap=8,
                members=1, out=out, plot=plot, strict=strict, lyapunov=True)


@app.command("map")
def chaos_map(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: str = typer.Option(..., "--rpm", help="Speeds: A:B:N."),
    param: str = typer.Option(..., "--param", help="The second axis: any numeric parameter."),
    values: str = typer.Option(..., "--values", help="Its values: A:B:N[:log]."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = ExponentPeriodsOpt,
    steps: Optional[int] = StepsOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Colour map of the exponent, chaotic region outlined."),
    strict: bool = StrictOpt,
    chunk: Optional[int] = typer.Option(None, "--chunk", help="Values of the parameter per stored chunk (default: rows of about 4096 points)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted map from its stored chunks (<out>.parts/)."),
):
    """Map of the maximal Lyapunov exponent over (parameter x speed): mle over (NAME, rpm).

    The map runs in chunks of whole rows of the parameter axis (about 4096 points each unless
    --chunk says), each stored as it finishes, with a progress bar; --resume continues a killed run.
    """
    _check_image(plot)
    ds = _chunked_map(model, gear, rpm, param, values, config, set_, transient_periods, periods, steps, out,
                      chunk, resume)
    if ds is None:  # a distributed run's other processes: process 0 holds and writes the map
        return
    _plot("chaos_map_figure", ds, plot)
    if strict and ds.attrs["n_failed"]:
        raise typer.Exit(EXIT_FAILED)


def _speeds(rpm: str):
    return parse_axis(rpm, "--rpm")


@app.command("sensitivity")
def sensitivity_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds averaged over: R or A:B:N (twospeed)."),
    objective: Optional[str] = typer.Option(None, "--objective", help="ppv_/rms_/rms_ac_ of Xm<gear>, Xm0; rms_acc[_axis[_body]] (default rms_Xm<gear>); gear_pair: ppv_X, rms_X (default), rms_ac_X."),
    only: Optional[str] = typer.Option(None, "--params", help="Comma-separated parameters (default: every continuous one)."),
    method: str = typer.Option("tangent", "--method", help="tangent (exact derivative) or ensemble (smoothed slope, for chaos)."),
    mode: str = typer.Option("auto", "--mode", help="auto | reverse | forward (tangent method)."),
    members: int = typer.Option(8, "--members", help="Ensemble: perturbed starts per design."),
    step: float = typer.Option(0.05, "--step", help="Ensemble: relative step in log space."),
    no_check: bool = typer.Option(False, "--no-check", help="Skip the Lyapunov check for chaos."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods recorded per speed."),
    steps: Optional[int] = StepsOpt,
    out: Optional[Path] = typer.Option(None, "--out", help="JSON file to write."),
    top: Optional[int] = typer.Option(None, "--top", help="Print only the N most sensitive parameters."),
):
    """Gradient of a vibration objective with respect to every parameter, as a sorted table and JSON."""
    from jaxgear.models import get_model
    from jaxgear.sensitivity import sensitivity

    spec = get_model(model)
    base = spec.params_cls.from_toml(config) if config is not None else spec.params_cls()
    p = _apply_sets(base, set_)
    names = [n.strip() for n in only.split(",") if n.strip()] if only else None
    objective = objective or ("rms_X" if model == "gear_pair" else f"rms_Xm{gear}")
    res = sensitivity(p, gear=gear, rpm=_speeds(rpm) if rpm is not None else None, objective=objective,
                      parameters=names, method=method, mode=mode, check=not no_check, members=members, step=step,
                      transient=transient_periods, periods=periods, steps=steps, model=model)
    where = (f"at frequency {p.frequency:g} (gear_pair)" if model == "gear_pair" else
             f"over {', '.join(f'{r:g}' for r in res.rpm)} rpm (gear {gear})")
    typer.echo(f"{objective} {where} = {res.value:.12g}  [{res.method}; regimes: "
               f"{', '.join(sorted(set(res.regimes)))}]")
    typer.echo(res.table(top))
    if out is not None and _leader():
        res.to_json(out)
        typer.echo(f"wrote {out}")
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    if not res.trusted:
        raise typer.Exit(EXIT_FAILED)


@app.command("optimise")
def optimise_command(
    gear: int = GearOpt,
    rpm: str = typer.Option(..., "--rpm", help="Speed band: A:B:N (or R)."),
    param: list[str] = typer.Option(["bearing_stiffness"], "--param", help="Parameter to tune (repeatable)."),
    bounds: list[str] = typer.Option(..., "--bounds", help="LO:HI per --param, in the same order (log space)."),
    objective: Optional[str] = typer.Option(None, "--objective", help="Objective to minimise (see jaxgear sensitivity; default rms_Xm<gear>)."),
    starts: int = typer.Option(1, "--starts", help="Scout J at the current value and N-1 log-spaced designs first; search from the best."),
    max_evaluations: int = typer.Option(30, "--max-evaluations", help="Evaluations in all (scouts included)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods recorded per speed."),
    steps: Optional[int] = StepsOpt,
    out: Path = typer.Option(..., "--out", help="JSON file to write (history, parameters, objective before/after)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the objective along the search."),
):
    """Tune parameters within bounds to minimise a vibration objective over a speed band (L-BFGS-B, log space)."""
    from jaxgear.optimise import optimise, parse_bounds

    _check_image(plot)
    p = load_params(config, set_)
    if len(bounds) != len(param):
        raise ParameterError(f"give one --bounds LO:HI per --param ({len(param)} parameters, {len(bounds)} bounds)")
    box = {n: parse_bounds(b, n) for n, b in zip(param, bounds)}

    def show(h):
        vals = "  ".join(f"{n} {v:.6g}" for n, v in h["values"].items())
        grads = "  ".join(f"dJ/d{n} {g:.4g}" for n, g in (h["gradient"] or {}).items())
        typer.echo(f"  [{h['evaluation']:3d}] {h['phase']:<6}  {vals}  J {h['objective']:.8g}  {grads}")

    objective = objective or f"rms_Xm{gear}"
    res = optimise(p, gear=gear, rpm=_speeds(rpm), objective=objective, parameters=tuple(param), bounds=box,
                   starts=starts, max_evaluations=max_evaluations, progress=show, transient=transient_periods,
                   periods=periods, steps=steps)
    if _leader():
        res.to_json(out)
    before = "  ".join(f"{n} {v:.6g}" for n, v in res.initial["values"].items())
    after = "  ".join(f"{n} {v:.6g}" for n, v in res.final["values"].items())
    typer.echo(f"{objective}: {res.initial['objective']:.8g} ({before}) -> {res.final['objective']:.8g} ({after}); "
               f"{100 * res.reduction:.1f} % lower, {res.evaluations} evaluations, {res.seconds:.0f} s; {res.message}")
    typer.echo(f"wrote {out}")
    _plot("optimisation_figure", res, plot)
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)


@app.command("shift")
def shift_command(
    gear_from: int = typer.Option(1, "--from", help="Gear engaged before the shift: 1 or 2."),
    gear_to: int = typer.Option(2, "--to", help="Gear engaged after: 2 or 1."),
    rpm: float = typer.Option(3000.0, "--rpm", help="Input (motor) speed at the start, rev/min."),
    axial_load: Optional[float] = typer.Option(None, "--axial-load", help="Shift-fork axial load P (N), default 350."),
    schedule: Optional[str] = typer.Option(None, "--schedule", help="ramp_down=S,release=S,engage=S,ramp_up=S,end=S (seconds; any subset)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    out: Path = typer.Option(..., "--out", help="netCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the transient."),
):
    """A gear shift through the synchronizer: speeds, cone and output torques, mesh response."""
    from jaxgear import io
    from jaxgear.shift import shift, shift_dataset
    from jaxgear.synchronizer import parse_schedule

    _check_image(plot)
    sets = list(set_) + ([f"axial_load={axial_load}"] if axial_load is not None else [])
    p = load_params(config, sets)
    plan = parse_schedule(schedule)
    res = shift(p, gear_from=gear_from, gear_to=gear_to, rpm=rpm, schedule=plan if schedule else None)
    ds = shift_dataset(res, p)
    io.write_netcdf(ds, out)
    typer.echo(res.summary())
    typer.echo(f"wrote {out}")
    _plot("shift_figure", ds, plot)
    if not res.synchronised:
        typer.echo(f"error: the sleeve did not synchronise by end = {res.schedule.end:g} s (results kept in {out}); "
                   "give a later end in --schedule or a larger --axial-load", err=True)
        raise typer.Exit(EXIT_FAILED)


@app.command("accelerations")
def accelerations_command(
    gear: list[int] = typer.Option([1, 2], "--gear", help="Gears (repeatable; default both)."),
    rpm: str = typer.Option("500:3000:11", "--rpm", help="Speeds A:B:N (default the paper's 500:250:3000)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    out: Path = typer.Option(..., "--out", help="netCDF file to write."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure in the style of the paper's Fig. 6."),
):
    """RMS vibration accelerations of the input, intermediate and output shafts (x, y, z) over speed: Fig. 6."""
    from jaxgear import io
    from jaxgear.accelerations import shaft_accelerations
    from jaxgear.models import twospeed

    _check_image(plot)
    for g in gear:
        twospeed.check_gear(g)
    p = load_params(config, set_)
    ds = shaft_accelerations(p, gears=gear, rpm=parse_axis(rpm, "--rpm"))
    io.write_netcdf(ds, out)
    for g in ds["gear"].values:
        typer.echo(f"gear {g}: RMS acceleration (m/s^2), y direction: input / intermediate / output")
        for r in ds["rpm"].values:
            v = ds["rms_acceleration"].sel(gear=g, rpm=r, axis="y")
            typer.echo(f"  {r:7.0f} rpm  " + "  ".join(f"{float(v.sel(shaft=s)):9.2f}" for s in ("input", "intermediate", "output")))
    typer.echo(f"wrote {out}")
    _plot("accelerations_figure", ds, plot)


def _leader() -> bool:
    """Process 0 writes the files of a distributed run (every process holds the same results)."""
    from jaxgear import devices

    return devices.is_leader()


def _plot(figure: str, data, plot) -> None:
    """Draw `data` with `jaxgear.plot.<figure>` into `plot`, if a path was given."""
    if plot is not None and _leader():
        from jaxgear import plot as figures

        getattr(figures, figure)(data, plot)
        typer.echo(f"wrote {plot}")


CHUNK_POINTS = 4096  # a map's default chunk: whole parameter rows holding about this many points


def _chunked_map(model, gear, rpm, param, values, config, sets, transient, periods, steps, out, chunk, resume):
    from jaxgear.chunked import run_chunked
    from jaxgear.models import get_model
    from jaxgear.sweep import bifurcation as sweep

    spec = get_model(model)
    base = spec.params_cls.from_toml(config) if config is not None else spec.params_cls()
    p = _apply_sets(base, sets)
    speeds = parse_axis(rpm, "--rpm") if spec.has_speed else None
    axis_values = parse_axis(values, "--values")

    def run(part):
        return sweep(p, model=model, gear=gear, rpm=speeds, param=param, values=part, sweep="independent",
                     transient=transient, periods=periods, steps=steps, lyapunov=True)

    settings = dict(model=model, gear=gear, rpm=None if speeds is None else speeds.tolist(), param=param,
                    transient=transient, periods=periods, steps=steps, params=p.to_dict())
    per_row = 1 if speeds is None else len(speeds)
    if chunk is None:
        chunk = max(1, math.ceil(CHUNK_POINTS / per_row))
    ds = run_chunked(run, param, axis_values, per_row, chunk, out, settings, resume=resume)
    if ds is None:
        return None
    typer.echo(f"{ds.attrs['n_points']} points in {ds.attrs['chunks']} chunks, {ds.attrs['elapsed_s']:.1f} s of "
               f"sweeping; {ds.attrs['n_failed']} failed; wrote {out}")
    return ds


def _check_image(plot):
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg"):
        raise ParameterError(f"--plot {plot} has an unknown image type: use .png, .pdf, .svg or .jpg")


def _apply_sets(base, sets: list[str]):
    updates = {}
    for item in sets:
        if "=" not in item:
            raise ParameterError(f"--set {item!r} is not of the form name=value")
        key, value = item.split("=", 1)
        updates[key.strip()] = value.strip()
    return type(base).from_dict(updates, base=base) if updates else base


def main(argv: list[str] | None = None) -> int:
    """Entry point: runs the app and turns user mistakes into one-line errors."""
    try:
        code = app(args=argv, prog_name="jaxgear", standalone_mode=False)
    except typer.Exit as e:
        return e.exit_code
    except Abort:
        print("error: aborted", file=sys.stderr)
        return 130
    except TyperException as e:
        print(f"error: {e.format_message()}", file=sys.stderr)
        return EXIT_USAGE
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as e:  # solver names and similar option values
        print(f"error: {e}".splitlines()[0], file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        print(f"error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
