"""A described drivetrain's numbers as one `ParameterSet`: every leaf of every component by its dotted name.

The names follow the file: `<table>.<component>.<field>`, the table as written (`body`, `coupling`,
`support`, `mesh`), then the component's name, then its field:

    body.<b>.inertia                 kg m^2      body.<b>.mass    kg (a translating body, not a "disc")
    coupling.<c>.stiffness           N m/rad     coupling.<c>.damping          N m s/rad
    support.<s>.stiffness            N/m: isotropic, as the file gave one number
    support.<s>.stiffness_<a>        N/m per axis a of the body (the file gave one per axis)
    support.<s>.stiffness_<ab>       N/m, a full symmetric matrix (ab = xx, xy, ..., over the body's axes)
    support.<s>.damping...           N s/m, the same forms
    support.<s>.radius, angle        m, rad: the pin's place on its carrier (a support with a carrier)
    mesh.<m>.pinion_radius, gear_radius, pressure_angle, helix_angle, stiffness, damping_ratio, backlash,
             tvms_ratio, tvms_phase, tvms_harmonics, ste_mean, ste_amplitude, ste_phase, ste_harmonics, angle
    mesh.<m>.damping                 N s/m, in place of damping_ratio where the file gives the damping as a value
    motor_torque (N m), or motor_torque_curve (rows rpm, N m), or road_load.mass, wheel_radius,
             rolling_resistance, drag_area, air_density, grade (the file's [road_load]);
    deadzone ('exact' | 'smooth'), deadzone_width (d / s)

so `--set mesh.final_drive.backlash=30um`, `--param support.bearing_pinion_1.stiffness` and
`sensitivity --params coupling.tyre.stiffness` read as the file does. In a `--config` file the
same names go under `[parameters]`, dotted (TOML reads them as nested tables; they are flattened).

A disc's mass (`mass = "disc"`) is no parameter of its own: it follows its inertia and base radius
(`components.disc_mass`). `drivetrain_with(dt, p)` is the description with p's numbers, a pure
function of p (it vmaps and differentiates).
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxgear.drivetrain.components import AXES, Body, Coupling, Drivetrain, Mesh, RoadLoad, Support, disc_mass
from jaxgear.params import (MAX_CONFIG_DEPTH, ParameterError, ParameterSet, _read_config, choice, config_depth,
                            harmonics, number)

__all__ = ["DescribedParameters", "parameter_class", "drivetrain_with", "support_form", "MESH_FIELDS"]

# mesh field -> (unit, allowed range, meaning)
MESH_FIELDS = {
    "pinion_radius": ("m", "positive", "base radius of the pinion"),
    "gear_radius": ("m", "positive", "base radius of the gear"),
    "pressure_angle": ("rad", "angle", "normal pressure angle phi"),
    "helix_angle": ("rad", "angle", "helix angle beta (0: spur)"),
    "stiffness": ("N/m", "positive", "mean mesh stiffness k_0"),
    "damping_ratio": ("-", "nonnegative", "mesh damping ratio zeta: c_m = 2 zeta sqrt(k_0 m_e)"),
    "backlash": ("m", "positive", "half backlash s (dead zone |x| <= s; the whole clearance is 2 s)"),
    "tvms_ratio": ("-", "ratio", "TVMS ratio R = k_0 / A of the fundamental (inf: constant stiffness)"),
    "tvms_phase": ("rad", "finite", "phase of the TVMS fundamental"),
    "ste_mean": ("m", "finite", "mean static transmission error e_0"),
    "ste_amplitude": ("m", "nonnegative", "STE amplitude E of the fundamental"),
    "ste_phase": ("rad", "finite", "phase of the STE fundamental"),
    "angle": ("rad", "finite", "direction of the line of centres, pinion to gear, from +x towards +y"),
}
MESH_DAMPING = ("N s/m", "nonnegative", "mesh damping c_m (given as a value)")
# road load field -> (unit, allowed range, meaning)
ROAD_FIELDS = {
    "mass": ("kg", "positive", "vehicle mass m (road load)"),
    "wheel_radius": ("m", "positive", "wheel rolling radius r_w"),
    "rolling_resistance": ("-", "nonnegative", "rolling resistance coefficient C_rr"),
    "drag_area": ("m^2", "nonnegative", "aerodynamic drag area C_d A"),
    "air_density": ("kg/m^3", "nonnegative", "air density"),
    "grade": ("rad", "finite", "road grade (slope angle)"),
}
_TOLERANCE = 1e-12


def support_form(matrix: np.ndarray) -> str:
    """How a support's 3 x 3 matrix is named: 'isotropic' (c I), 'axes' (diagonal) or 'matrix' (full)."""
    m = np.asarray(matrix, dtype=float)
    off = m - np.diag(np.diag(m))
    scale = max(float(np.abs(m).max()), 1e-300)
    if np.abs(off).max() > _TOLERANCE * scale:
        return "matrix"
    d = np.diag(m)
    return "isotropic" if np.ptp(d) <= _TOLERANCE * scale else "axes"


def _support_names(s: Support, body: Body, what: str) -> dict[str, tuple[int, int]]:
    """Parameter names of a support's `what` ('stiffness' or 'damping') -> the (row, column) they set."""
    form = support_form(getattr(s, what))
    own = [AXES.index(a) for a in body.axes]
    if form == "isotropic":
        return {f"support.{s.name}.{what}": (-1, -1)}
    if form == "axes":
        return {f"support.{s.name}.{what}_{AXES[i]}": (i, i) for i in own}
    return {f"support.{s.name}.{what}_{AXES[i]}{AXES[j]}": (i, j) for k, i in enumerate(own) for j in own[k:]}


class DescribedParameters(ParameterSet):
    """Base of the parameter classes `parameter_class` makes: fields with dotted names, set by keyword only."""

    description = None  # the class's drivetrain, with the file's numbers (`parameter_class`)

    def __check_init__(self):
        # the mesh stiffness must stay positive at every mesh: |fundamental| + |harmonics| < 1 relative to k_0
        for mesh in self.meshes:
            ratio, table = getattr(self, f"mesh.{mesh}.tvms_ratio"), getattr(self, f"mesh.{mesh}.tvms_harmonics")
            if not all(isinstance(v, (float, int, np.ndarray, np.floating)) for v in (ratio, table)):
                continue  # traced or an array of the JAX kind: checked where it was made
            ripple = 1.0 / np.asarray(ratio, dtype=float) + np.sum(np.hypot(*np.asarray(table).reshape(-1, 2).T))
            if np.any(ripple >= 1.0):
                raise ParameterError(f"mesh {mesh!r}: tvms_ratio/tvms_harmonics give a mesh stiffness that can reach "
                                     f"zero (relative ripple {float(np.max(ripple)):.3g}): 1/tvms_ratio + sum "
                                     "|harmonics| must be < 1")
        self._check_geometry()

    def _check_geometry(self):
        """A planetary train's numbers changed (`--set`, `--param`) are held to what its file is
        (`description.check_geometry`: it turns as one, at its teeth's ratios); one value at a time along an axis."""
        from jaxgear.drivetrain import assembly
        from jaxgear.drivetrain.description import check_geometry

        dt = type(self).description
        if dt is None or assembly.fixed_axes(dt):
            return  # a train of fixed axes: its meshes' ratios are checked in the file
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if f.metadata.get("kind") not in ("static", "harmonics")}
        if not all(isinstance(v, (float, int, np.ndarray, np.floating)) for v in values.values()):
            return  # traced: checked where its values were made
        along = {k: np.asarray(v) for k, v in values.items() if np.ndim(v) > 0 and np.size(v) > 1}
        if along:  # an axis of values (`check_values`): each point on its own
            for i in range(max(np.size(v) for v in along.values())):
                dataclasses.replace(self, **{k: float(v.reshape(-1)[i % v.size]) for k, v in along.items()})
            return
        check_geometry(drivetrain_with(dt, self))

    @classmethod
    def from_toml(cls, path: str | Path):
        """As `ParameterSet.from_toml`, the dotted names written plainly under `[parameters]` (nested tables)."""
        path = Path(path)
        text = _read_config(path)
        depth = config_depth(text)
        if depth > MAX_CONFIG_DEPTH:
            raise ParameterError(f"config file '{path}': brackets nested {depth} deep, more than the "
                                 f"{MAX_CONFIG_DEPTH} any parameter file needs")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ParameterError(f"config file '{path}' is not valid TOML: {err}") from None
        others = [k for k in data if k != "parameters"]
        if others or not isinstance(data.get("parameters"), dict):
            raise ParameterError(f"config file '{path}': put every parameter under one [parameters] table "
                                 "(`jaxgear params --model ... --toml p.toml` writes a template)")
        return cls.from_dict(_flattened(data["parameters"]))


def _flattened(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flattened(value, name + "."))
        else:
            out[name] = value
    return out


def _keyword_init(self, **values):
    """Fields by keyword (their names hold dots, so no generated __init__ can take them)."""
    fields = {f.name: f for f in dataclasses.fields(type(self))}
    unknown = [k for k in values if k not in fields]
    if unknown:
        raise ParameterError(f"unknown parameter '{unknown[0]}' of {type(self).drivetrain_name}; `jaxgear params "
                             "--model ...` lists them all")
    for name, f in fields.items():
        if name in values:
            v = values[name]
        elif f.default is not dataclasses.MISSING:
            v = f.default
        else:
            v = f.default_factory()
        if f.metadata.get("kind") == "harmonics" and isinstance(v, (list, tuple)):
            v = np.asarray(v, dtype=float)
        object.__setattr__(self, name, v)


def _fields(dt: Drivetrain) -> dict[str, dataclasses.Field]:
    f: dict[str, dataclasses.Field] = {}
    if dt.road is not None:
        for field, (unit, kind, doc) in ROAD_FIELDS.items():
            f[f"road_load.{field}"] = number(float(getattr(dt.road, field)), unit, doc, kind)
    elif dt.torque_curve is not None:
        f["motor_torque_curve"] = _table(np.asarray(dt.torque_curve), "rpm, N m", "motor_torque_curve", None)
    else:
        f["motor_torque"] = number(float(dt.motor_torque), "N m", f"motor torque T_m on {dt.motor} (the load on "
                                   f"{dt.load} is balanced to it)", "finite")
    f["deadzone_width"] = number(1e-3, "-", "smooth dead-zone width d/s (deadzone='smooth' only)", "width")
    for b in dt.bodies:
        f[f"body.{b.name}.inertia"] = number(float(b.inertia), "kg m^2", f"rotational inertia of {b.name}")
        if b.axes and b.disc is None:
            f[f"body.{b.name}.mass"] = number(float(b.mass), "kg", f"mass of {b.name} on its supports ({b.axes})")
    for c in dt.couplings:
        f[f"coupling.{c.name}.stiffness"] = number(float(c.stiffness), "N m/rad",
                                                   f"torsional stiffness {c.a} - {c.b}", "nonnegative")
        f[f"coupling.{c.name}.damping"] = number(float(c.damping), "N m s/rad",
                                                 f"torsional damping {c.a} - {c.b}", "nonnegative")
    for s in dt.supports:
        body = dt.body(s.body)
        for what, unit in (("stiffness", "N/m"), ("damping", "N s/m")):
            matrix = np.asarray(getattr(s, what))
            for name, (i, j) in _support_names(s, body, what).items():
                value = float(matrix[0, 0] if i < 0 else matrix[i, j])
                kind = "nonnegative" if i == j else "finite"
                where = "isotropic" if i < 0 else f"{AXES[i]}{AXES[j]}" if i != j else AXES[i]
                held = f"pin {what} of {s.body} on {s.carrier}" if s.carrier is not None else f"bearing {what} of {s.body}"
                f[name] = number(value, unit, f"{held} ({where})", kind)
        if s.carrier is not None:
            f[f"support.{s.name}.radius"] = number(float(s.radius), "m", f"radius of {s.body}'s pin on {s.carrier}")
            f[f"support.{s.name}.angle"] = number(float(s.angle), "rad", f"angle of {s.body}'s pin on {s.carrier}, "
                                                  "from +x towards +y", "finite")
    for m in dt.meshes:
        for field, (unit, kind, doc) in MESH_FIELDS.items():
            if field == "damping_ratio" and m.damping_given:
                field, (unit, kind, doc) = "damping", MESH_DAMPING
            called = "half backlash" if field == "backlash" else None
            f[f"mesh.{m.name}.{field}"] = number(float(getattr(m, field)), unit, f"{doc}, {m.pinion} - {m.gear}",
                                                 kind, called=called)
        for field, unit in (("tvms_harmonics", "-"), ("ste_harmonics", "m")):
            f[f"mesh.{m.name}.{field}"] = _table(np.asarray(getattr(m, field)), unit, field, m)
    f["deadzone"] = choice("exact", "backlash dead zone: 'exact' piecewise-linear or 'smooth' (for gradients)",
                           choices=("exact", "smooth"))
    return f


def _table(value: np.ndarray, unit: str, field: str, m: Mesh | None) -> dataclasses.Field:
    if m is None:
        f = harmonics(unit, "the motor's torque against its speed: rows (rpm, N m), linear between them")
    else:
        f = harmonics(unit, f"extra {field.split('_')[0].upper()} harmonics h = 2, 3, ... of {m.name}: rows "
                      "(a_h, b_h)" + (" relative to k_0" if unit == "-" else ""))
    f.default_factory = lambda v=value.reshape(-1, 2).copy(): v.copy()
    return f


def parameter_class(dt: Drivetrain) -> type[DescribedParameters]:
    """The `ParameterSet` class of description `dt`: one field per number, defaults the file's values."""
    fields = _fields(dt)
    namespace = {"__annotations__": {name: float for name in fields}, **fields, "__init__": _keyword_init,
                 "drivetrain_name": dt.name, "meshes": tuple(m.name for m in dt.meshes), "description": dt}
    title = "".join(part.capitalize() for part in dt.name.replace("-", "_").split("_") if part.isidentifier()) or "Own"
    cls = type(f"{title}Parameters", (DescribedParameters,), namespace)
    cls.__doc__ = f"The numbers of the drivetrain {dt.name!r}, by dotted name (`jaxgear.drivetrain.parameters`)."
    return cls


def drivetrain_with(dt: Drivetrain, p: ParameterSet) -> Drivetrain:
    """The description `dt` with the numbers of `p` (a `parameter_class(dt)` instance, traced values allowed)."""
    get = lambda name: getattr(p, name)  # noqa: E731

    def mass(b: Body):
        if b.disc is None:
            return get(f"body.{b.name}.mass") if b.axes else 0.0
        mesh, role = b.disc
        return disc_mass(get(f"body.{b.name}.inertia"), get(f"mesh.{mesh}.{role}_radius"))

    bodies = [Body(b.name, get(f"body.{b.name}.inertia"), mass(b), b.axes, disc=b.disc) for b in dt.bodies]
    couplings = [Coupling(c.name, c.a, c.b, get(f"coupling.{c.name}.stiffness"), get(f"coupling.{c.name}.damping"))
                 for c in dt.couplings]
    supports = []
    for s in dt.supports:
        body = dt.body(s.body)
        matrices = []
        for what in ("stiffness", "damping"):
            matrix = jnp.zeros((3, 3))
            for name, (i, j) in _support_names(s, body, what).items():
                if i < 0:
                    matrix = get(name) * jnp.eye(3)
                else:
                    matrix = matrix.at[i, j].set(get(name)).at[j, i].set(get(name))
            matrices.append(matrix)
        pin = {} if s.carrier is None else dict(carrier=s.carrier, radius=get(f"support.{s.name}.radius"),
                                                angle=get(f"support.{s.name}.angle"))
        supports.append(Support(s.name, s.body, *matrices, **pin))
    meshes = []
    for m in dt.meshes:
        fields = [f for f in (*MESH_FIELDS, "tvms_harmonics", "ste_harmonics") if not (f == "damping_ratio" and
                                                                                       m.damping_given)]
        values = {f: get(f"mesh.{m.name}.{f}") for f in fields}
        if m.damping_given:
            values["damping"] = get(f"mesh.{m.name}.damping")
        meshes.append(Mesh(m.name, m.pinion, m.gear, pinion_teeth=m.pinion_teeth, gear_teeth=m.gear_teeth,
                           side=m.side, hand=m.hand, internal=m.internal, **values))
    road = None if dt.road is None else RoadLoad(**{f: get(f"road_load.{f}") for f in ROAD_FIELDS})
    curve = None if dt.torque_curve is None else get("motor_torque_curve")
    torque = get("motor_torque") if road is None and curve is None else 0.0
    return Drivetrain(dt.name, bodies, couplings, supports, meshes, dt.locks, dt.engagements, motor=dt.motor,
                      load=dt.load, motor_torque=torque, torque_curve=curve, road=road, max_step=dt.max_step)
