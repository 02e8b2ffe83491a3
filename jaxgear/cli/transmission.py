"""The paper's transmission itself: `shift` (the synchronizer's transient) and `accelerations` (Fig. 6)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from jaxgear.cli.options import ConfigOpt, OutOpt, OverwriteOpt, SetOpt, check_image, load_params, parse_axis
from jaxgear.cli.results import EXIT_FAILED, FIG, NC, draw, failed, working, writing
from jaxgear.errors import ParameterError


def shift_command(
    gear_from: int = typer.Option(1, "--from", help="Gear engaged before the shift: 1 or 2."),
    gear_to: int = typer.Option(2, "--to", help="Gear engaged after: 2 or 1."),
    rpm: float = typer.Option(3000.0, "--rpm", help="Input (motor) speed at the start, rev/min."),
    axial_load: Optional[float] = typer.Option(None, "--axial-load", help="Shift-fork axial load P (N), default 350."),
    schedule: Optional[str] = typer.Option(None, "--schedule", help="ramp_down=S,release=S,engage=S,ramp_up=S,end=S (seconds; any subset)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure of the transient."),
    overwrite: bool = OverwriteOpt,
):
    """A gear shift through the synchronizer (twospeed): speeds, cone and output torques, mesh response."""
    from jaxgear.io import shift_dataset, write_netcdf
    from jaxgear.models.synchronized import parse_schedule
    from jaxgear.studies.shift import shift

    check_image(plot)
    if axial_load is not None and any(s.split("=", 1)[0].strip() == "axial_load" for s in set_):
        raise ParameterError("--axial-load and --set axial_load=... both give the axial load: give it once")
    sets = list(set_) + ([f"axial_load={axial_load}"] if axial_load is not None else [])
    p = load_params("twospeed", config, sets)
    plan = parse_schedule(schedule)
    with writing({"--out": out, "--plot": plot}, [config], overwrite=overwrite, kinds={"--out": NC, "--plot": FIG}):
        with working(f"shift {gear_from} -> {gear_to} at {rpm:g} rpm"):
            res = shift(p, gear_from=gear_from, gear_to=gear_to, rpm=rpm, schedule=plan if schedule else None)
        ds = shift_dataset(res, p)
        write_netcdf(ds, out)
        typer.echo(res.summary())
        typer.echo(f"wrote {out}")
        draw("shift_figure", ds, plot)
    if not res.synchronised:
        typer.echo(f"error: the sleeve did not synchronise by end = {res.schedule.end:g} s (results kept in {out}); "
                   "give a later end in --schedule or a larger --axial-load", err=True)
        raise typer.Exit(EXIT_FAILED)


def accelerations_command(
    gear: list[int] = typer.Option([1, 2], "--gear", help="Gears (repeatable; default both)."),
    rpm: str = typer.Option("500:3000:11", "--rpm", help="Speeds A:B:N (default the paper's 500:250:3000)."),
    config: Optional[Path] = ConfigOpt,
    set_: list[str] = SetOpt,
    out: Path = OutOpt,
    plot: Optional[Path] = typer.Option(None, "--plot", help="Figure in the style of the paper's Fig. 6."),
    overwrite: bool = OverwriteOpt,
):
    """RMS vibration accelerations of the input, intermediate and output shafts (x, y, z) over speed: Fig. 6."""
    from jaxgear.io import write_netcdf
    from jaxgear.studies.accelerations import shaft_accelerations

    check_image(plot)
    p = load_params("twospeed", config, set_)
    speeds = parse_axis(rpm, "--rpm")
    with writing({"--out": out, "--plot": plot}, [config], overwrite=overwrite, kinds={"--out": NC, "--plot": FIG}):
        with working(f"shaft accelerations over {len(speeds)} speeds"):
            ds = shaft_accelerations(p, gears=gear, rpm=speeds)
        write_netcdf(ds, out)
        draw("accelerations_figure", ds, plot)
    for g in ds["gear"].values:
        typer.echo(f"gear {g}: RMS acceleration (m/s^2), y direction: input / intermediate / output")
        for r in ds["rpm"].values:
            v = ds["rms_acceleration"].sel(gear=g, rpm=r, axis="y")
            typer.echo(f"  {r:7.0f} rpm  " + "  ".join(f"{float(v.sel(shaft=s)):9.2f}" for s in ("input", "intermediate", "output")))
    typer.echo(f"wrote {out}")
    n_failed = int((ds["status"].values != "ok").sum())
    failed(n_failed, int(ds["status"].size))
