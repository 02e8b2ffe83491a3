"""The sweeps: `bifurcation`, `lyapunov`, `continuation` (periodic orbits) and `map` (chunked 2-D maps)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from jaxgear.cli.options import (MAX_AXIS_POINTS, ConfigOpt, GearOpt, ModelOpt, OutOpt, OverwriteOpt, ParamOpt,
                                 PeriodsOpt, PlotOpt, SetOpt, SettleOpt, StepsOpt, StrictOpt, TransientOpt, ValuesOpt,
                                 check_image, load_model, parse_axis, settle_flag)
from jaxgear.cli.bounds import check_axes, check_continuation, check_speeds
from jaxgear.cli.results import FIG, NC, draw, failed, leader, model_file, progress_shown, speeds_of, writing
from jaxgear.errors import ParameterError
from jaxgear.placement.memory import check_fits


def bifurcation(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds: A:B:N (N points, inclusive) or one value R."),
    sweep: str = typer.Option("independent", "--sweep", help="independent | forward | backward | both | ensemble."),
    param: Optional[str] = ParamOpt,
    values: Optional[str] = ValuesOpt,
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = PeriodsOpt,
    steps: Optional[int] = StepsOpt,
    chain: str = typer.Option("auto", "--chain", help="Continuation: auto (pieces side by side, verified at their "
                              "seams, where that is quicker) | parallel | sequential (one chain per direction)."),
    chunks: Optional[int] = typer.Option(None, "--chunks", help="Continuation: pieces of the axis run side by side "
                                         "(default: as many as is quickest)."),
    overlap: int = typer.Option(2, "--overlap", help="Continuation: points each piece starts early, compared with "
                                "the previous piece's at the seam (then discarded)."),
    members: int = typer.Option(8, "--members", help="Ensemble: perturbed runs per point."),
    settle: str = SettleOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    strict: bool = StrictOpt,
    lyapunov: bool = typer.Option(False, "--lyapunov", help="Also propagate the maximal Lyapunov exponent."),
    overwrite: bool = OverwriteOpt,
):
    """Bifurcation diagram, PPV and RMS over speeds and/or a parameter, in one compiled sweep."""
    from jaxgear.io import write_netcdf
    from jaxgear.studies.sweep import bifurcation as run

    settled = settle_flag(settle)
    m = load_model(model, config, set_, gear=gear)
    check_image(plot)
    if chunks is not None and sweep not in ("forward", "backward", "both"):
        raise ParameterError(f"--chunks is for continuation sweeps (forward, backward, both), not {sweep}")
    if chain not in ("auto", "parallel", "sequential"):
        raise ParameterError(f"--chain {chain} is not a way to run a continuation: choose auto, parallel or sequential")
    if chain != "auto" and sweep not in ("forward", "backward", "both"):
        raise ParameterError(f"--chain is for continuation sweeps (forward, backward, both), not {sweep}")
    if chunks is not None and chunks > 1 and chain == "sequential":
        raise ParameterError(f"--chunks {chunks} cuts the chain into pieces: not with --chain sequential")
    if chunks is not None and chunks > 1 and overlap < 1:
        raise ParameterError(f"--overlap {overlap} leaves the seams of a chunked continuation unchecked: must be >= 1")
    speeds, axis = speeds_of(rpm), parse_axis(values, "--values") if values is not None else None
    check_axes(m, param, speeds is not None)
    check_speeds(m, speeds)
    if param is not None and param == m.speed_axis:
        check_speeds(m, axis, "--values")
    with writing({"--out": out, "--plot": plot}, [config, model_file(model)], overwrite=overwrite,
                  kinds={"--out": NC, "--plot": FIG}):
        ds = run(m, rpm=speeds, param=param, values=axis, sweep=sweep, transient=transient_periods, periods=periods,
                 steps=steps, chain=chain, chunks=chunks, overlap=overlap, members=members, lyapunov=lyapunov,
                 settle=settled, progress=progress_shown())
        write_netcdf(ds, out)
        typer.echo(f"{ds.attrs['n_points']} points ({sweep}) in {ds.attrs['elapsed_s']:.1f} s; "
                   f"{ds.attrs['n_failed']} failed; wrote {out}")
        draw("bifurcation_figure", ds, plot)
    failed(ds.attrs["n_failed"], ds.attrs["n_points"])


def lyapunov_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds: A:B:N or R."),
    param: Optional[str] = ParamOpt,
    values: Optional[str] = ValuesOpt,
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods the exponent is averaged over."),
    steps: Optional[int] = StepsOpt,
    settle: str = SettleOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    strict: bool = StrictOpt,
    overwrite: bool = OverwriteOpt,
):
    """Maximal Lyapunov exponent over speeds and/or a parameter (every point from the initial state)."""
    bifurcation(model=model, gear=gear, rpm=rpm, sweep="independent", param=param, values=values, config=config,
                set_=set_, transient_periods=transient_periods, periods=periods, steps=steps, chain="auto", chunks=None,
                overlap=2, members=1, settle=settle, out=out, plot=plot, strict=strict, lyapunov=True, overwrite=overwrite)


def continuation_command(
    model: str = ModelOpt,
    gear: int = GearOpt,
    param: str = typer.Option(..., "--param", help="The continuation parameter: rpm (the speed) or any numeric parameter."),
    values: str = typer.Option(..., "--values", help="A:B: follow the branch from A toward B (A:B:N: first step 1/N of the range)."),
    rpm: Optional[float] = typer.Option(None, "--rpm", help="The speed, when the parameter is not the speed."),
    period: int = typer.Option(1, "--period", help="Orbits of this many forcing periods."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    steps: Optional[int] = StepsOpt,
    max_points: int = typer.Option(500, "--max-points", help="Points of the branch at most."),
    ds_min: float = typer.Option(1e-5, "--ds-min", help="Smallest arclength step (the range counts 1) before the branch is given up: smaller goes around sharper folds."),
    sweep_points: int = typer.Option(0, "--sweep-points", help="Also run a brute-force sweep (both directions) of this many points, drawn beneath the branch."),
    doubled_out: Optional[Path] = typer.Option(None, "--doubled-out", help="Also follow the period-2N branch born at the branch's first period doubling and write it here (netCDF)."),
    out: Path = OutOpt,
    plot: Optional[Path] = PlotOpt,
    overwrite: bool = OverwriteOpt,
):
    """A branch of periodic orbits by shooting and pseudo-arclength continuation, its Floquet multipliers and bifurcations."""
    from jaxgear.io import write_netcdf
    from jaxgear.studies.orbits import ShootingFailed, doubled_orbit, follow_branch
    from jaxgear.studies.sweep import bifurcation as run

    m = load_model(model, config, set_, gear=gear, rpm=rpm)
    check_image(plot)
    parts = values.split(":")
    if len(parts) not in (2, 3):
        raise ParameterError(f"--values {values!r}: give A:B (or A:B:N), the range the branch is followed over")
    try:
        a, b = float(parts[0]), float(parts[1])
        n = int(parts[2]) if len(parts) == 3 else 50
    except ValueError:
        raise ParameterError(f"--values {values!r}: A and B must be numbers and N a whole number") from None
    if n < 2 or n > MAX_AXIS_POINTS:
        raise ParameterError(f"--values {values!r}: N must be 2 to {MAX_AXIS_POINTS}")
    if period < 1 or max_points < 2 or sweep_points < 0:
        raise ParameterError("--period must be >= 1, --max-points >= 2 and --sweep-points >= 0")
    if not (math.isfinite(ds_min) and 0 < ds_min <= min(0.1, 1.0 / n)):
        raise ParameterError(f"--ds-min {ds_min!r} is not allowed: must be > 0 and at most the first step "
                             f"{min(0.1, 1.0 / n):g}")
    speed = param == "rpm" and m.speed_axis is not None
    axis = m.speed_axis if speed else m.check_axis(param)
    if speed and rpm is not None:
        raise ParameterError(f"--rpm {rpm:g} beside --param rpm: the speeds are --values {values}; drop --rpm")
    check_continuation(m, axis, a, b, period=period, steps=steps, transient=transient_periods, max_points=max_points,
                       doubled=doubled_out is not None, sweep_points=sweep_points)
    with writing({"--out": out, "--plot": plot, "--doubled-out": doubled_out}, [config, model_file(model)],
                  overwrite=overwrite, kinds={"--out": NC, "--plot": FIG, "--doubled-out": NC}):
        ds = follow_branch(m, axis, a, b, periods=period, steps=steps, transient=transient_periods,
                           ds=min(0.1, 1.0 / n), ds_min=ds_min, max_points=max_points, progress=progress_shown())
        write_netcdf(ds, out)
        found = [f"{lab} at {v:.6g}" for lab, v in zip(ds["bifurcation"].values, ds[ds.attrs["param"]].values) if lab]
        typer.echo(f"{ds.sizes['point']} orbits; {', '.join(found) or 'no bifurcation'}; "
                   f"{ds.attrs['stop_reason']}; wrote {out}")
        more, labels = [], [str(lab) for lab in ds["bifurcation"].values]
        if doubled_out is not None:
            if "period-doubling" not in labels:
                typer.echo(f"no period doubling on the branch to switch at: {doubled_out} not written")
            else:
                try:
                    born = doubled_orbit(m, ds)
                except ShootingFailed as err:
                    typer.echo(f"{err}: {doubled_out} not written")
                else:
                    at = float(ds[axis].values[labels.index("period-doubling")])
                    stop = min(a, b) if born.value < at else max(a, b)  # on to the end of the range it is born toward
                    ds2 = follow_branch(m, axis, born.value, stop, periods=2 * period, steps=int(ds.attrs["steps"]),
                                        y0=born.state, ds=min(0.1, 1.0 / n), ds_min=ds_min, max_points=max_points,
                                        progress=progress_shown())
                    write_netcdf(ds2, doubled_out)
                    more.append(ds2)
                    found2 = [f"{lab} at {v:.6g}" for lab, v in zip(ds2["bifurcation"].values, ds2[axis].values) if lab]
                    typer.echo(f"period {2 * period}, born at {axis} = {at:.6g}: {ds2.sizes['point']} orbits; "
                               f"{', '.join(found2) or 'no bifurcation'}; {ds2.attrs['stop_reason']}; wrote {doubled_out}")
        if plot is not None and leader():
            from jaxgear.plot import branch_figure

            sweep = None
            if sweep_points:
                import numpy as np

                grid = np.linspace(min(a, b), max(a, b), sweep_points)
                kw = dict(rpm=grid) if speed else dict(param=axis, values=grid)
                sweep = run(m, sweep="both", steps=steps, progress=progress_shown(), **kw)
            branch_figure(ds, plot, sweep=sweep, more=more)
            typer.echo(f"wrote {plot}")


CHUNK_POINTS = 4096  # a map's default chunk: whole parameter rows holding about this many points


def chaos_map(
    model: str = ModelOpt,
    gear: int = GearOpt,
    rpm: Optional[str] = typer.Option(None, "--rpm", help="Speeds: A:B:N (models with an input speed)."),
    param: str = typer.Option(..., "--param", help="The map's parameter axis: any numeric parameter."),
    values: str = typer.Option(..., "--values", help="Its values: A:B:N[:log]."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    transient_periods: Optional[int] = TransientOpt,
    periods: Optional[int] = typer.Option(None, "--periods", help="Periods the exponent is averaged over."),
    steps: Optional[int] = StepsOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Colour map of the exponent, chaotic region outlined."),
    strict: bool = StrictOpt,
    settle: str = SettleOpt,
    chunk: Optional[int] = typer.Option(None, "--chunk", help="Values of the parameter per stored chunk (default: rows of about 4096 points)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted map from its stored chunks (the zarr store <out>.zarr)."),
    overwrite: bool = OverwriteOpt,
):
    """Map of the maximal Lyapunov exponent over (parameter x speed): mle over (NAME, rpm).

    The map runs in chunks of whole rows of the parameter axis (about 4096 points each unless
    --chunk says), each stored as it finishes, with a progress bar; --resume continues a killed run.
    """
    from jaxgear.io.store import run_chunked
    from jaxgear.models.base import check_distinct
    from jaxgear.studies.sweep import bifurcation as sweep

    settled = settle_flag(settle)
    m = load_model(model, config, set_, gear=gear)
    check_image(plot)
    speeds = speeds_of(rpm)
    if m.speed_axis is not None and speeds is None:
        raise ParameterError(f"--rpm is required for the {m.name} model (input speeds, A:B:N)")
    axis_values = parse_axis(values, "--values")
    check_axes(m, param, speeds is not None)
    m.check_axis(param)
    check_distinct(param, m.check_values(param, axis_values))
    if speeds is not None and m.speed_axis is not None:
        check_speeds(m, speeds)
    n_record = m.default_record() if periods is None else periods
    n_points = len(axis_values) * (1 if speeds is None else len(speeds))
    # the merged map: the section of every point (values and rates) and its exponent, read back once to verify it
    check_fits(3 * 8.0 * n_points * max(n_record, 1) * (2 * len(m.observables) + 1),
               f"the merged map of {n_points} points x {n_record} periods", "record fewer --periods, or map fewer points")

    def run(part):
        return sweep(m, rpm=speeds, param=param, values=part, sweep="independent", transient=transient_periods,
                     periods=periods, steps=steps, lyapunov=True, settle=settled, progress=progress_shown())

    settings = dict(model=m.name, options=m.options(), rpm=None if speeds is None else speeds.tolist(), param=param,
                    transient=transient_periods, periods=periods, steps=steps, params=m.params.to_dict(),
                    settle=settled)
    per_row = 1 if speeds is None else len(speeds)
    if chunk is None:
        chunk = max(1, math.ceil(CHUNK_POINTS / per_row))
    with writing({"--out": out, "--plot": plot}, [config, model_file(model)], overwrite=overwrite,
                  kinds={"--out": NC, "--plot": FIG}):
        ds = run_chunked(run, param, axis_values, per_row, chunk, out, settings, resume=resume, progress=progress_shown())
        if ds is None:  # a distributed run's other processes: process 0 holds and writes the map
            return
        typer.echo(f"{ds.attrs['n_points']} points in {ds.attrs['chunks']} chunks, {ds.attrs['elapsed_s']:.1f} s of "
                   f"sweeping; {ds.attrs['n_failed']} failed; wrote {out}")
        draw("chaos_map_figure", ds, plot)
    failed(ds.attrs["n_failed"], ds.attrs["n_points"])
