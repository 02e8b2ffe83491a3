"""What every command reads the same way: the model and its parameters, axes `A:B:N`, shared options."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np
import typer

from jaxgear.cli.bounds import check_speeds
from jaxgear.errors import ParameterError

if TYPE_CHECKING:  # the models load JAX, when a command first needs its model (not for --help or a usage mistake)
    from jaxgear.models import Model
    from jaxgear.params import ParameterSet

__all__ = ["is_description", "model_class", "load_params", "load_model", "parse_axis", "parse_sets", "check_image"]


def parse_sets(sets: list[str]) -> dict[str, str]:
    """['name=value', ...] -> {name: value}; a malformed item is a one-line error."""
    updates = {}
    for item in sets:
        if "=" not in item:
            raise ParameterError(f"--set {item!r} is not of the form name=value")
        key, value = item.split("=", 1)
        if key.strip() in updates:
            raise ParameterError(f"--set {key.strip()} is given twice: give each parameter once")
        updates[key.strip()] = value.strip()
    return updates


def is_description(model) -> bool:
    """Whether `--model` names a drivetrain description: a .toml file, or a shipped gearbox that is no registered model."""
    from jaxgear.models import MODELS

    if not isinstance(model, str):
        return False
    shipped = Path(__file__).resolve().parents[1] / "drivetrain" / "gearboxes" / f"{model}.toml"  # no import needed
    return model.lower().endswith(".toml") or (model not in MODELS and "/" not in model and shipped.is_file())


def model_class(model: str | type[Model]) -> type[Model]:
    """`get_model`, a description's model class (`jaxgear.drivetrain.model`), or a one-line error; an error raised
    inside a model file of the user's is told at its file and line."""
    from jaxgear.models import get_model
    from jaxgear.models.contract import check_class, user_error

    if is_description(model):
        from jaxgear.drivetrain.model import model_class as described

        return described(model)
    try:
        cls = get_model(model)
    except ParameterError as err:
        where = user_error(err.__context__) if err.__context__ is not None else None
        if where is None:
            raise
        raise ParameterError(f"model {model!r} could not be loaded: {where}") from None
    check_class(cls)
    return cls


def load_params(model: str | type[Model], config: Optional[Path], sets: list[str]) -> ParameterSet:
    """The model's parameters: its defaults, then the TOML file `config`, then the `--set name=value` overrides."""
    from jaxgear.models import as_model

    cls = model_class(model)
    base = as_model(None, model=cls).params
    if config is not None:
        base = type(base).from_toml(config)
    updates = parse_sets(sets)
    return type(base).from_dict(updates, base=base) if updates else base


def load_model(model: str, config: Optional[Path], sets: list[str], *, gear: int | None = None,
               rpm=None) -> Model:
    """The model `model` (a name or file.py:Class) with its parameters (`load_params`), gear and speed."""
    from jaxgear.models import as_model
    from jaxgear.models.contract import check_contract

    cls = model_class(model)
    m = as_model(load_params(cls, config, sets), model=cls)
    changes = {}
    if gear is not None:
        if "gear" not in m.__dataclass_fields__:
            raise ParameterError(f"model {m.name!r} has no gear: drop --gear")
        changes["gear"] = gear
    if rpm is not None:
        if m.speed_axis is None:
            raise ParameterError(f"model {m.name!r} has no input speed: drop --rpm (sweep a parameter with "
                                 "--param/--values)")
        changes[m.speed_axis] = rpm
    m = m.replace(**changes) if changes else m  # the model validates the speed first, in its own words
    if rpm is not None:
        check_speeds(m, rpm)
    check_contract(m)
    return m


MAX_AXIS_POINTS = 1_000_000  # an axis of more points than this is a typo, or a map's job


def parse_axis(text: str, name: str):
    """'A:B:N' -> N values from A to B inclusive; 'A:B:N:log' -> log-spaced; 'R' -> [R]."""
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
    if a is not None and not (np.isfinite(a) and np.isfinite(b)):
        raise ParameterError(f"{name} {text!r}: the end points must be finite numbers")
    if n is not None and n > MAX_AXIS_POINTS:
        raise ParameterError(f"{name} {text!r}: {n} points is more than {MAX_AXIS_POINTS}; split the work "
                             "(a chunked `jaxgear map` runs any number of parameter values)")
    if n is not None and n >= 1:
        if not log:
            return np.linspace(a, b, n)
        if a > 0 and b > 0:
            return np.geomspace(a, b, n)
        raise ParameterError(f"{name} {text!r}: a log-spaced axis needs positive end points")
    raise ParameterError(f"{name} {text!r} is not a value or a range A:B:N[:log] (N points from A to B inclusive)")


def check_image(plot: Optional[Path]) -> None:
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg"):
        raise ParameterError(f"--plot {plot} has an unknown image type: use .png, .pdf, .svg or .jpg")


# the gearboxes shipped as descriptions, beside the paper's transmission (read from the folder: no import needed)
SHIPPED = tuple(sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "drivetrain" / "gearboxes").glob("*.toml")
                       if p.stem != "twospeed"))
ModelOpt = typer.Option("twospeed", "--model", help="twospeed (default), gear_pair, a drivetrain described in a file "
                        f"(gearbox.toml, docs/drivetrains.md) or shipped ({', '.join(SHIPPED)}), or file.py:ClassName.")
GearOpt = typer.Option(None, "--gear", help="Engaged gear: 1 or 2 (twospeed; default 2).")
ConfigOpt = typer.Option(None, "--config", help="TOML file of parameters (name = value).")
SetOpt = typer.Option([], "--set", help="Override a parameter: --set bearing_stiffness=1e8, of a description by its "
                      "dotted name: --set mesh.stage_1.backlash=30um (repeatable; jaxgear params lists them).")
TransientOpt = typer.Option(None, "--transient-periods", help="Periods discarded per point (default: the model's).")
PeriodsOpt = typer.Option(None, "--periods", help="Periods recorded per point (default: the model's).")
StepsOpt = typer.Option(None, "--steps", help="Steps per period (default: h <= 2 us gear 1, 1 us gear 2; 128 gear_pair).")
OutOpt = typer.Option(..., "--out", help="netCDF file to write.")
PlotOpt = typer.Option(None, "--plot", help="Figure to write (PNG/PDF/SVG).")
StrictOpt = typer.Option(False, "--strict", help="Kept for old scripts: a failed point always exits 3 now.")
ParamOpt = typer.Option(None, "--param", help="A second axis: any numeric parameter.")
ValuesOpt = typer.Option(None, "--values", help="Its values: A:B:N[:log] or one value.")
SettleOpt = typer.Option("on", "--settle", help="on: a point's transient ends once its Poincare section repeats "
                         "(a whole orbit, to 1e-8); off: every point runs the whole transient.")
OverwriteOpt = typer.Option(False, "--overwrite", help="Replace outputs that exist (otherwise an existing file is refused).")


def settle_flag(value: str) -> bool:
    """--settle on|off as a bool (a one-line refusal otherwise)."""
    if value not in ("on", "off"):
        raise ParameterError(f"--settle {value} is not allowed: on (a transient ends once settled) or off")
    return value == "on"
