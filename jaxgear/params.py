"""Parameters of the two-speed transmission: one pytree of float64 leaves.

Every numeric field is a JAX leaf, so a `Params` can be vmapped over (a batch of
support stiffnesses, say) and differentiated. Discrete choices (teeth counts,
model options) are static fields: changing one recompiles.

Defaults are the paper's Tables 1-2 with the specification's (docs/model.md) resolutions (Sec. 4, 9):
masses from m = 2 I / r^2, mesh damping from a damping ratio zeta = 0.07,
the load torque balanced to the motor torque so the nominal speed is constant.

Stage suffixes: `_1` first-gear pair (p1 -> g1), `_2` second-gear pair
(p2 -> g2), `_0` final drive (p0 on the intermediate shaft -> g0 on the
differential). All quantities are SI (m, kg, s, rad, N, N m).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

import equinox as eqx
import numpy as np

from jaxgear.errors import ParameterError
from jaxgear.units import UnitError, split_quantity, to_si

__all__ = ["Params", "ParameterSet", "ParameterError", "FIELD_INFO", "field_info", "number", "choice",
           "harmonics", "attribute_value", "check_integer"]


# Allowed ranges: (test, human-readable description).
_RANGES = {
    "positive": (lambda v: np.all(v > 0), "> 0"),
    "nonnegative": (lambda v: np.all(v >= 0), ">= 0"),
    "finite": (lambda v: True, "any finite value"),
    "ratio": (lambda v: np.all(v > 1), "> 1 (inf for constant stiffness)"),
    "angle": (lambda v: np.all((v >= 0) & (v < math.pi / 2)), "in [0, pi/2) rad"),
    "width": (lambda v: np.all((v > 0) & (v <= 1)), "in (0, 1]"),
}
_CHOICES = {
    "mass_model": ("inertia", "steel"),
    "mesh_damping_model": ("ratio", "table_x1000", "table_literal"),
    "mesh_inertia": ("pinion", "pinion+sleeve"),
    "deadzone": ("exact", "smooth"),
    "load_torque_model": ("balanced", "given"),
    "gate_damping": (False, True),
    "ste_rate_damping": (True, False),
    "ste_meshes": ("all", "gear-ratio"),
    "mesh_frequency_model": ("angular", "eq3_literal"),
}


def number(default, unit, doc, kind="positive", called=None):
    """A numeric parameter field (a JAX leaf) with its unit, meaning and allowed range `kind`.

    `called`: what messages call the field beside its name, where the name alone misleads
    (`backlash` is the half backlash: "backlash (the half backlash)").
    """
    meta = dict(unit=unit, doc=doc, kind=kind)
    if called is not None:
        meta["called"] = called
    return eqx.field(default=default, metadata=meta)


def _saying_what_it_is(field: dataclasses.Field, err: ParameterError) -> ParameterError:
    """`err` with what the field is called appended, where that is declared ("[backlash is the half backlash]")."""
    called = field.metadata.get("called")
    return ParameterError(f"{err} [{field.name} is the {called}]") if called else err


def choice(default, doc, unit="-", choices=None):
    """A static (discrete) parameter field: an integer >= 1, a bool, or one of `choices`."""
    meta = dict(unit=unit, doc=doc, kind="static")
    if choices is not None:
        meta["choices"] = tuple(choices)
    return eqx.field(default=default, static=True, metadata=meta)


def _as_table(value):
    """Nested lists of coefficients as a NumPy array (arrays and traced values as they are)."""
    return np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else value


def harmonics(unit, doc, width=2):
    """An array parameter of Fourier coefficients, rows of `width` values."""
    return eqx.field(
        default_factory=lambda: np.zeros((0, width)),
        converter=_as_table,
        metadata=dict(unit=unit, doc=doc, kind="harmonics", width=width),
    )


_num, _static, _harmonics = number, choice, harmonics


_DEG = math.pi / 180.0


class ParameterSet(eqx.Module):
    """Base of every model's parameters: validation on construction, dict/TOML I/O, `replace`.

    Subclasses declare fields with `number`, `choice` and `harmonics`; the metadata
    (unit, meaning, allowed range) drives validation, the CLI and the docs.
    """

    def __check_init__(self):
        _validate(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any], base: "ParameterSet | None" = None):
        """Build from a flat mapping of field names to text-file values: numbers, or strings such as '21.25deg'.

        Strict, as for a TOML file or `--set`: unknown names are refused with the nearest valid
        one, a number must be one number (not a list, not a boolean), an integer field takes
        an integer, a choice one of its choices. (Arrays of values are for Python: `Params(...)`.)
        """
        base = cls() if base is None else base
        if not isinstance(values, dict):
            raise ParameterError(f"parameters must be a table of name = value, got {type(values).__name__}")
        known = {f.name: f for f in dataclasses.fields(cls)}
        updates = {}
        for key, raw in values.items():
            if key not in known:
                hint = difflib.get_close_matches(key, list(known), n=1)
                extra = f" (did you mean '{hint[0]}'?)" if hint else ""
                raise ParameterError(f"unknown parameter '{key}'{extra}; `jaxgear params` lists them all")
            try:
                updates[key] = _parse_value(known[key], raw)
            except ParameterError as err:
                raise _saying_what_it_is(known[key], err) from None
        updates = cls._implied(updates)
        kwargs = {f.name: getattr(base, f.name) for f in dataclasses.fields(cls)}
        kwargs.update(updates)
        return cls(**kwargs)

    @classmethod
    def _implied(cls, updates: dict) -> dict:
        return updates

    @classmethod
    def from_toml(cls, path: str | Path):
        """Load from a TOML file holding one `[parameters]` table of `name = value` pairs (what `toml()` writes).

        Refused in one line: a missing, unreadable, non-regular or oversized (> 1 MiB) file,
        invalid TOML, keys outside the `[parameters]` table, any other table, and every value
        `from_dict` refuses.
        """
        path = Path(path)
        text = _read_config(path)
        depth = config_depth(text)
        if depth > MAX_CONFIG_DEPTH:
            raise ParameterError(f"config file '{path}': brackets nested {depth} deep, more than the {MAX_CONFIG_DEPTH} "
                                 "any parameter file needs: a parameter file is a list of name = value")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ParameterError(f"config file '{path}' is not valid TOML: {err}") from None
        return cls.from_dict(_parameters_table(data, path))

    def to_dict(self) -> dict[str, Any]:
        """Flat mapping of every field to a plain Python value (floats, ints, strings, lists)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("kind") == "static":
                out[f.name] = v
            else:
                arr = np.asarray(v, dtype=float)
                out[f.name] = arr.tolist() if arr.ndim else float(arr)
        return out

    def toml(self) -> str:
        """Every field as TOML text (one `[parameters]` table) that `from_toml` reads back exactly."""
        import tomli_w

        return "# jaxgear parameters (SI units)\n" + tomli_w.dumps({"parameters": self.to_dict()})

    def to_toml(self, path: str | Path) -> None:
        """Write `toml()` to `path` (the command line writes it through `jaxgear.io.files` instead)."""
        Path(path).write_text(self.toml())

    def replace(self, **changes):
        """A copy with some fields changed (validated like any construction)."""
        return dataclasses.replace(self, **changes)

    def attributes(self, prefix: str = "param_") -> dict[str, Any]:
        """Every field as a netCDF attribute `<prefix><name>` (booleans as 0/1, tables as text), with its unit."""
        out = {}
        units = field_info(type(self))
        for name, value in self.to_dict().items():
            out[prefix + name] = attribute_value(value)
            out[prefix + name + "_units"] = units[name]["unit"]
        return out


MAX_INTEGER = 10**12  # a count above this is a typo (and overflows the int64 loop counters beyond 9.2e18)


def check_integer(name: str, value, minimum: int | None = 0, maximum: int | None = None) -> int:
    """`value` as an int if it is a whole number in [minimum, maximum], else a one-line `ParameterError`.

    For counts (periods, steps, members, ...) given in Python or on the command line: 2.5
    periods, True or '3' are refused rather than rounded or misread.
    """
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok and isinstance(value, (float, np.floating)) and np.isfinite(value) and float(value).is_integer():
        value, ok = int(value), True
    maximum = MAX_INTEGER if maximum is None else min(maximum, MAX_INTEGER)
    bounds = (f">= {minimum}" if minimum is not None else "") + (
        f"{' and ' if minimum is not None else ''}<= {maximum}" if maximum is not None else "")
    if not ok:
        raise ParameterError(f"{name} = {value!r} is not allowed: must be a whole number{' ' + bounds if bounds else ''}")
    value = int(value)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ParameterError(f"{name} = {value} is not allowed: must be {bounds}")
    return value


def attribute_value(value):
    """A value netCDF can hold as an attribute: booleans as 0/1, lists as text, None as 'none'."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (list, tuple)):
        return str(value)
    if value is None:
        return "none"
    return value


class Params(ParameterSet):
    """Physical parameters of the 20-DOF two-speed helical-gear transmission.

    Construct with keywords (`Params(bearing_stiffness=1e8)`), from a TOML file
    (`Params.from_toml(path)`) or a mapping (`Params.from_dict(d)`); every
    construction is validated and raises `ParameterError` with a one-line message
    naming the field, its value, its unit and the allowed range.
    """

    # --- torsional chain -------------------------------------------------
    motor_inertia: float = _num(0.04, "kg m^2", "motor rotor inertia I_m")
    sleeve_inertia: float = _num(0.0113, "kg m^2", "synchronizer sleeve/hub inertia I_s")
    hub_inertia: float = _num(1.398, "kg m^2", "wheel hubs (both sides lumped) inertia I_h")
    vehicle_inertia: float = _num(135.120, "kg m^2", "vehicle + tyres equivalent inertia I_v")
    motor_shaft_stiffness: float = _num(1.0e4, "N m/rad", "motor shaft torsional stiffness K_0")
    synchronizer_stiffness: float = _num(1920.8, "N m/rad", "synchronizer torsional stiffness K_s (in parallel with K_0)")
    motor_shaft_damping: float = _num(10.0, "N m s/rad", "motor shaft torsional damping C_0", "nonnegative")
    motor_damping: float = _num(0.0015, "N m s/rad", "motor damping C_m (Table 1), relative, in parallel with C_0", "nonnegative")
    intermediate_shaft_stiffness: float = _num(3.3134e7, "N m/rad", "intermediate shaft torsional stiffness K_1n (g_n to p0)")
    intermediate_shaft_damping: float = _num(2.0916, "N m s/rad", "intermediate shaft torsional damping C_1n", "nonnegative")
    half_shaft_stiffness: float = _num(3.0e4, "N m/rad", "half-shaft torsional stiffness K_2 (g0 to hub)")
    half_shaft_damping: float = _num(10.0, "N m s/rad", "half-shaft torsional damping C_2", "nonnegative")
    differential_damping: float = _num(0.01, "N m s/rad", "differential damping C_t, relative, in parallel with C_2", "nonnegative")
    tyre_stiffness: float = _num(1.36e4, "N m/rad", "tyre torsional stiffness K_3 (hub to vehicle)")
    tyre_damping: float = _num(100.0, "N m s/rad", "tyre torsional damping C_3", "nonnegative")

    # --- gears: inertia, base radius, teeth, face width --------------------
    pinion_inertia_1: float = _num(7.619e-5, "kg m^2", "first-gear pinion p1 inertia")
    gear_inertia_1: float = _num(0.006, "kg m^2", "first-gear wheel g1 inertia")
    pinion_inertia_2: float = _num(0.009, "kg m^2", "second-gear pinion p2 inertia")
    gear_inertia_2: float = _num(8.711e-5, "kg m^2", "second-gear wheel g2 inertia")
    pinion_inertia_0: float = _num(1.372e-4, "kg m^2", "final-drive pinion p0 inertia")
    gear_inertia_0: float = _num(0.036, "kg m^2", "final-drive gear g0 inertia")
    pinion_radius_1: float = _num(0.0214, "m", "p1 base radius")
    gear_radius_1: float = _num(0.0658, "m", "g1 base radius")
    pinion_radius_2: float = _num(0.0861, "m", "p2 base radius")
    gear_radius_2: float = _num(0.0340, "m", "g2 base radius")
    pinion_radius_0: float = _num(0.0306, "m", "p0 base radius")
    gear_radius_0: float = _num(0.0960, "m", "g0 base radius")
    face_width_pinion_1: float = _num(0.0225, "m", "p1 face width (mass_model='steel' only)")
    face_width_gear_1: float = _num(0.021, "m", "g1 face width (mass_model='steel' only)")
    face_width_pinion_2: float = _num(0.0235, "m", "p2 face width (mass_model='steel' only)")
    face_width_gear_2: float = _num(0.022, "m", "g2 face width (mass_model='steel' only)")
    face_width_pinion_0: float = _num(0.030, "m", "p0 face width (mass_model='steel' only)")
    face_width_gear_0: float = _num(0.028, "m", "g0 face width (mass_model='steel' only)")
    density: float = _num(7850.0, "kg/m^3", "gear material density (mass_model='steel' only)")
    helix_angle_1: float = _num(21.25 * _DEG, "rad", "first-gear helix angle beta_1", "angle")
    helix_angle_2: float = _num(21.25 * _DEG, "rad", "second-gear helix angle beta_2", "angle")
    helix_angle_0: float = _num(16.65 * _DEG, "rad", "final-drive helix angle beta_0", "angle")
    pressure_angle_1: float = _num(18.5 * _DEG, "rad", "first-gear normal pressure angle phi_1", "angle")
    pressure_angle_2: float = _num(18.5 * _DEG, "rad", "second-gear normal pressure angle phi_2", "angle")
    pressure_angle_0: float = _num(16.5 * _DEG, "rad", "final-drive normal pressure angle phi_0", "angle")

    # --- meshes ------------------------------------------------------------
    mesh_stiffness_1: float = _num(4.676e8, "N/m", "first-gear mean mesh stiffness k_01")
    mesh_stiffness_2: float = _num(5.256e8, "N/m", "second-gear mean mesh stiffness k_02")
    mesh_stiffness_0: float = _num(6.623e8, "N/m", "final-drive mean mesh stiffness k_00")
    tvms_ratio: float = _num(10.0, "-", "TVMS ratio R_k = k0/A_k of the fundamental, all meshes", "ratio")
    tvms_phase: float = _num(0.0, "rad", "phase of the TVMS fundamental", "finite")
    tvms_harmonics: np.ndarray = _harmonics("-", "extra TVMS harmonics h = 2, 3, ...: rows (a_h, b_h) relative to k0")
    ste_amplitude: float = _num(20e-6, "m", "static transmission error amplitude E_j, all meshes", "nonnegative")
    ste_mean: float = _num(0.0, "m", "mean static transmission error e_0j", "finite")
    ste_phase: float = _num(0.0, "rad", "phase of the STE fundamental", "finite")
    ste_harmonics: np.ndarray = _harmonics("m", "extra STE harmonics h = 2, 3, ...: rows (a_h, b_h)")
    backlash: float = _num(40e-6, "m", "half backlash s_j (dead zone |x| <= s; the whole tooth clearance is 2 s), "
                           "all meshes", called="half backlash")
    mesh_damping_ratio: float = _num(0.07, "-", "mesh damping ratio zeta: c_mj = 2 zeta sqrt(k_0j m_ej)", "nonnegative")
    deadzone_width: float = _num(1e-3, "-", "smooth dead-zone width d/s (deadzone='smooth' only)", "width")

    # --- supports ----------------------------------------------------------
    bearing_stiffness: float = _num(3.5e7, "N/m", "bearing support stiffness k_ijv, x/y/z of all four gears")
    bearing_damping: float = _num(500.0, "N s/m", "bearing support damping c_ijv, x/y/z of all four gears", "nonnegative")

    # --- synchronizer (shift transients only; docs/model.md, specification S1.3) -------------
    cone_friction: float = _num(0.3, "-", "synchronizer cone friction coefficient mu_D")
    cone_radius: float = _num(0.0475, "m", "synchronizer mean cone radius R_c")
    cone_angle: float = _num(7.0 * _DEG, "rad", "synchronizer cone half-angle alpha_c", "angle")
    axial_load: float = _num(350.0, "N", "shift-fork axial load P on the engaging cone")
    slip_width: float = _num(0.1, "rad/s", "slip speed w_eps of the tanh friction law T_S = T_max tanh(slip/w_eps)")
    lock_speed: float = _num(1.0, "rad/s", "slip speed below which the sleeve locks (dog teeth engage)")

    # --- loads -------------------------------------------------------------
    motor_torque: float = _num(250.0, "N m", "motor torque T_m", "finite")
    load_torque: float = _num(254.702, "N m", "road load torque at the wheel T_load (load_torque_model='given')", "finite")

    # --- discrete choices (static) ----------------------------------------
    pinion_teeth_1: int = _static(25, "p1 teeth z_p1")
    gear_teeth_1: int = _static(77, "g1 teeth z_g1")
    pinion_teeth_2: int = _static(86, "p2 teeth z_p2")
    gear_teeth_2: int = _static(34, "g2 teeth z_g2")
    pinion_teeth_0: int = _static(29, "p0 teeth z_p0")
    gear_teeth_0: int = _static(91, "g0 teeth z_g0")
    mass_model: str = _static("inertia", "gear masses: 'inertia' m = 2I/r^2, or 'steel' solid discs rho pi r^2 b")
    mesh_damping_model: str = _static("ratio", "'ratio' (zeta), 'table_x1000' (Table 1 read as N s/mm) or 'table_literal'")
    mesh_inertia: str = _static("pinion", "inertia of p_n in m_e: 'pinion' or 'pinion+sleeve' (Appendix)")
    gate_damping: bool = _static(False, "apply mesh damping only while teeth are in contact")
    ste_rate_damping: bool = _static(True, "mesh damping on xdot_m = G qdot - edot (True) or on G qdot alone (False)")
    ste_meshes: str = _static("all", "meshes carrying the STE: 'all' or 'gear-ratio' (none on the final drive)")
    mesh_frequency_model: str = _static("angular", "'angular' w_h = 2 pi z N/60 (the specification, docs/model.md) or 'eq3_literal' "
                                        "w_h = z N/60 rad/s (the paper's Eq. 3)")
    deadzone: str = _static("exact", "backlash dead zone: 'exact' piecewise-linear or 'smooth' (for gradients)")
    load_torque_model: str = _static("balanced", "'balanced' T_load = T_m/rho_v (constant speed) or 'given'")

    @classmethod
    def _implied(cls, updates: dict) -> dict:
        # Giving a load torque means using it.
        if "load_torque" in updates and "load_torque_model" not in updates:
            updates = dict(updates, load_torque_model="given")
        return updates


MAX_TEETH = 100_000  # integer parameters (teeth counts): beyond this a value is a typo, and overflows int32 arithmetic
MAX_CONFIG_BYTES = 1 << 20  # a parameter file is a few kB; anything larger is not one


MAX_CONFIG_DEPTH = 8  # brackets and braces nested in a parameter file: a name = [list of numbers] needs 2


def config_depth(text: str) -> int:
    """The deepest nesting of [ ] and { } in TOML text, strings and comments skipped: counted without parsing,
    so that a file nested without limit is refused before Python's recursive parser meets it."""
    depth = deepest = i = 0
    n = len(text)
    while i < n:
        c = text[i]
        if c == "#":
            i = text.find("\n", i)
            i = n if i < 0 else i
        elif text.startswith('"""', i) or text.startswith("'''", i):
            quote, i = text[i], i + 3
            while i < n and not text.startswith(quote * 3, i):
                i += 2 if quote == '"' and text[i] == "\\" else 1  # a basic string's escapes; a literal has none
            i += 3
            while i < n and text[i] == quote:  # up to two quotes of the string's own before its end
                i += 1
            i -= 1
        elif c == '"':
            i += 1
            while i < n and text[i] not in '"\n':
                i += 2 if text[i] == "\\" else 1
        elif c == "'":
            end = text.find("'", i + 1)
            i = n if end < 0 else end
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
        i += 1
    return deepest


def _read_config(path: Path) -> str:
    """The text of a config file, refused in one line before anything large or endless is read."""
    if not path.exists():
        raise ParameterError(f"config file '{path}' not found")
    if path.is_dir():
        raise ParameterError(f"config file '{path}' is a folder, not a TOML file")
    if not path.is_file():
        raise ParameterError(f"config file '{path}' is not a regular file")
    try:
        if path.stat().st_size > MAX_CONFIG_BYTES:
            raise ParameterError(f"config file '{path}' is {path.stat().st_size} bytes: a parameter file is at most "
                                 f"{MAX_CONFIG_BYTES} bytes")
        with open(path, "rb") as handle:
            raw = handle.read(MAX_CONFIG_BYTES + 1)
        if len(raw) > MAX_CONFIG_BYTES:
            raise ParameterError(f"config file '{path}' is larger than {MAX_CONFIG_BYTES} bytes")
        return raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise ParameterError(f"config file '{path}' is unreadable: {reason}") from None


def _parameters_table(data: dict, path: Path) -> dict:
    """The `[parameters]` table of a parsed config file; every other key or table is a one-line error."""
    others = [k for k in data if k != "parameters"]
    if others:
        key = others[0]
        if isinstance(data[key], dict):
            raise ParameterError(f"config file '{path}': unknown table [{key}]; parameters go in one [parameters] "
                                 "table")
        raise ParameterError(f"config file '{path}': '{key}' is outside the [parameters] table; put every "
                             "parameter under [parameters] (as `jaxgear params --toml` writes)")
    if "parameters" not in data:
        raise ParameterError(f"config file '{path}' has no [parameters] table (`jaxgear params --toml p.toml` "
                             "writes a template)")
    table = data["parameters"]
    if not isinstance(table, dict):
        raise ParameterError(f"config file '{path}': 'parameters' must be a table [parameters], not a value")
    nested = [k for k, v in table.items() if isinstance(v, dict)]
    if nested:
        raise ParameterError(f"config file '{path}': [parameters.{nested[0]}] is a table; give "
                             f"{nested[0]} = value")
    return table


def field_info(cls) -> dict[str, dict]:
    """name -> {unit, doc, kind} for every field of a ParameterSet class."""
    return {f.name: dict(unit=f.metadata["unit"], doc=f.metadata["doc"], kind=f.metadata["kind"])
            for f in dataclasses.fields(cls)}


FIELD_INFO = field_info(Params)


def _choices(field: dataclasses.Field):
    return field.metadata.get("choices", _CHOICES.get(field.name))


def describe_range(field: dataclasses.Field) -> str:
    kind = field.metadata["kind"]
    if kind == "static":
        if isinstance(field.default, bool):
            return "true or false"
        choices = _choices(field)
        return "one of " + ", ".join(repr(c) for c in choices) if choices else "an integer >= 1"
    if kind == "harmonics":
        return "a list of rows of %d coefficients" % field.metadata.get("width", 2)
    return _RANGES[kind][1]


def _parse_value(field: dataclasses.Field, raw: Any) -> Any:
    """A value from a text file or `--set` (strings, TOML numbers, booleans, lists) as the field's type, strictly."""
    kind = field.metadata["kind"]
    name, unit = field.name, field.metadata["unit"]
    if kind == "static":
        if isinstance(field.default, bool):
            if isinstance(raw, str) and raw.strip().lower() in ("true", "false", "1", "0"):
                return raw.strip().lower() in ("true", "1")
            if isinstance(raw, bool):
                return raw
            raise ParameterError(f"{name} = {raw!r} is not allowed: must be true or false")
        if _choices(field):
            if not isinstance(raw, str):
                raise ParameterError(f"{name} = {raw!r} is not allowed: must be {describe_range(field)}")
            return raw.strip()
        return _parse_integer(name, raw)
    if kind == "harmonics":
        width = field.metadata.get("width", 2)
        if isinstance(raw, str):  # '0.02,0.01;0.005,0' (rows by ';', numbers by ',') or '[[0.02, 0.01]]'
            text = raw.strip()
            if text.startswith("["):
                import json

                try:
                    raw = json.loads(text)
                except ValueError:
                    raise ParameterError(f"{name} = {raw!r} is not allowed: must be {describe_range(field)} "
                                         f"({unit})") from None
            else:
                raw = [[_number_text(name, unit, x) for x in row.split(",")] for row in text.split(";") if row.strip()]
        try:
            arr = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} = {raw!r} is not allowed: must be {describe_range(field)} ({unit})") from None
        if arr.ndim == 1 and arr.size == width:  # one row written flat
            arr = arr[None, :]
        if arr.size == 0:  # no extra harmonics
            arr = np.zeros((0, width))
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ParameterError(f"{name} = {raw!r} is not allowed: must be {describe_range(field)} ({unit}); rows "
                                 f"are not guessed from a flat list")
        return arr
    if isinstance(raw, str):
        number, given = split_quantity(raw)
        if not number:
            raise ParameterError(f"{name} = {raw!r} is not a number ({unit}); allowed: {describe_range(field)}")
        if not given:
            return float(number)
        try:
            return to_si(number, given, unit)
        except UnitError as err:
            raise ParameterError(f"{name} = {raw!r}: {err}; give a number in {unit}, or with a unit of the same "
                                 f"kind ({_unit_examples(unit)})") from None
    if isinstance(raw, (bool, np.bool_)) or not isinstance(raw, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name} = {raw!r} is not a number ({unit}); allowed: {describe_range(field)}")
    try:
        return float(raw)
    except OverflowError:
        raise ParameterError(f"{name} = {raw!r} is not allowed: too large for a number ({unit})") from None


def _unit_examples(unit: str) -> str:
    """Units a parameter in `unit` accepts, for messages: SI prefixes on each factor, deg for rad, rpm for rad/s."""
    return {"m": "e.g. 40um, 0.04mm", "N/m": "e.g. 350kN/mm, 3.5e8N/m", "rad": "e.g. 20deg",
            "rad/s": "e.g. 3000rpm", "kg m^2": "e.g. 20 g mm^2", "N m": "e.g. 2 kN m", "N": "e.g. 1.5kN",
            "N m/rad": "e.g. 3 kN m/rad", "N m s/rad": "e.g. 5 N m s/rad", "N s/m": "e.g. 2 kN s/m",
            "kg/m^3": "e.g. 1.2 kg/m^3"}.get(unit, "SI prefixes n, u, m, c, k, M, G on its factors")


def _number_text(name: str, unit: str, text: str) -> float:
    try:
        return float(text.strip())
    except ValueError:
        raise ParameterError(f"{name} = {text.strip()!r} is not a number ({unit})") from None


def _parse_integer(name: str, raw: Any) -> int:
    """An integer from text or a number: '86', 86 and 86.0 are 86; 86.7, True and 'six' are refused."""
    value = raw
    if isinstance(raw, str):
        text = raw.strip()
        try:
            value = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                raise ParameterError(f"{name} = {raw!r} is not allowed: must be an integer >= 1") from None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} = {raw!r} is not allowed: must be an integer >= 1")
    if isinstance(value, (float, np.floating)):
        if not (np.isfinite(value) and float(value).is_integer()):
            raise ParameterError(f"{name} = {raw!r} is not allowed: must be an integer >= 1 (not a fraction)")
        value = int(value)
    return int(value)


def _is_concrete(v) -> bool:
    import jax

    return not isinstance(v, jax.core.Tracer)


def _validate(p: ParameterSet) -> None:
    for f in dataclasses.fields(p):
        try:
            _validate_field(p, f)
        except ParameterError as err:
            raise _saying_what_it_is(f, err) from None
    _validate_together(p)


def _validate_field(p: ParameterSet, f: dataclasses.Field) -> None:
    field = f
    name, kind, unit = f.name, f.metadata["kind"], f.metadata["unit"]
    v = getattr(p, name)
    if kind == "static":
        if isinstance(f.default, bool) or _choices(f):
            allowed = (True, False) if isinstance(f.default, bool) else _choices(f)
            if v not in allowed:
                raise ParameterError(f"{name} = {v!r} is not allowed: must be {describe_range(field)}")
        elif not (isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) and v >= 1):
            raise ParameterError(f"{name} = {v!r} is not allowed: must be an integer >= 1")
        elif v > MAX_TEETH:
            raise ParameterError(f"{name} = {v!r} is not allowed: must be an integer <= {MAX_TEETH}")
        return
    if not _is_concrete(v):
        return
    if v is None or isinstance(v, (bool, np.bool_, str, bytes)) or (
            kind != "harmonics" and isinstance(v, (list, tuple, dict))):
        raise ParameterError(f"{name} = {v!r} is not a number ({unit}); allowed: {describe_range(field)} "
                             "(a number, or an array of them)")
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {v!r} is not a number ({unit}); allowed: {describe_range(field)}") from None
    if kind == "harmonics":
        if arr.ndim != 2 or arr.shape[-1] != f.metadata.get("width", 2):
            raise ParameterError(f"{name} has shape {arr.shape}: must be {describe_range(f)} ({unit})")
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"{name} contains NaN or inf: all coefficients must be finite ({unit})")
        return
    shown = arr.tolist() if arr.ndim == 0 else f"array{list(arr.shape)}"
    if np.any(np.isnan(arr)):
        raise ParameterError(f"{name} = nan {unit} is not allowed: must be {describe_range(field)} {unit}")
    if kind == "ratio":
        ok = _RANGES[kind][0](arr)
    else:
        ok = np.all(np.isfinite(arr)) and _RANGES[kind][0](arr)
    if not ok:
        raise ParameterError(f"{name} = {shown} {unit} is not allowed: must be {describe_range(field)} ({unit})")


def _validate_together(p: ParameterSet) -> None:
    # The TVMS must stay positive: |fundamental| + |harmonics| < 1 relative to k0.
    if isinstance(p, Params) and all(_is_concrete(getattr(p, n)) for n in ("tvms_ratio", "tvms_harmonics")):
        ripple = 1.0 / np.asarray(p.tvms_ratio, dtype=float) + np.sum(
            np.hypot(*np.asarray(p.tvms_harmonics, dtype=float).reshape(-1, 2).T)
        )
        if np.any(ripple >= 1.0):
            raise ParameterError(
                f"tvms_ratio/tvms_harmonics give a mesh stiffness that can reach zero (relative ripple "
                f"{float(np.max(ripple)):.3g}): 1/tvms_ratio + sum |harmonics| must be < 1"
            )
