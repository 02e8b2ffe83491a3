"""A drivetrain description as a `Model`: every tool (simulate, sweeps, maps, continuation, exponents, sensitivity,
optimise) runs on a gearbox described in a file.

`model_class(source)` makes, once per description, a `DrivetrainModel` subclass whose parameters
are the description's numbers by dotted name (`jaxgear.drivetrain.parameters`); `load(source)`
gives an instance. `source` is a TOML file or the name of a shipped gearbox (`SHIPPED`).

Fields of an instance: `params`, `gear` (the engaged position: the n-th `[[engagement]]` of the
file, 1-based; 0 for a train without engagements) and `rpm` (motor speed, rev/min: the operating
leaf a sweep sets). The equations are those of `dynamics` (docs/drivetrains.md):

    M qddot = F_ext - K_L q - C_L qdot - sum_j F_mj G_j,    F_mj = k_j(t) f(x_mj; s_j) + c_mj xdot_mj.

* observables `X_<mesh>` = x_m / s of every mesh of the engaged train (their rates in units of
  s omega_c, omega_c = sqrt(k_0 / m_e) of the first mesh); extra outputs the accelerations of
  every translation, `acc_<axis>_<body>` (m/s^2), and the force each bearing carries,
  `force_<axis>_<support>` = K u + C udot (N).
* the stroboscopic period is the first mesh's: T = 2 pi / w_h1 = 60 / (z_p |rho_p| N) s; the
  other meshes turn at their exact tooth ratios.
* defaults: RK4 with N = max(128, ceil(T / h_max)) steps per period, h_max the description's
  `max_step` (engagement, then top level), else 1 / omega_max with omega_max the highest
  undamped natural frequency (mean mesh stiffness, contact kept): RK4's stability limit is
  2.83 / omega_max, and the paper's 1st gear, whose accuracy study chose 2 us, gives 1 / omega_max
  = 2.0 us; a transient of max(0.1 s, 300 T) (max(20 ms, 200 T) per continuation step), a record
  of max(300, 4 z_g) periods in whole turns of the first mesh's gear.
* exponents: tangents without the rigid rotation (mass-orthogonal), their growth measured in the
  dimensionless state q_k / L_k, qdot_k / (L_k omega_c), L_k = s / r_k (r_k the base radius of the
  body's gear, found through couplings for a body without one; 1 for translations); chaos is an
  exponent above 0.01 per period and 50 1/s, as for the paper's model.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.drivetrain import assembly, dynamics, lanes, modes
from jaxgear.drivetrain.components import AXES, GROUND, Drivetrain
from jaxgear.drivetrain.parameters import DescribedParameters, drivetrain_with, parameter_class
from jaxgear.integrate.linalg import pseudo_inverse_rows
from jaxgear.models.base import Model
from jaxgear.models.twospeed import MAX_RPM, check_speed  # one rule for a motor speed, any train
from jaxgear.params import ParameterError

__all__ = ["DrivetrainModel", "DescribedArrays", "model_class", "load", "DIVERGENCE_BOUND", "MAX_RPM"]

DIVERGENCE_BOUND = 1e4  # |X| beyond this is a numerical blow-up, not a vibration (the gap is |X| <= 1)
MIN_STEPS_PER_PERIOD = 128
CHAOS_RATE = 50.0  # 1/s: regular motion of a damped gear train shows -4 to -60 1/s, finite-time scatter ~10 1/s


class DescribedArrays(eqx.Module):
    """A described train at one speed: the equations' arrays and what the observables and extras read."""

    train: dynamics.DrivetrainArrays
    support_stiffness: Float[Array, "s 3 3"]  # N/m
    support_damping: Float[Array, "s 3 3"]  # N s/m
    omega_c: Float[Array, ""]  # sqrt(k_0 / m_e) of the first mesh, rad/s
    radius: Float[Array, " n"]  # r_k of each coordinate (1 for translations), m
    affine: dict  # the value of every coupling and support leaf (their lane form's coefficients)
    support_incidence: Float[Array, "s 3 n"]  # each support's deflection (x, y, z) from q (`assembly.support_incidence`)
    support_rows: tuple[tuple[int, int, int], ...] = eqx.field(static=True)  # q index of x, y, z (-1: none)
    translations: tuple[int, ...] = eqx.field(static=True)  # q index of every translation


class DrivetrainModel(Model):
    """A gearbox described as data (`jaxgear.drivetrain`), as the model every tool runs.

    Made by `model_class(source)`, one subclass per description; see the module docstring.
    """

    params: eqx.AbstractVar[DescribedParameters]
    gear: int = eqx.field(default=0, static=True)
    rpm: float = 3000.0

    name: ClassVar[str] = "drivetrain"
    description: ClassVar[Drivetrain | None] = None
    source: ClassVar[str] = ""
    speed_axis: ClassVar[str] = "rpm"
    time_unit: ClassVar[str] = "s"
    exponent_unit: ClassVar[str] = "1/s"
    bound: ClassVar[float] = DIVERGENCE_BOUND

    def __check_init__(self):
        dt = type(self).description
        if dt is None:
            raise ParameterError("a DrivetrainModel is made from a description: jaxgear.drivetrain.load('file.toml')")
        if not isinstance(self.params, DescribedParameters) or type(self.params).drivetrain_name != dt.name:
            raise ParameterError(f"the {dt.name} model takes its own parameters (jaxgear params --model ...), got "
                                 f"{type(self.params).__name__}")
        n = len(dt.engagements)
        if n == 0 and self.gear != 0:
            raise ParameterError(f"gear = {self.gear!r} is not allowed: {dt.name} has no [[engagement]] (drop --gear)")
        if n and (isinstance(self.gear, bool) or self.gear not in range(1, n + 1)):
            names = ", ".join(f"{k + 1} ({e.name})" for k, e in enumerate(dt.engagements))
            raise ParameterError(f"gear = {self.gear!r} does not exist: {dt.name} engages {names}")
        self.check_operating("rpm", self.rpm)
        if not isinstance(self.rpm, jax.core.Tracer) and np.ndim(self.rpm) != 0:
            raise ParameterError(f"rpm = {self.rpm!r} is not allowed: a model runs at one speed (sweep speeds with "
                                 "bifurcation(rpm=...))")

    # --- the engaged train (names: static) ------------------------------------------------

    @property
    def engagement(self) -> str | None:
        """The engaged position's name, None for a train without engagements."""
        dt = type(self).description
        return dt.engagements[self.gear - 1].name if dt.engagements else None

    def structure(self) -> Drivetrain:
        """The engaged train with the description's own numbers (names and layout are what count here)."""
        return _engaged(type(self).description, self.engagement)

    def train(self) -> Drivetrain:
        """The engaged train with this model's numbers (traced ones included)."""
        return _engaged(drivetrain_with(type(self).description, self.params), self.engagement)

    def check_operating(self, name: str, values) -> None:
        check_speed(values)
        curve = getattr(self.params, "motor_torque_curve", None)
        if curve is None or isinstance(values, jax.core.Tracer) or isinstance(curve, jax.core.Tracer):
            return
        lo, hi = float(np.min(np.asarray(curve)[:, 0])), float(np.max(np.asarray(curve)[:, 0]))
        speeds = np.atleast_1d(np.asarray(values, dtype=float))
        outside = speeds[(speeds < lo) | (speeds > hi)]
        if outside.size:
            raise ParameterError(f"rpm = {float(outside[0]):g} is not allowed: the motor's torque curve "
                                 f"(motor_torque_curve) covers {lo:g} to {hi:g} rpm")

    @property
    def observables(self) -> tuple[str, ...]:
        return tuple(f"X_{m.name}" for m in self.structure().meshes)

    def observable_meaning(self, name: str) -> tuple[str, float | None, str]:
        """X_<mesh> = x_m / s: that mesh's deflection along its line of action over its half backlash s."""
        if name not in self.observables:
            raise ParameterError(f"observable {name!r} is not one of {', '.join(self.observables)}")
        mesh = name[2:]
        s = float(getattr(self.params, f"mesh.{mesh}.backlash"))
        return f"x_m of {mesh} / s (s = {s * 1e6:.4g} um, half backlash)", s, "m"

    @property
    def extra_outputs(self) -> tuple[str, ...]:
        dt = self.structure()
        lay = assembly.Layout(dt)
        acc = tuple(f"acc_{a}_{body}" for (body, a) in lay.translation)
        forces = tuple(f"force_{a}_{s.name}" for s in dt.supports for a in dt.body(s.body).axes)
        return acc + forces

    @property
    def output_units(self) -> tuple[str, ...]:
        n_acc = len(assembly.Layout(self.structure()).translation)
        n_force = len(self.extra_outputs) - n_acc
        return ("1",) * len(self.observables) + ("m/s^2",) * n_acc + ("N",) * n_force

    @property
    def coordinates(self) -> tuple[str, ...]:
        return tuple(assembly.Layout(self.structure()).coordinates)

    @property
    def state_names(self) -> tuple[str, ...]:
        c = self.coordinates
        return c + tuple(f"{name}_dot" for name in c)

    @property
    def operating_units(self) -> dict[str, str]:
        return {"rpm": "rev/min"}

    def differentiable_parameters(self) -> list[str]:
        """The continuous parameters of the engaged train (an idle stage's numbers change nothing here)."""
        dt = self.structure()
        used = {f"{t}.{c.name}." for t, group in (("body", dt.bodies), ("coupling", dt.couplings),
                                                  ("support", dt.supports), ("mesh", dt.meshes)) for c in group}
        return [n for n in super().differentiable_parameters() if "." not in n or n[: n.rindex(".") + 1] in used]

    # --- arrays and dynamics ----------------------------------------------------------------

    def arrays(self) -> DescribedArrays:
        dt = self.train()
        lay = assembly.Layout(dt)
        p = self.params
        rpm = jnp.asarray(self.rpm, dtype=jnp.float64)
        core = dynamics.assemble(dt, rpm, dynamics.motor_torque_at(dt, rpm, lay),
                                 smooth=p.deadzone == "smooth", deadzone_width=p.deadzone_width,
                                 flank=_flanks(type(self), self.engagement, self.structure()))
        if dt.supports:
            Ks, Cs = jnp.stack([s.stiffness for s in dt.supports]), jnp.stack([s.damping for s in dt.supports])
        else:
            Ks = Cs = jnp.zeros((0, 3, 3))
        rows = tuple(tuple(lay.translation.get((s.body, a), -1) for a in AXES) for s in dt.supports)
        incidence = jnp.zeros((len(dt.supports), 3, lay.n))
        for k, s in enumerate(dt.supports):
            own = [AXES.index(a) for a in dt.body(s.body).axes]
            incidence = incidence.at[k, np.asarray(own, dtype=int)].set(assembly.support_incidence(dt, s, lay))
        m0 = dt.meshes[0]
        m_e = assembly.equivalent_masses(dt, lay)[0]
        affine = {n: jnp.asarray(getattr(p, n), dtype=jnp.float64) for n in self.differentiable_parameters()
                  if lanes.lane_dependence(n) == "affine"}
        return DescribedArrays(core, Ks, Cs, jnp.sqrt(m0.stiffness / m_e), _radii(dt, lay), affine, incidence, rows,
                               tuple(lay.translation.values()))

    def lane_form(self, args: DescribedArrays, coefficients: tuple[str, ...] = ()):
        dt = self.structure()
        lay = assembly.Layout(dt)
        return lanes.lane_form(args.train, args.omega_c,
                               {name: (args.affine[name], lanes.units(dt, lay, name)) for name in coefficients})

    def lane_dependence(self, name: str) -> str:
        if "." in name and name not in self.differentiable_parameters():
            return "forcing"  # an idle component's number: nothing of the engaged train moves with it
        return lanes.lane_dependence(name)

    def vector_field(self, t, y, args: DescribedArrays):
        return dynamics.vector_field(t, y, args.train)

    def initial_state(self, args: DescribedArrays):
        return dynamics.static_equilibrium(args.train)

    def period(self, args: DescribedArrays):
        return 2 * jnp.pi / args.train.mesh_frequency[0]

    def forcing_rate(self, args: DescribedArrays):
        return args.train.mesh_frequency[0]

    def observe(self, t, y, args: DescribedArrays):
        a = args.train
        n = a.mass.shape[0]
        x, xdot, _, _ = dynamics.mesh_deflections(t, y[:n], y[n:], a)
        return x / a.backlash, xdot / (a.backlash * args.omega_c)

    def rate_factor(self, args: DescribedArrays):
        return args.omega_c  # the rates are in units of s omega_c

    def _bearing_forces(self, q, qdot, args: DescribedArrays):
        if not args.support_rows:
            return jnp.zeros(0)
        rows = np.asarray(args.support_rows)
        u, udot = args.support_incidence @ q, args.support_incidence @ qdot  # (s, 3): the deflections, 0 off-axis
        f = jnp.einsum("sab,sb->sa", args.support_stiffness, u) + jnp.einsum("sab,sb->sa", args.support_damping, udot)
        return f[np.nonzero(rows >= 0)]  # (support, axis) in the order of `extra_outputs`

    def output_values(self, t, y, args: DescribedArrays):
        a = args.train
        n = a.mass.shape[0]
        q, qdot = y[:n], y[n:]
        x, xdot, _, force = dynamics.mesh_deflections(t, q, qdot, a)
        acc = dynamics.acceleration(q, qdot, force, a)[np.asarray(args.translations, dtype=int)]
        extra = jnp.concatenate([acc, self._bearing_forces(q, qdot, args)])
        return (jnp.concatenate([x / a.backlash, extra]),
                jnp.concatenate([xdot / (a.backlash * args.omega_c), jnp.zeros_like(extra)]))

    def extras(self, t, y, args: DescribedArrays):
        return self.output_values(t, y, args)[0][len(self.observables):]

    def contact_margins(self, t, y, args: DescribedArrays):
        """X - 1 and X + 1 of every mesh, in half backlashes (the drive flank lost, the back flank struck, below 0)."""
        X, Xdot = self.observe(t, y, args)
        rate = Xdot * args.omega_c
        return jnp.concatenate([X - 1.0, X + 1.0]), jnp.concatenate([rate, rate])

    def perturb(self, args: DescribedArrays, y, key):
        """Each mesh displaced within +-2 half backlashes and its rate within +-1 (s omega_c), rigid part removed."""
        a = args.train
        k = a.G.shape[0]
        ka, kb = jax.random.split(key)
        dx = jax.random.uniform(ka, (k,), minval=-2.0, maxval=2.0) * a.backlash
        dv = jax.random.uniform(kb, (k,), minval=-1.0, maxval=1.0) * a.backlash * args.omega_c
        Ginv = pseudo_inverse_rows(a.G)  # (n, k), no LAPACK inside a batched program
        return dynamics.remove_rigid_motion(y + jnp.concatenate([Ginv @ dx, Ginv @ dv]), a)

    # --- exponents ------------------------------------------------------------------------

    def tangent_start(self, args: DescribedArrays):
        """Along the first mesh's gradient (one half backlash of x_m1)."""
        G0 = args.train.G[0]
        return jnp.concatenate([G0 / jnp.sum(G0**2) * args.train.backlash[0], jnp.zeros_like(G0)])

    def tangent_project(self, v, args: DescribedArrays):
        return dynamics.project_tangent(v, args.train)

    def tangent_norm(self, v, args: DescribedArrays):
        n = args.radius.shape[0]
        L = args.train.backlash[0] / args.radius
        return jnp.concatenate([v[:n] / L, v[n:] / (L * args.omega_c)])

    def is_chaotic(self, mle, mle_per_period):
        return (mle_per_period > 0.01) & (mle > CHAOS_RATE)

    # --- integration defaults (host side) ---------------------------------------------------

    def _period_seconds(self, rpm) -> np.ndarray:
        dt = self.structure()
        lay = assembly.Layout(dt)
        rho = np.asarray(assembly.rigid_mode(dt, lay, by="teeth"))
        m0 = dt.meshes[0]  # a planet's mesh turns about its carrier: its pinion's turn relative to that
        return 60.0 / (m0.pinion_teeth * abs(assembly.relative_turn(dt, lay, m0, rho)) * np.asarray(rpm, dtype=float))

    def max_step(self) -> float:
        """The largest RK4 step (s): the description's `max_step`, else 1 / omega_max at these parameters, or
        2.5 / |lambda|_max where damping makes a mode faster than its frequency (an overdamped mount: RK4's real
        stability limit is h |lambda| < 2.79), lambda the eigenvalues of the linearised first-order system."""
        dt = self.structure()
        if dt.max_step is not None:
            return float(dt.max_step)
        train = self.train()
        lay = assembly.Layout(train)
        w2, _, m = modes.mass_scaled_modes(train, lay)
        h = 1.0 / math.sqrt(float(np.max(w2)))
        K = assembly.stiffness_in_contact(train, lay)
        G = np.asarray(assembly.mesh_gradients(train, lay))
        c_m = np.asarray(assembly.mesh_damping(train, lay))
        C = np.asarray(assembly.linear_matrices(train, lay)[1]) + G.T @ (c_m[:, None] * G)
        n = m.size
        system = np.block([[np.zeros((n, n)), np.eye(n)], [-K / m[:, None], -C / m[:, None]]])
        fastest = float(np.abs(np.linalg.eigvals(system)).max())
        return min(h, 2.5 / fastest)

    def default_steps(self, points=None, multiple: int = 32) -> np.ndarray:
        """N = max(128, ceil(T / h_max)) steps per period, rounded up to a multiple of `multiple`, at each point."""
        with np.errstate(all="ignore"):
            T = self._period_seconds(self._points(points, "rpm"))
            n = np.maximum(MIN_STEPS_PER_PERIOD, np.ceil(T / self.max_step() - 1e-9))
            n = multiple * np.ceil(n / multiple)
        with np.errstate(invalid="ignore"):
            n = np.where(np.isfinite(n), n, np.iinfo(np.int64).max).astype(np.int64)
        return np.broadcast_to(n, self._shape(points) or np.shape(n)).copy()

    def default_transient(self, points=None, continuation: bool = False) -> np.ndarray:
        """max(0.1 s, 300 T) from the static equilibrium; max(20 ms, 200 T) per continuation step."""
        T = self._period_seconds(self._points(points, "rpm"))
        seconds, periods = (0.02, 200) if continuation else (0.1, 300)
        n = np.maximum(periods, np.ceil(seconds / T - 1e-9)).astype(np.int64)
        return np.broadcast_to(n, self._shape(points) or np.shape(n)).copy()

    def default_record(self) -> int:
        """max(300, 4 z_g) periods, in whole turns of the first mesh's gear (z_g periods each)."""
        z_g = self.structure().meshes[0].gear_teeth
        return z_g * math.ceil(max(300, 4 * z_g) / z_g)

    def settle_history(self) -> int:
        """Orbits of up to one turn of the gear of the first mesh (z_g periods): its response repeats per turn."""
        return int(self.structure().meshes[0].gear_teeth)

    # --- descriptions ---------------------------------------------------------------------

    def options(self) -> dict:
        """The engaged position (`gear`, and its name), for attributes and captions; none without engagements."""
        return {"gear": self.gear, "engagement": self.engagement} if self.engagement else {}

    def label(self) -> str:
        dt = type(self).description
        where = f" in {self.engagement}" if self.engagement else ""
        return f"{dt.name}{where} at {float(self.rpm):g} rpm"

    def describe(self, args: DescribedArrays) -> dict:
        out = dict(rpm=float(self.rpm), drivetrain=type(self).description.name,
                   mesh_frequency_hz=float(args.train.mesh_frequency[0]) / (2 * np.pi),
                   time_scale=float(self.period(args)), length_scale=float(args.train.backlash[0]),
                   display_periods=2 * int(self.structure().meshes[0].gear_teeth))
        out.update(self.options())
        if type(self).source:
            out["description"] = type(self).source
        return out


def _engaged(dt: Drivetrain, engagement: str | None) -> Drivetrain:
    return dt.engage(engagement) if engagement else dt


def _radii(dt: Drivetrain, lay: assembly.Layout) -> jnp.ndarray:
    """r_k of each coordinate: a rotation's gear base radius (its first mesh; through couplings for a body without
    one: the motor takes its pinion's); 1 for translations (m)."""
    own: dict[int, jnp.ndarray] = {}
    for mesh in dt.meshes:
        own.setdefault(lay.rotation[mesh.pinion], mesh.pinion_radius)
        own.setdefault(lay.rotation[mesh.gear], mesh.gear_radius)
    links: dict[int, list[int]] = {}
    for c in dt.couplings:
        if c.b == GROUND:
            continue
        i, j = lay.rotation[c.a], lay.rotation[c.b]
        links.setdefault(i, []).append(j)
        links.setdefault(j, []).append(i)
    radius = jnp.ones(lay.n)
    for idx in sorted(set(lay.rotation.values())):
        seen, frontier, found = {idx}, [idx], None
        while frontier and found is None:  # breadth first: the nearest gear through couplings
            found = next((own[i] for i in frontier if i in own), None)
            frontier = [j for i in frontier for j in links.get(i, []) if j not in seen]
            seen.update(frontier)
        if found is not None:
            radius = radius.at[idx].set(found)
    return radius


_CLASSES: dict[tuple[str, str], type[DrivetrainModel]] = {}
_FLANKS: dict[tuple[type, object], tuple[float, ...]] = {}


def _flanks(cls: type, engagement, structure: Drivetrain) -> tuple[float, ...]:
    """The loaded flanks of a description's engaged train, from its own numbers (once per class and engagement)."""
    key = (cls, engagement)
    if key not in _FLANKS:
        _FLANKS[key] = dynamics.loaded_flanks(structure)
    return _FLANKS[key]


def _read(source: str | Path) -> tuple[Drivetrain, str, str]:
    """(the description, where it came from, a digest of its text) for a file or a shipped gearbox's name."""
    from jaxgear.drivetrain import GEARBOXES, SHIPPED, from_toml

    text_source = str(source)
    path = Path(text_source)
    if path.suffix.lower() != ".toml" and text_source in SHIPPED:
        path = GEARBOXES / f"{text_source}.toml"
    elif path.suffix.lower() != ".toml":
        raise ParameterError(f"drivetrain {text_source!r} is neither a .toml description nor a shipped gearbox "
                             f"({', '.join(SHIPPED)})")
    dt = from_toml(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return dt, str(path), digest


def model_class(source: str | Path) -> type[DrivetrainModel]:
    """The `DrivetrainModel` subclass of a description (a .toml file or a shipped gearbox's name), made once per text."""
    dt, where, digest = _read(source)
    key = (str(Path(where).resolve()), digest)
    if key not in _CLASSES:
        if not dt.meshes:
            raise ParameterError(f"drivetrain {dt.name!r} has no [[mesh]]: the model's period and observables are its "
                                 "meshes'")
        params_cls = parameter_class(dt)
        gear = 1 if dt.engagements else 0
        namespace = {
            "__annotations__": {"params": params_cls, "gear": int},
            "params": eqx.field(default_factory=params_cls),
            "gear": eqx.field(default=gear, static=True),
            "name": dt.name, "description": dt, "source": where,
            "__module__": __name__,
        }
        title = params_cls.__name__.removesuffix("Parameters")
        cls = type(f"{title}Model", (DrivetrainModel,), namespace)
        cls.__doc__ = f"The drivetrain {dt.name!r} described in {where} (`jaxgear.drivetrain.model`)."
        _CLASSES[key] = cls
    return _CLASSES[key]


def load(source: str | Path, *, gear: int | None = None, rpm: float | None = None, **values) -> DrivetrainModel:
    """A described drivetrain as a model: `load("my_gearbox.toml", gear=1, rpm=3000, **{"mesh.stage_1.backlash": 3e-5})`.

    Parameter values may be numbers or text with units ("30um"), as in a file."""
    cls = model_class(source)
    params = cls.__dataclass_fields__["params"].default_factory()
    if values:
        params = type(params).from_dict(values, base=params)
    options = {}
    if gear is not None:
        options["gear"] = gear
    if rpm is not None:
        options["rpm"] = rpm
    return cls(params=params, **options)
