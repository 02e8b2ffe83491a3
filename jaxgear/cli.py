"""The `jaxgear` command line.

User mistakes (bad parameters, unreadable configs, bad options) end with one
line on stderr and a non-zero exit, never a traceback.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Optional

import typer
from typer.exceptions import Abort, TyperException

from jaxgear.params import FIELD_INFO, ParameterError, Params

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="jaxgear: differentiable, vectorised simulation of the two-speed EV transmission.",
    no_args_is_help=True,
)

EXIT_USAGE, EXIT_FAILED = 2, 3


def load_params(config: Optional[Path], sets: list[str]) -> Params:
    """Parameters from an optional TOML file, then `--set name=value` overrides."""
    base = Params.from_toml(config) if config is not None else Params()
    updates = {}
    for item in sets:
        if "=" not in item:
            raise ParameterError(f"--set {item!r} is not of the form name=value")
        key, value = item.split("=", 1)
        updates[key.strip()] = value.strip()
    return Params.from_dict(updates, base=base) if updates else base


ConfigOpt = typer.Option(None, "--config", help="TOML file of parameters (name = value).")
SetOpt = typer.Option([], "--set", help="Override a parameter: --set bearing_stiffness=1e8 (repeatable).")


@app.command()
def params(config: Optional[Path] = ConfigOpt, set_: list[str] = SetOpt, toml: Optional[Path] = typer.Option(
        None, "--toml", help="Also write the parameters to this TOML file.")):
    """Print every parameter with its value, unit and meaning."""
    p = load_params(config, set_)
    values = p.to_dict()
    width = max(map(len, values))
    for name, value in values.items():
        info = FIELD_INFO[name]
        shown = f"{value:.6g}" if isinstance(value, float) else str(value)
        doc = info["doc"] + (f" (= {math.degrees(value):.4g} deg)" if info["unit"] == "rad" and value else "")
        typer.echo(f"{name:<{width}}  {shown:>12}  {info['unit']:<10}  {doc}")
    if toml is not None:
        p.to_toml(toml)
        typer.echo(f"wrote {toml}", err=True)


@app.command()
def simulate(
    gear: int = typer.Option(2, "--gear", help="Engaged gear: 1 or 2."),
    rpm: float = typer.Option(..., "--rpm", help="Input (pinion) speed, rev/min."),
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
):
    """Simulate one operating point from the static equilibrium; write netCDF and a figure."""
    from jaxgear import io
    from jaxgear.simulate import simulate as run, transient_periods as default_transient

    p = load_params(config, set_)
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg"):
        raise ParameterError(f"--plot {plot} has an unknown image type: use .png, .pdf, .svg or .jpg")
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
        typer.echo(f"  {name}: PPV {float(ds['ppv_' + name]):.5f}  RMS {float(ds['rms_' + name]):.5f}  "
                   f"min {float(ds[name].min()):.4f}  max {float(ds[name].max()):.4f}")
    typer.echo(f"wrote {out}")
    if plot is not None:
        from jaxgear.plot import simulation_figure

        simulation_figure(ds, plot)
        typer.echo(f"wrote {plot}")
    if not sim.ok:
        typer.echo(f"error: the simulation {ds.attrs['status'].replace('_', ' ')} (results kept in {out} with "
                   f"status={ds.attrs['status']}); try more --steps or --adaptive", err=True)
        raise typer.Exit(EXIT_FAILED)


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
