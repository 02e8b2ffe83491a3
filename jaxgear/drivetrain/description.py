"""A drivetrain described in a file: TOML tables of bodies, couplings, supports, meshes and engagements.

    name = "single stage"
    motor = "motor"            # the body the motor torque drives
    load = "wheel"             # the body the load torque brakes (balanced to the motor's: a constant speed)
    motor_torque = "250 N m"   # N m, default 0
    max_step = "2 us"          # optional: the largest integration step (default 1 / omega_max)

    [[body]]
    name = "pinion"
    inertia = "2.3e-4 kg m^2"  # numbers in SI, or with a unit of their kind (jaxgear.units)
    mass = "disc"              # kg, or "disc": 2 I / r^2 with r its base radius in its first mesh
    axes = "xyz"               # translations on its support (any subset), "" for none

    [[coupling]]
    name = "input_shaft"
    between = ["motor", "pinion"]
    stiffness = 1e4            # N m/rad
    damping = 10.0             # N m s/rad

    [[support]]
    name = "pinion_bearing"
    body = "pinion"
    stiffness = 3.5e7          # N/m: one number, three (per axis) or a 3 x 3 matrix
    damping = 500.0

    [[mesh]]
    name = "stage"
    pinion = "pinion"
    gear = "wheel"
    teeth = [25, 77]
    radii = ["21.4 mm", "65.8 mm"]   # base radii (or module = "2.5 mm", the normal module)
    pressure_angle = "18.5deg"
    helix_angle = "21.25deg"         # 0 for spur
    side = 1                         # which flank of the line of action drives: +1 or -1
    hand = 1
    stiffness = 4.676e8              # mean mesh stiffness, N/m
    damping_ratio = 0.07

    [[coupling]]                     # a rotation held to the housing (a planetary stage's ring)
    name = "ring_mount"
    between = ["ring", "ground"]
    stiffness = 1e9

    [[support]]                      # a planet on its pin: a bearing to a point of the carrier
    name = "planet_1_pin"
    body = "planet_1"
    carrier = "carrier"
    radius = "62 mm"                 # the pin's distance from the carrier's axis
    angle = "90deg"                  # its angle about that axis, from +x towards +y
    stiffness = 1e8

    [[mesh]]                         # a planet in its ring: angle = the direction from the planet to the ring's centre
    name = "ring_1"
    pinion = "planet_1"
    gear = "ring"
    internal = true
    angle = "270deg"
    ...

    [[engagement]]                   # optional: shift positions
    name = "gear_1"
    locks = [["pinion_1", "sleeve"]] # the second body turns with the first
    idle = ["pinion_2", "gear_2"]    # left out in this position
    max_step = "1 us"                # optional: this position's largest step

A mesh's `angle` (default 0) is the direction of its line of centres, from the pinion's centre to the
gear's; `internal = true` makes the gear a ring with the pinion inside it. A mistake is one
`ParameterError` line naming the component and its field: an unknown body, a duplicate name, a
negative stiffness, a mesh between a body and itself, teeth that are not whole numbers, a radius ratio
the teeth do not give (beyond 2 %), a body joined to nothing, a carrier's pin radius that makes the
train turn at ratios its teeth do not give (beyond 2 %).
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path

import numpy as np

from jaxgear.drivetrain.components import (AXES, GROUND, Body, Coupling, Drivetrain, Engagement, Lock, Mesh, RoadLoad,
                                          Support, disc_mass)
from jaxgear.params import ParameterError, _read_config, config_depth, MAX_CONFIG_DEPTH
from jaxgear.units import UnitError, split_quantity, to_si

__all__ = ["from_toml", "from_dict", "base_radii", "check_geometry", "TABLES"]

# table -> {field: (unit, kind)}; kind: 'positive', 'nonnegative', 'angle', 'name', 'names', ...
TABLES = {
    "body": {"name": ("", "name"), "inertia": ("kg m^2", "positive"), "mass": ("kg", "mass"), "axes": ("", "axes")},
    "coupling": {"name": ("", "name"), "between": ("", "pair"), "stiffness": ("N m/rad", "nonnegative"),
                 "damping": ("N m s/rad", "nonnegative")},
    "support": {"name": ("", "name"), "body": ("", "body"), "stiffness": ("N/m", "matrix"),
                "damping": ("N s/m", "matrix"), "carrier": ("", "body"), "radius": ("m", "positive"),
                "angle": ("rad", "finite")},
    "mesh": {"name": ("", "name"), "pinion": ("", "body"), "gear": ("", "body"), "teeth": ("", "teeth"),
             "radii": ("m", "radii"), "module": ("m", "positive"), "pressure_angle": ("rad", "pressure"), "helix_angle": ("rad", "helix"),
             "side": ("", "sign"), "hand": ("", "sign"), "stiffness": ("N/m", "positive"),
             "damping_ratio": ("-", "nonnegative"), "damping": ("N s/m", "nonnegative"), "backlash": ("m", "positive"), "tvms_ratio": ("-", "ratio"),
             "tvms_phase": ("rad", "finite"), "tvms_harmonics": ("-", "harmonics"), "ste_mean": ("m", "finite"),
             "ste_amplitude": ("m", "nonnegative"), "ste_phase": ("rad", "finite"),
             "ste_harmonics": ("m", "harmonics"), "angle": ("rad", "finite"), "internal": ("", "bool")},
    "engagement": {"name": ("", "name"), "locks": ("", "pairs"), "idle": ("", "bodies"), "max_step": ("s", "positive")},
}
REQUIRED = {"body": ("name", "inertia"), "coupling": ("name", "between", "stiffness"),
            "support": ("name", "body", "stiffness"),
            "mesh": ("name", "pinion", "gear", "teeth", "pressure_angle", "stiffness"),
            "engagement": ("name",)}
# the keys outside the tables: names, the motor torque (N m) and the largest integration step (s)
TOP_LEVEL = ("name", "motor", "load", "motor_torque", "max_step", "road_load")
ROAD_LOAD = {"mass": ("kg", "positive"), "wheel_radius": ("m", "positive"), "rolling_resistance": ("-", "nonnegative"),
             "drag_area": ("m^2", "nonnegative"), "air_density": ("kg/m^3", "nonnegative"), "grade": ("rad", "finite")}
MAX_TEETH = 100_000
RADIUS_RANGE = (1e-6, 1e3)  # m: a base radius outside it is a typo (and spoils the eigen-solve)
RATIO_TOLERANCE = 0.02  # base radii and teeth must give one ratio within 2 % (profile shift changes it a little)


def from_toml(path: str | Path) -> Drivetrain:
    """A `Drivetrain` from a TOML description (the module docstring gives the format)."""
    import tomllib

    path = Path(path)
    text = _read_config(path)
    if config_depth(text) > MAX_CONFIG_DEPTH:
        raise ParameterError(f"drivetrain file '{path}': brackets nested deeper than {MAX_CONFIG_DEPTH}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"drivetrain file '{path}' is not valid TOML: {err}") from None
    return from_dict(data, default_name=path.stem)


def _where(table: str, entry: dict, k: int) -> str:
    name = entry.get("name")
    return f"{table} {name!r}" if isinstance(name, str) else f"{table} #{k + 1}"


def _harmonics(where: str, field: str, raw, unit: str) -> np.ndarray:
    """Rows (a_h, b_h), h = 2, 3, ...: [] for none."""
    if not isinstance(raw, list) or not all(isinstance(r, list) and len(r) == 2 for r in raw):
        raise ParameterError(f"{where}: {field} = {raw!r} must be rows [a_h, b_h] for h = 2, 3, ... ([] for none)")
    return np.array([[_number(where, field, x, unit) for x in row] for row in raw]).reshape(-1, 2)


def _number(where: str, field: str, raw, unit: str, allow_inf: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        raise ParameterError(f"{where}: {field} = {raw!r} is not a number ({unit or 'a pure number'})")
    if isinstance(raw, str):
        number, given = split_quantity(raw)
        if not number:
            raise ParameterError(f"{where}: {field} = {raw!r} is not a number ({unit or 'a pure number'})")
        try:
            value = to_si(number, given, unit) if given else float(number)
        except UnitError as err:
            raise ParameterError(f"{where}: {field} = {raw!r}: {err}") from None
    else:
        try:
            value = float(raw)
        except OverflowError:
            raise ParameterError(f"{where}: {field} = a {len(str(raw))}-digit integer is not allowed: must be finite "
                                 f"({unit})") from None
    if not math.isfinite(value) and not (allow_inf and value == math.inf):
        raise ParameterError(f"{where}: {field} = {raw!r} is not allowed: must be finite ({unit})")
    return value


def _checked(where: str, field: str, value: float, kind: str, unit: str) -> float:
    ok = {"positive": value > 0, "nonnegative": value >= 0, "pressure": 0 < value < math.pi / 2,
          "helix": 0 <= value < math.pi / 2, "ratio": value > 1}.get(kind, True)
    if not ok:
        rule = {"positive": "> 0", "nonnegative": ">= 0", "pressure": "in (0, 90) deg",
                "helix": "in [0, 90) deg", "ratio": "> 1 (inf: a constant stiffness)"}[kind]
        raise ParameterError(f"{where}: {field} = {value:g} {unit} is not allowed: must be {rule}".replace("  ", " "))
    return value


def _entries(data: dict, table: str) -> list[dict]:
    raw = data.get(table, [])
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise ParameterError(f"[[{table}]] must be an array of tables (one [[{table}]] per {table})")
    for k, entry in enumerate(raw):
        where = _where(table, entry, k)
        for field in entry:
            if field not in TABLES[table]:
                hint = difflib.get_close_matches(field, list(TABLES[table]), n=1)
                extra = f" (did you mean '{hint[0]}'?)" if hint else ""
                raise ParameterError(f"{where}: unknown field '{field}'{extra}; a {table} has "
                                     f"{', '.join(TABLES[table])}")
        for field in REQUIRED[table]:
            if field not in entry:
                raise ParameterError(f"{where}: {field} is missing")
        if not isinstance(entry["name"], str) or not entry["name"].strip():
            raise ParameterError(f"{where}: name = {entry['name']!r} must be a non-empty string")
    return raw


def from_dict(data: dict, default_name: str = "drivetrain") -> Drivetrain:
    """A `Drivetrain` from the parsed TOML tables (as `from_toml`)."""
    if not isinstance(data, dict):
        raise ParameterError("a drivetrain description is a table of name, motor, load and [[body]], [[coupling]], "
                             "[[support]], [[mesh]], [[engagement]] tables")
    extra = sorted(set(data) - {*TOP_LEVEL, *TABLES})
    if extra:
        hint = difflib.get_close_matches(extra[0], [*TOP_LEVEL, *TABLES], n=1)
        raise ParameterError(f"unknown table or key '{extra[0]}'" + (f" (did you mean '{hint[0]}'?)" if hint else ""))
    tables = {t: _entries(data, t) for t in TABLES}
    names: dict[str, str] = {}
    for table in ("body", "coupling", "support", "mesh"):
        for k, entry in enumerate(tables[table]):
            if entry["name"] in names:
                raise ParameterError(f"{table} {entry['name']!r}: the name is already a {names[entry['name']]}'s; "
                                     "every component needs its own name")
            names[entry["name"]] = table
    bodies = {e["name"]: e for e in tables["body"]}
    if not bodies:
        raise ParameterError("the description has no [[body]]")
    if GROUND in bodies:
        raise ParameterError(f"body {GROUND!r}: the name is the housing's (a coupling to {GROUND!r} holds a rotation); "
                             "call the body otherwise")

    def body_name(where, field, raw):
        if not isinstance(raw, str) or raw not in bodies:
            hint = difflib.get_close_matches(str(raw), list(bodies), n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise ParameterError(f"{where}: {field} = {raw!r} is not a body{extra}")
        return raw

    def pair(where, field, raw, ground=False):
        if not (isinstance(raw, list) and len(raw) == 2):
            raise ParameterError(f"{where}: {field} = {raw!r} must be two body names, [a, b]")
        if ground and raw.count(GROUND) == 2:
            raise ParameterError(f"{where}: {field} = {raw!r} joins the ground to itself: a coupling joins a body to "
                                 "another body or to the ground")
        if ground and GROUND in raw:  # a rotation held to the housing: [body, ground]
            return body_name(where, field, raw[1] if raw[0] == GROUND else raw[0]), GROUND
        a, b = (body_name(where, field, x) for x in raw)
        if a == b:
            raise ParameterError(f"{where}: {field} joins {a} to itself")
        return a, b

    meshes = []
    first_radius: dict[str, float] = {}
    for k, e in enumerate(tables["mesh"]):
        where = _where("mesh", e, k)
        p, g = body_name(where, "pinion", e["pinion"]), body_name(where, "gear", e["gear"])
        if p == g:
            raise ParameterError(f"{where}: pinion and gear are both {p}: a mesh joins two bodies")
        teeth = e["teeth"]
        if not (isinstance(teeth, list) and len(teeth) == 2 and all(isinstance(z, int) and not isinstance(z, bool)
                                                                      and 1 <= z <= MAX_TEETH for z in teeth)):
            shown = repr(teeth) if len(repr(teeth)) < 80 else repr(teeth)[:76] + "...]"
            raise ParameterError(f"{where}: teeth = {shown} must be two whole numbers >= 1 (at most {MAX_TEETH}), "
                                 "[pinion, gear]")
        defaults = {"backlash": 40e-6, "tvms_ratio": math.inf}
        values = {f: _checked(where, f, _number(where, f, e.get(f, defaults.get(f, 0.0)), TABLES["mesh"][f][0],
                                                allow_inf=f == "tvms_ratio"),
                              TABLES["mesh"][f][1], TABLES["mesh"][f][0])
                  for f in ("pressure_angle", "helix_angle", "stiffness", "damping_ratio", "backlash", "tvms_ratio",
                            "tvms_phase", "ste_mean", "ste_amplitude", "ste_phase", "angle")}
        internal = e.get("internal", False)
        if not isinstance(internal, bool):
            raise ParameterError(f"{where}: internal = {internal!r} is not allowed: must be true (the gear is a ring) "
                                 "or false")
        if internal and teeth[1] <= teeth[0]:
            raise ParameterError(f"{where}: internal = true with teeth {teeth}: the ring (the gear) needs more teeth "
                                 "than the pinion inside it")
        if "damping" in e:
            if "damping_ratio" in e:
                raise ParameterError(f"{where}: damping and damping_ratio both give the mesh damping: give one")
            values["damping"] = _checked(where, "damping", _number(where, "damping", e["damping"], "N s/m"),
                                         "nonnegative", "N s/m")
        if ("radii" in e) == ("module" in e):
            raise ParameterError(f"{where}: give the base radii (radii = [pinion, gear]) or the normal module "
                                 f"(module), {'not both' if 'radii' in e else 'one of them'}")
        if "module" in e:
            m_n = _checked(where, "module", _number(where, "module", e["module"], "m"), "positive", "m")
            r_p, r_g = base_radii(m_n, teeth, values["pressure_angle"], values["helix_angle"])
        else:
            radii = e["radii"]
            if not (isinstance(radii, list) and len(radii) == 2):
                raise ParameterError(f"{where}: radii = {radii!r} must be two base radii, [pinion, gear] (m)")
            r_p, r_g = (_checked(where, "radii", _number(where, "radii", r, "m"), "positive", "m") for r in radii)
        for r in (r_p, r_g):
            if not RADIUS_RANGE[0] <= r <= RADIUS_RANGE[1]:
                raise ParameterError(f"{where}: radii = {r:g} m is not allowed: a base radius is from "
                                     f"{RADIUS_RANGE[0]:g} m to {RADIUS_RANGE[1]:g} m")
        if abs((r_g / r_p) / (teeth[1] / teeth[0]) - 1.0) > RATIO_TOLERANCE:
            raise ParameterError(f"{where}: the radii give a ratio {r_g / r_p:.4g} that the teeth {teeth[1]}/{teeth[0]} = "
                                 f"{teeth[1] / teeth[0]:.4g} do not (beyond {RATIO_TOLERANCE:.0%})")
        signs = {}
        for field in ("side", "hand"):
            v = e.get(field, 1)
            if v not in (1, -1) or isinstance(v, bool):
                raise ParameterError(f"{where}: {field} = {v!r} is not allowed: must be 1 or -1")
            signs[field] = int(v)
        for f in ("tvms_harmonics", "ste_harmonics"):
            values[f] = _harmonics(where, f, e.get(f, []), TABLES["mesh"][f][0])
        meshes.append(Mesh(e["name"], p, g, pinion_teeth=teeth[0], gear_teeth=teeth[1], pinion_radius=r_p,
                           gear_radius=r_g, internal=internal, **values, **signs))
        first_radius.setdefault(p, (r_p, e["name"], "pinion"))
        first_radius.setdefault(g, (r_g, e["name"], "gear"))

    built = []
    for k, e in enumerate(tables["body"]):
        where = _where("body", e, k)
        inertia = _checked(where, "inertia", _number(where, "inertia", e["inertia"], "kg m^2"), "positive", "kg m^2")
        axes = e.get("axes", "")
        if not isinstance(axes, str) or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
            raise ParameterError(f"{where}: axes = {axes!r} is not allowed: a subset of \"xyz\", each once")
        mass, disc = e.get("mass", 0.0), None
        if mass == "disc":
            if e["name"] not in first_radius:
                raise ParameterError(f"{where}: mass = \"disc\" needs the body's base radius, from a mesh; it has none")
            radius, *disc = first_radius[e["name"]]
            mass = disc_mass(inertia, radius)
        else:
            mass = _checked(where, "mass", _number(where, "mass", mass, "kg"), "nonnegative", "kg")
        if axes and mass <= 0:
            raise ParameterError(f"{where}: axes = {axes!r} with mass = {mass:g} kg: a body that translates needs a "
                                 "mass > 0 (or no axes)")
        built.append(Body(e["name"], inertia, mass, axes, disc=disc))

    couplings = []
    for k, e in enumerate(tables["coupling"]):
        where = _where("coupling", e, k)
        a, b = pair(where, "between", e["between"], ground=True)
        k_, c_ = (_checked(where, f, _number(where, f, e.get(f, 0.0), TABLES["coupling"][f][0]), "nonnegative",
                           TABLES["coupling"][f][0]) for f in ("stiffness", "damping"))
        couplings.append(Coupling(e["name"], a, b, k_, c_))

    supports = []
    for k, e in enumerate(tables["support"]):
        where = _where("support", e, k)
        b = body_name(where, "body", e["body"])
        if not bodies[b].get("axes"):
            raise ParameterError(f"{where}: body {b} has no translations (axes) for a support to hold")
        mats = {}
        for f in ("stiffness", "damping"):
            raw = e.get(f, 0.0)
            flat = np.asarray(raw, dtype=object).reshape(-1) if isinstance(raw, list) else [raw]
            vals = np.array([_number(where, f, x, TABLES["support"][f][0]) for x in flat])
            own = bodies[b]["axes"]
            if vals.size == len(own) and vals.size not in (1, 3):  # one per axis of the body's own
                per_axis = np.zeros(3)
                per_axis[[AXES.index(a) for a in own]] = vals
                vals = per_axis
            if vals.size not in (1, 3, 9):
                raise ParameterError(f"{where}: {f} has {vals.size} numbers: give 1 (isotropic), one per axis of "
                                     f"{b} ({own}), 3 (x, y, z) or 9 (a 3 x 3 matrix)")
            full = np.diag(np.broadcast_to(vals, 3)) if vals.size in (1, 3) else vals.reshape(3, 3)
            if not np.allclose(full, full.T, rtol=1e-12, atol=0):
                raise ParameterError(f"{where}: {f} is not a symmetric matrix")
            if np.linalg.eigvalsh(full).min() < -1e-12 * max(1.0, np.abs(full).max()):
                raise ParameterError(f"{where}: {f} has a negative direction: it must be positive semi-definite")
            mats[f] = full
        pin = {}
        if "carrier" in e:
            pin["carrier"] = body_name(where, "carrier", e["carrier"])
            if pin["carrier"] == b:
                raise ParameterError(f"{where}: carrier = {b!r} is the body itself: a pin joins a body to another")
            if "radius" not in e:
                raise ParameterError(f"{where}: radius is missing: the pin's distance from {pin['carrier']}'s axis (m)")
            for f in ("radius", "angle"):
                unit, kind = TABLES["support"][f]
                pin[f] = _checked(where, f, _number(where, f, e.get(f, 0.0), unit), kind, unit)
        elif "radius" in e or "angle" in e:
            raise ParameterError(f"{where}: {'radius' if 'radius' in e else 'angle'} places a pin on a carrier: give "
                                 "carrier = the body it rides on, or drop it (a bearing to the ground)")
        supports.append(Support(e["name"], b, mats["stiffness"], mats["damping"], **pin))

    motor = body_name("the description", "motor", data.get("motor"))
    load = body_name("the description", "load", data.get("load"))
    if motor == load:
        raise ParameterError(f"the description: load = {load!r} is the motor too: the load brakes another body")
    top = "the description"
    raw_torque = data.get("motor_torque", 0.0)
    torque_curve = road = None
    if "road_load" in data and "motor_torque" in data:
        raise ParameterError("the description: motor_torque and [road_load] both set the motor torque: give one "
                             "(the road load sets it to what the road needs at each speed)")
    if isinstance(raw_torque, list):
        torque_curve = _torque_curve(raw_torque)
        motor_torque = 0.0
    else:
        motor_torque = _checked(top, "motor_torque", _number(top, "motor_torque", raw_torque, "N m"), "finite", "N m")
    if "road_load" in data:
        road = _road_load(data["road_load"])
    max_step = data.get("max_step")
    if max_step is not None:
        max_step = _checked(top, "max_step", _number(top, "max_step", max_step, "s"), "positive", "s")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise ParameterError(f"the description: name = {name!r} must be a string")

    engagements = []
    for k, e in enumerate(tables["engagement"]):
        where = _where("engagement", e, k)
        if any(other.name == e["name"] for other in engagements):
            raise ParameterError(f"{where}: the name is already an engagement's; every engagement needs its own name")
        locks = e.get("locks", [])
        if not isinstance(locks, list):
            raise ParameterError(f"{where}: locks = {locks!r} must be a list of [a, b] pairs")
        idle = e.get("idle", [])
        if not isinstance(idle, list):
            raise ParameterError(f"{where}: idle = {idle!r} must be a list of body names")
        pairs = [pair(where, "locks", x) for x in locks]
        group = {b: b for b in bodies}

        def root(b):
            while group[b] != b:
                b = group[b]
            return b

        followers = {}
        for a, b in pairs:
            if b in followers:
                raise ParameterError(f"{where}: locks [{a}, {b}]: {b} already turns with {followers[b]}; lock each "
                                     "body to one other")
            if root(a) == root(b):
                raise ParameterError(f"{where}: locks [{a}, {b}] closes a loop of locks: {b} already turns with {a}")
            followers[b] = a
            group[root(b)] = root(a)
        idle_names = [body_name(where, "idle", x) for x in idle]
        for x in idle_names:
            if idle_names.count(x) > 1:
                raise ParameterError(f"{where}: idle names {x} twice")
            if x in (motor, load):
                raise ParameterError(f"{where}: idle = {x!r} is the {'motor' if x == motor else 'load'}: it turns in "
                                     "every engagement")
            if any(x in p for p in pairs):
                raise ParameterError(f"{where}: idle = {x!r} is also locked in this engagement")
        step = e.get("max_step")
        if step is not None:
            step = _checked(where, "max_step", _number(where, "max_step", step, "s"), "positive", "s")
        engagements.append(Engagement(e["name"], tuple(Lock(a, b) for a, b in pairs), tuple(idle_names), step))

    dt = Drivetrain(name, built, couplings, supports, meshes, engagements=engagements, motor=motor, load=load,
                    motor_torque=motor_torque, torque_curve=torque_curve, road=road, max_step=max_step)
    _check_connected(dt)
    check_geometry(dt)
    return dt


def base_radii(module, teeth, pressure_angle, helix_angle) -> tuple[float, float]:
    """Base radii (m) of a pair from its normal module m_n (m), teeth, normal pressure angle and helix angle (rad):
    r_b = m_n z cos(phi_t) / (2 cos(beta)), tan(phi_t) = tan(phi_n) / cos(beta)."""
    transverse = math.atan(math.tan(pressure_angle) / math.cos(helix_angle))
    return tuple(module * z * math.cos(transverse) / (2.0 * math.cos(helix_angle)) for z in teeth)


def _torque_curve(raw) -> np.ndarray:
    """A motor's torque against its speed: rows [rpm, N m], at least two, speeds > 0 and increasing."""
    where = "the description: motor_torque"
    if not (len(raw) >= 2 and all(isinstance(r, list) and len(r) == 2 for r in raw)):
        raise ParameterError(f"{where} = {str(raw)[:60]} must be one torque (N m) or a torque curve of rows "
                             "[rpm, N m], at least two")
    rows = np.array([[_number(where, "rpm", r[0], "rev/min"), _number(where, "torque", r[1], "N m")] for r in raw])
    if not (rows[0, 0] > 0 and np.all(np.diff(rows[:, 0]) > 0)):
        raise ParameterError(f"{where}: the curve's speeds must be > 0 and increasing, row by row (rpm)")
    return rows


def _road_load(raw) -> RoadLoad:
    """The [road_load] table: mass, wheel_radius, rolling_resistance, drag_area, air_density (1.2), grade (0)."""
    where = "road_load"
    if not isinstance(raw, dict):
        raise ParameterError("[road_load] must be a table: mass, wheel_radius, rolling_resistance, drag_area, "
                             "air_density, grade")
    for field in raw:
        if field not in ROAD_LOAD:
            hint = difflib.get_close_matches(field, list(ROAD_LOAD), n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise ParameterError(f"{where}: unknown field '{field}'{extra}; it has {', '.join(ROAD_LOAD)}")
    for field in ("mass", "wheel_radius"):
        if field not in raw:
            raise ParameterError(f"{where}: {field} is missing")
    defaults = {"rolling_resistance": 0.0, "drag_area": 0.0, "air_density": 1.2, "grade": 0.0}
    values = {f: _checked(where, f, _number(where, f, raw.get(f, defaults.get(f)), unit), kind, unit)
              for f, (unit, kind) in ROAD_LOAD.items()}
    return RoadLoad(**values)


def _check_stiff(dt: Drivetrain) -> None:
    """One rigid mode and no other: a coordinate with neither inertia nor stiffness is named, and how to mend it."""
    from jaxgear.drivetrain import assembly, modes

    lay = assembly.Layout(dt)
    try:
        w, V, m = modes.mass_scaled_modes(dt, lay)
        # rounding leaves the null eigenvalues at ~eps |K/M|; a soft mode of a real train (a vehicle on its tyre,
        # omega^2 ~ 100) stands 1e9 above that
        free = V[:, w < 1e-13 * max(w.max(), 1e-300)]
        if free.shape[1] <= 1:
            return
        rho = np.sqrt(m) * np.asarray(assembly.rigid_mode(dt, lay))
        if not np.isfinite(rho).all():  # a planetary train with two free rotations: no one rigid rotation to solve
            raise _turns_two_ways(dt, f" ({free.shape[1]} free rotations)")
        rho /= np.linalg.norm(rho)
        other = free - np.outer(rho, rho @ free)  # the null directions beside the rigid rotation
        u, _, _ = np.linalg.svd(other, full_matrices=False)
    except np.linalg.LinAlgError:
        raise ParameterError(f"drivetrain {dt.name!r}: its stiffness over its inertia has no eigen-decomposition: "
                             "a value is out of range") from None
    share = u[:, 0] ** 2  # each coordinate's share of the free motion's kinetic energy
    translation = np.array(["theta" not in c for c in lay.coordinates])
    share = np.where(translation, share * (1 + 1e-9), share)  # a tie names the translation
    worst = lay.coordinates[int(np.argmax(share))]
    body, _, coordinate = worst.partition(".")
    mend = ("give its support a stiffness along " + coordinate + f", or drop {coordinate} from its axes"
            if coordinate != "theta" else "join it to the train by a coupling or a mesh, or hold it to the housing "
            "(a coupling to \"ground\" with a stiffness)")
    where = f" ({dt.name})" if "(" in dt.name else ""
    raise ParameterError(f"body {body!r}{where}: {worst} has no stiffness: {mend} (the train has "
                         f"{free.shape[1] - 1} free motion(s) beside its rigid rotation)")


def check_geometry(dt: Drivetrain) -> None:
    """`_check_stiff` and `_check_kinematics` of every engagement of `dt` (its numbers concrete): what a description
    is held to, also after `--set` or `--param` changed its numbers."""
    for variant in [dt.engage(e.name) for e in dt.engagements] or [dt]:
        _check_stiff(variant)
        _check_kinematics(variant)


def _turns_two_ways(dt: Drivetrain, count: str = "") -> ParameterError:
    return ParameterError(f"drivetrain {dt.name!r}: it turns in more than one way{count}: hold one more member to the "
                          "housing (a coupling to \"ground\", e.g. a planetary stage's ring) or join it to the load")


def _check_kinematics(dt: Drivetrain) -> None:
    """A planetary train turns as one: its rigid rotation finite, deflecting no spring, and by its radii (the
    equations' own) within 2 % of its teeth's."""
    from jaxgear.drivetrain import assembly

    if assembly.fixed_axes(dt):
        return  # each mesh's radius ratio is checked against its teeth already
    lay = assembly.Layout(dt)
    radii = np.asarray(assembly.rigid_mode(dt, lay))
    teeth = np.asarray(assembly.rigid_mode(dt, lay, by="teeth"))
    where = f" ({dt.name})" if "(" in dt.name else ""
    if not (np.isfinite(radii).all() and np.isfinite(teeth).all()):
        raise _turns_two_ways(dt)
    scale = np.abs(radii).max()
    strain = {}  # what each component would deflect in the rigid rotation, relative to the motion itself
    for mesh, g in zip(dt.meshes, np.asarray(assembly.mesh_gradients(dt, lay))):
        strain[f"mesh {mesh.name!r} would slip"] = abs(g @ radii) / (np.abs(g) @ np.abs(radii) + 1e-300)
    for c in dt.couplings:
        twist = abs(assembly.coupling_incidence(c, lay) @ radii) / scale
        strain[f"coupling {c.name!r} " + ("holds its member still" if c.b == GROUND else "would twist")] = twist
    for sup in dt.supports:
        if sup.carrier is not None:
            moved = np.abs(np.asarray(assembly.support_incidence(dt, sup, lay)) @ radii).max()
            strain[f"pin {sup.name!r} would deflect"] = moved / (float(sup.radius) * scale + 1e-300)
    what, most = max(strain.items(), key=lambda kv: kv[1])
    if most > 1e-9:
        raise ParameterError(f"drivetrain {dt.name!r}{where} cannot turn as one: {what}; check the meshes' angles, the "
                             "pins' radius and angle, which members are held to the ground and which gears are "
                             "internal (a pin's position error is its meshes' ste_mean)")
    worst, body = 0.0, None
    for name, i in lay.rotation.items():
        off = abs(radii[i] - teeth[i]) / max(abs(teeth[i]), 1e-3)
        if off > worst:
            worst, body = off, name
    if worst > RATIO_TOLERANCE:
        i = lay.rotation[body]
        raise ParameterError(f"body {body!r}{where}: the base radii turn it {radii[i]:.5g} times the motor, the teeth "
                             f"{teeth[i]:.5g} times (beyond {RATIO_TOLERANCE:.0%}); check the pins' radius: with "
                             "these radii it is (r_sun + r_planet) / cos(pressure angle)")


def _check_connected(dt: Drivetrain) -> None:
    """Every body reached from the motor through couplings, meshes, pins or locks (of any engagement)."""
    links: dict[str, set] = {b.name: set() for b in dt.bodies}
    for c in dt.couplings:
        if c.b == GROUND:
            continue
        links[c.a].add(c.b)
        links[c.b].add(c.a)
    for m in dt.meshes:
        links[m.pinion].add(m.gear)
        links[m.gear].add(m.pinion)
    for s in dt.supports:  # a planet's pin turns its carrier
        if s.carrier is not None:
            links[s.body].add(s.carrier)
            links[s.carrier].add(s.body)
    for e in dt.engagements:
        for lock in e.locks:
            links[lock.a].add(lock.b)
            links[lock.b].add(lock.a)
    seen, todo = {dt.motor}, [dt.motor]
    while todo:
        for nb in links[todo.pop()]:
            if nb not in seen:
                seen.add(nb)
                todo.append(nb)
    alone = [b.name for b in dt.bodies if b.name not in seen]
    if alone:
        raise ParameterError(f"body {alone[0]!r} is connected to nothing the motor drives: join it by a coupling, "
                             "a mesh, a pin or a lock")
