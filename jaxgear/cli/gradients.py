"""Gradients: `sensitivity` (dJ/dp of every parameter) and `optimise` (L-BFGS-B on exact gradients)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from jaxgear.cli.options import (ConfigOpt, GearOpt, ModelOpt, OverwriteOpt, SetOpt, StepsOpt, TransientOpt,
                                 check_image, load_model)
from jaxgear.cli.bounds import check_optimise, check_sensitivity
from jaxgear.cli.results import (EXIT_FAILED, FIG, JSON, draw, leader, model_file, progress_shown, speeds_of, writing,
                                 physical_text)
from jaxgear.errors import ParameterError


def sensitivity_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds averaged over: R or A:B:N (twospeed)."),
    objective: Optional[str] = typer.Option(None, "--objective", help="ppv_/rms_/rms_ac_ of an output (twospeed: Xm<gear>, Xm0, acc_<axis>_<body>; rms_acc[_axis]); default rms_ of the first observable."),
    only: Optional[str] = typer.Option(None, "--params", help="Comma-separated parameters (default: every continuous one)."),
    method: str = typer.Option("tangent", "--method", help="tangent (exact derivative) or ensemble (smoothed slope, for chaos)."),
    mode: str = typer.Option("auto", "--mode", help="auto | reverse | forward (tangent method)."),
    members: int = typer.Option(8, "--members", help="Ensemble: perturbed starts per design."),
    step: float = typer.Option(0.05, "--step", help="Ensemble: relative step in log space."),
    no_check: bool = typer.Option(False, "--no-check", help="Skip the Lyapunov check for chaos."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods recorded per point."),
    steps: Optional[int] = StepsOpt,
    out: Optional[Path] = typer.Option(None, "--out", help="JSON file to write."),
    top: Optional[int] = typer.Option(None, "--top", help="Print only the N most sensitive parameters."),
    overwrite: bool = OverwriteOpt,
):
    """Gradient of a vibration objective with respect to every parameter, as a sorted table and JSON."""
    from jaxgear.io import write_json
    from jaxgear.studies.sensitivity import sensitivity

    m = load_model(model, config, set_, gear=gear)
    names = [n.strip() for n in only.split(",") if n.strip()] if only is not None else None
    if names is not None and not names:
        raise ParameterError(f"--params {only!r} names no parameter: give names separated by commas, or leave it out "
                             "for every continuous parameter")
    if top is not None and top < 1:
        raise ParameterError(f"--top {top} is not allowed: must be >= 1")
    speeds = speeds_of(rpm)
    check_sensitivity(m, speeds, names, method, members, not no_check, transient_periods, periods, steps)
    with writing({"--out": out}, [config, model_file(model)], overwrite=overwrite, kinds={"--out": JSON}):
        res = sensitivity(m, rpm=speeds, objective=objective, parameters=names, method=method, mode=mode,
                          check=not no_check, members=members, step=step, transient=transient_periods,
                          periods=periods, steps=steps, progress=progress_shown())
        if out is not None and leader():
            write_json(res.to_dict(), out)
    text, scale, unit = m.objective_meaning(res.objective)
    typer.echo(f"{res.objective} {res.where()} = {physical_text(res.value, scale, unit, '.12g')}  [{text}; {res.method}; "
               f"regimes: {', '.join(sorted(set(res.regimes)))}]")
    typer.echo(res.table(top))
    if out is not None and leader():
        typer.echo(f"wrote {out}")
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    if not res.trusted:
        raise typer.Exit(EXIT_FAILED)


def optimise_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speed band: A:B:N (or R; models with an input speed)."),
    param: list[str] = typer.Option(["bearing_stiffness"], "--param", help="Parameter to tune (repeatable)."),
    bounds: list[str] = typer.Option(..., "--bounds", help="LO:HI per --param, in the same order (log space)."),
    objective: Optional[str] = typer.Option(None, "--objective", help="Objective to minimise (see jaxgear sensitivity; default rms_ of the first observable)."),
    starts: int = typer.Option(1, "--starts", help="Scout J at the current value and N-1 log-spaced designs first; search from the best."),
    max_evaluations: int = typer.Option(30, "--max-evaluations", help="Evaluations in all (scouts included)."),
    members: int = typer.Option(8, "--members", help="Where the band is chaotic: perturbed starts of the ensemble slope."),
    step: float = typer.Option(0.05, "--step", help="Where the band is chaotic: the ensemble slope's relative step (log space)."),
    no_check: bool = typer.Option(False, "--no-check", help="Skip the per-evaluation Lyapunov check for chaos."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods recorded per point."),
    steps: Optional[int] = StepsOpt,
    out: Path = typer.Option(..., "--out", help="JSON file to write (history, parameters, objective before/after)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the objective along the search."),
    overwrite: bool = OverwriteOpt,
):
    """Tune parameters within bounds to minimise a vibration objective over a band (L-BFGS-B, log space)."""
    from jaxgear.io import write_json
    from jaxgear.studies.optimise import optimise, parse_bounds

    m = load_model(model, config, set_, gear=gear)
    check_image(plot)
    if len(bounds) != len(param):
        raise ParameterError(f"give one --bounds LO:HI per --param ({len(param)} parameters, {len(bounds)} bounds)")
    repeated = sorted({n for n in param if param.count(n) > 1})
    if repeated:
        raise ParameterError(f"--param {repeated[0]} is given more than once: give each parameter once, with one "
                             "--bounds")
    box = {n: parse_bounds(b, n) for n, b in zip(param, bounds)}

    from jaxgear.params import field_info
    from jaxgear.studies.sensitivity import gradient_unit

    J_unit = m.objective_unit(objective or m.default_objective())  # "1" for a name optimise() will refuse
    info = field_info(type(m.params))
    per = {n: gradient_unit(J_unit, info[n]["unit"]) if n in info else "" for n in param}

    def show(h):
        vals = "  ".join(f"{n} {v:.6g} {info[n]['unit'] if n in info else ''}".rstrip() for n, v in h["values"].items())
        grads = "  ".join(f"dJ/d{n} {g:.4g} {per[n]} (dlnJ/dlnp {g * h['values'][n] / h['objective']:.3g})"
                          if h["objective"] else f"dJ/d{n} {g:.4g} {per[n]}"
                          for n, g in (h["gradient"] or {}).items())
        source = f"  [{h['gradient_source']}]" if h["gradient_source"] else ""
        regimes = ", ".join(f"{r} {c}" for r, c in h["regimes"].items())
        typer.echo(f"  [{h['evaluation']:3d}] {h['phase']:<6}  {vals}  J {h['objective']:.8g}  {grads}{source}  "
                   f"({regimes})")

    speeds = speeds_of(rpm)
    check_optimise(m, speeds, param, starts, max_evaluations, transient_periods, periods, steps, members,
                   not no_check)
    with writing({"--out": out, "--plot": plot}, [config, model_file(model)], overwrite=overwrite,
                  kinds={"--out": JSON, "--plot": FIG}):
        res = optimise(m, rpm=speeds, objective=objective, parameters=tuple(param), bounds=box, starts=starts,
                       max_evaluations=max_evaluations, on_evaluation=show, progress=progress_shown(),
                       transient=transient_periods, periods=periods, steps=steps, members=members, step=step,
                       check=not no_check)
        if leader():
            write_json(res.to_dict(), out)
        if res.history:
            draw("optimisation_figure", res, plot)
    before = "  ".join(f"{n} {v:.6g}" for n, v in res.initial["values"].items())
    after = "  ".join(f"{n} {v:.6g}" for n, v in res.final["values"].items())
    typer.echo(f"{res.objective} [{m.objective_meaning(res.objective)[0]}]: {res.initial['objective']:.8g} ({before}) -> "
               f"{res.final['objective']:.8g} ({after}); "
               f"{100 * res.reduction:.1f} % lower, {res.evaluations} evaluations, {res.seconds:.0f} s; {res.message}")
    typer.echo(f"wrote {out}")
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    if not res.trusted:
        typer.echo("the optimum does not stand on trusted gradients (chaos or a diverged simulation, see the "
                   "warnings and the history's gradient_source): exit 3", err=True)
        raise typer.Exit(EXIT_FAILED)
