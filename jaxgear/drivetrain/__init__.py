"""Drivetrains described as data: components (`components`), a TOML description (`description`), the assembled
matrices (`assembly`), the equations of motion (`dynamics`), the linearised summary (`modes`) and the shipped
gearboxes (`gearboxes/*.toml`, `shipped`).

Issue 25's first layer: the description and its linear assembly. The paper's transmission is
`shipped("twospeed")`; its matrices equal `jaxgear.models.twospeed.assemble`'s in both gears
(tests/test_drivetrain.py).
"""

from pathlib import Path

from jaxgear.drivetrain.components import AXES, Body, Coupling, Drivetrain, Engagement, Lock, Mesh, Support
from jaxgear.drivetrain.description import from_dict, from_toml

__all__ = ["AXES", "Body", "Coupling", "Drivetrain", "Engagement", "Lock", "Mesh", "Support", "from_dict",
           "from_toml", "shipped", "SHIPPED", "GEARBOXES"]

GEARBOXES = Path(__file__).with_name("gearboxes")
SHIPPED = tuple(sorted(p.stem for p in GEARBOXES.glob("*.toml")))


def shipped(name: str) -> Drivetrain:
    """A gearbox shipped with jaxgear, by name (`SHIPPED`)."""
    from jaxgear.params import ParameterError

    if name not in SHIPPED:
        raise ParameterError(f"no shipped gearbox {name!r}: choose one of {', '.join(SHIPPED)}")
    return from_toml(GEARBOXES / f"{name}.toml")
