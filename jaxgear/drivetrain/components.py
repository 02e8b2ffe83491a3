"""The components a drivetrain is described by: bodies, couplings, supports, meshes, and what is engaged.

A gearbox is data (as ROSS's rotors are lists of elements): every component has a name, the
names of what it joins, and numbers in SI units. The numbers are JAX leaves (differentiable,
vmappable); names, axes and signs are static. `jaxgear.drivetrain.assembly` turns a
`Drivetrain` into the matrices of

    M qddot + C_L qdot + K_L q + sum_j F_mj G_j = F_ext,     x_mj = G_j . q - e_j(t),

with one rotation per body (rad, in one common positive sense about parallel shaft axes) and
the translations each body declares (m), in the order of its `axes`.

* `Body`: rotational inertia I (kg m^2) and, with `axes` a subset of "xyz", a mass m (kg) that
  moves on its supports in those directions.
* `Coupling`: a torsional spring-damper between two bodies' rotations (shafts, the tyre):
  torque K (theta_a - theta_b) + C (thetadot_a - thetadot_b), -T on a, +T on b (N m/rad, N m s/rad).
  Couplings between the same bodies add (springs in parallel). With b = `GROUND` it holds a's rotation
  to the housing (a planetary stage's ring): torque K theta_a + C thetadot_a.
* `Support`: a bearing of one body to the ground: 3 x 3 stiffness and damping over (x, y, z)
  (N/m, N s/m); given as one number (isotropic), three (per axis) or nine (a full matrix). With a
  `carrier`, the bearing holds the body to that body's point at (`radius`, `angle`) instead (a planet
  on its pin): the deflection is u_b - (u_c + r theta_c (-sin(psi), cos(psi), 0)).
* `Mesh`: two gear bodies in contact along a line of action (spur for helix angle 0). With base
  radii r_p, r_g, normal pressure angle phi, helix angle beta, `side` s = +-1 (which flank of the
  line of action the drive side is, in the common positive sense) and `hand` h = +-1, the line of
  centres from the pinion to the gear along +x:

      n = (sin(phi) cos(beta), s cos(phi) cos(beta), h sin(beta)),
      x_m = n . (u_p - u_g) + s (r_p theta_p + r_g theta_g) cos(beta) - e(t),

  the rule of docs/model.md (specification S2.1): the mesh force F enters as Q = -F G with
  G = dx_m/dq, which is Newton's third law at the contact (-F n on the pinion, +F n on the
  gear) and conserves energy. The paper's gear-ratio stages are s = +1, its final drive s = -1,
  both h = +1. A line of centres at `angle` psi (from +x towards +y) turns n's x-y part by psi. An
  `internal` gear (a ring, the pinion inside it) has both base circles on one side of the line of
  action, so that n = R(psi) (sin(phi) cos(beta), -s cos(phi) cos(beta), h sin(beta)) and
  x_m = n . (u_p - u_g) + s (r_p theta_p - r_g theta_g) cos(beta) - e(t), psi the direction from the
  pinion's centre to the ring's. A planetary stage in these terms is Lin and Parker's (1999) model:
  the translations in the frame that turns with the carrier, its gyroscopic and centripetal terms
  left out.
* `Lock`: an engagement joins two bodies' rotations (a synchronizer's sleeve locked to its
  pinion): they become one rotation with the summed inertia.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from jaxgear.params import ParameterError

__all__ = ["disc_mass", "RoadLoad", "Body", "Coupling", "Support", "Mesh", "Lock", "Engagement", "Drivetrain", "AXES",
           "GROUND"]

AXES = "xyz"
GROUND = "ground"  # the housing: a coupling to it holds a body's rotation


def _leaf(value, shape=()):
    return jnp.broadcast_to(jnp.asarray(value, dtype=jnp.float64), shape)


def _matrix(value) -> jnp.ndarray:
    """One number (isotropic), three (per axis) or nine / 3 x 3 (a full matrix) as a 3 x 3 matrix."""
    a = jnp.asarray(value, dtype=jnp.float64)
    if a.size == 1:
        return a.reshape(()) * jnp.eye(3)
    if a.size == 3:
        return jnp.diag(a.reshape(3))
    return a.reshape(3, 3)


def disc_mass(inertia, radius):
    """m = 2 I / r^2 (kg): the mass of a solid disc of inertia I (kg m^2) and radius r (m)."""
    return 2.0 * inertia / radius**2


class Body(eqx.Module):
    """A rigid body: one rotation, and translations in `axes` (a subset of "xyz") when it carries a `mass`.

    `disc` = (mesh, "pinion" | "gear") says the mass is `disc_mass` of the inertia and that mesh's base
    radius of this body (the description's `mass = "disc"`): `parameters.drivetrain_with` derives it
    anew from both.
    """

    name: str = eqx.field(static=True)
    inertia: jnp.ndarray  # kg m^2
    mass: jnp.ndarray  # kg (0 and unused without axes)
    axes: str = eqx.field(static=True)
    disc: tuple[str, str] | None = eqx.field(static=True)

    def __init__(self, name: str, inertia, mass=0.0, axes: str = "", disc: tuple[str, str] | None = None):
        self.name = name
        self.inertia = _leaf(inertia)
        self.mass = _leaf(mass)
        self.axes = "".join(a for a in AXES if a in axes)
        self.disc = None if disc is None else (str(disc[0]), str(disc[1]))


class Coupling(eqx.Module):
    """A torsional spring-damper from body `a` to body `b`."""

    name: str = eqx.field(static=True)
    a: str = eqx.field(static=True)
    b: str = eqx.field(static=True)
    stiffness: jnp.ndarray  # N m/rad
    damping: jnp.ndarray  # N m s/rad

    def __init__(self, name: str, a: str, b: str, stiffness, damping=0.0):
        self.name, self.a, self.b = name, a, b
        self.stiffness = _leaf(stiffness)
        self.damping = _leaf(damping)


class Support(eqx.Module):
    """A bearing of `body` to the ground, or to body `carrier`'s point at (`radius`, `angle`): 3 x 3 stiffness and
    damping over (x, y, z)."""

    name: str = eqx.field(static=True)
    body: str = eqx.field(static=True)
    stiffness: jnp.ndarray  # N/m, (3, 3)
    damping: jnp.ndarray  # N s/m, (3, 3)
    carrier: str | None = eqx.field(static=True)
    radius: jnp.ndarray  # m: the pin's distance from the carrier's axis (0 without a carrier)
    angle: jnp.ndarray  # rad: the pin's angle about it, from +x towards +y

    def __init__(self, name: str, body: str, stiffness, damping=0.0, carrier: str | None = None, radius=0.0,
                 angle=0.0):
        self.name, self.body = name, body
        self.stiffness = _matrix(stiffness)
        self.damping = _matrix(damping)
        self.carrier = carrier
        self.radius, self.angle = _leaf(radius), _leaf(angle)


class Mesh(eqx.Module):
    """Two gear bodies in contact: geometry, mean stiffness, damping ratio and the tooth counts."""

    name: str = eqx.field(static=True)
    pinion: str = eqx.field(static=True)
    gear: str = eqx.field(static=True)
    pinion_teeth: int = eqx.field(static=True)
    gear_teeth: int = eqx.field(static=True)
    side: int = eqx.field(static=True)  # +1 or -1
    hand: int = eqx.field(static=True)  # +1 or -1
    damping_given: bool = eqx.field(static=True)  # c_m given as a value, not as a ratio
    internal: bool = eqx.field(static=True)  # the gear is a ring (internal teeth), the pinion inside it
    pinion_radius: jnp.ndarray  # base radius, m
    gear_radius: jnp.ndarray  # m
    pressure_angle: jnp.ndarray  # normal pressure angle, rad
    helix_angle: jnp.ndarray  # rad (0: spur)
    stiffness: jnp.ndarray  # mean mesh stiffness k_0, N/m
    damping_ratio: jnp.ndarray  # zeta: c_m = 2 zeta sqrt(k_0 m_e) (unless `damping_given`)
    damping: jnp.ndarray  # c_m, N s/m, where `damping_given`
    backlash: jnp.ndarray  # half backlash s, m
    tvms_ratio: jnp.ndarray  # R = k_0 / A of the fundamental (inf: constant stiffness)
    tvms_phase: jnp.ndarray  # rad
    tvms_harmonics: jnp.ndarray  # (H, 2): (a_h, b_h) relative to k_0, h = 2, 3, ...
    ste_mean: jnp.ndarray  # e_0, m
    ste_amplitude: jnp.ndarray  # E, m
    ste_phase: jnp.ndarray  # rad
    ste_harmonics: jnp.ndarray  # (H, 2), m
    angle: jnp.ndarray  # rad: the line of centres, pinion to gear, from +x towards +y

    def __init__(self, name: str, pinion: str, gear: str, *, pinion_teeth: int, gear_teeth: int, pinion_radius,
                 gear_radius, pressure_angle, helix_angle=0.0, stiffness, damping_ratio=0.0, damping=None, side: int = 1,
                 hand: int = 1, backlash=40e-6, tvms_ratio=float("inf"), tvms_phase=0.0, tvms_harmonics=(),
                 ste_mean=0.0, ste_amplitude=0.0, ste_phase=0.0, ste_harmonics=(), angle=0.0, internal: bool = False):
        self.name, self.pinion, self.gear = name, pinion, gear
        self.pinion_teeth, self.gear_teeth = int(pinion_teeth), int(gear_teeth)
        self.side, self.hand = int(side), int(hand)
        self.pinion_radius = _leaf(pinion_radius)
        self.gear_radius = _leaf(gear_radius)
        self.pressure_angle = _leaf(pressure_angle)
        self.helix_angle = _leaf(helix_angle)
        self.stiffness = _leaf(stiffness)
        self.damping_ratio = _leaf(damping_ratio)
        self.damping_given = damping is not None
        self.damping = _leaf(0.0 if damping is None else damping)
        self.backlash = _leaf(backlash)
        self.tvms_ratio, self.tvms_phase = _leaf(tvms_ratio), _leaf(tvms_phase)
        self.tvms_harmonics = jnp.asarray(tvms_harmonics, dtype=jnp.float64).reshape(-1, 2)
        self.ste_mean, self.ste_amplitude, self.ste_phase = _leaf(ste_mean), _leaf(ste_amplitude), _leaf(ste_phase)
        self.ste_harmonics = jnp.asarray(ste_harmonics, dtype=jnp.float64).reshape(-1, 2)
        self.angle = _leaf(angle)
        self.internal = bool(internal)

    def line_of_action(self) -> jnp.ndarray:
        """n = R(angle) (sin phi cos beta, +-side cos phi cos beta, hand sin beta), a unit vector (- for an internal gear)."""
        cb = jnp.cos(self.helix_angle)
        a = jnp.sin(self.pressure_angle) * cb
        b = (-1.0 if self.internal else 1.0) * self.side * jnp.cos(self.pressure_angle) * cb
        c, s = jnp.cos(self.angle), jnp.sin(self.angle)
        return jnp.stack([c * a - s * b, s * a + c * b, self.hand * jnp.sin(self.helix_angle)])

    def gear_arm_sign(self) -> float:
        """+1: the gear's rotation enters x_m as the pinion's does (external teeth); -1 for an internal gear."""
        return -1.0 if self.internal else 1.0


class RoadLoad(eqx.Module):
    """The road a vehicle drives on, as the load of its wheel body: the motor supplies it at the nominal speed.

    At wheel speed w (rad/s) the vehicle runs at v = w r_w and the road needs the wheel torque
    T = r_w [m g (C_rr cos(grade) + sin(grade)) + rho_air C_dA v^2 / 2] (N m); the motor's torque is
    T |rho_wheel| (power balance, so the train turns at a constant speed).
    """

    mass: jnp.ndarray  # kg
    wheel_radius: jnp.ndarray  # m
    rolling_resistance: jnp.ndarray  # C_rr
    drag_area: jnp.ndarray  # C_d A, m^2
    air_density: jnp.ndarray  # kg/m^3
    grade: jnp.ndarray  # rad
    gravity: float = eqx.field(default=9.80665, static=True)  # m/s^2

    def __init__(self, mass, wheel_radius, rolling_resistance=0.0, drag_area=0.0, air_density=1.2, grade=0.0):
        self.mass, self.wheel_radius = _leaf(mass), _leaf(wheel_radius)
        self.rolling_resistance, self.drag_area = _leaf(rolling_resistance), _leaf(drag_area)
        self.air_density, self.grade = _leaf(air_density), _leaf(grade)

    def wheel_torque(self, wheel_speed):
        """T (N m) the road needs at wheel speed `wheel_speed` (rad/s)."""
        v = wheel_speed * self.wheel_radius
        force = (self.mass * self.gravity * (self.rolling_resistance * jnp.cos(self.grade) + jnp.sin(self.grade))
                 + 0.5 * self.air_density * self.drag_area * v**2)
        return force * self.wheel_radius


class Lock(eqx.Module):
    """Body `b`'s rotation locked to body `a`'s (an engaged synchronizer or dog clutch)."""

    a: str = eqx.field(static=True)
    b: str = eqx.field(static=True)


class Engagement(eqx.Module):
    """What a shift position engages: bodies locked together, and the idle bodies left out of the model.

    An idle body (the free-wheeling pair of a stage that carries no torque) is dropped with every
    coupling, support and mesh that touches it, as the paper drops its idle stage. `max_step` (s),
    if given, is the largest integration step in this position (else the drivetrain's).
    """

    name: str = eqx.field(static=True)
    locks: tuple[Lock, ...] = eqx.field(static=True)
    idle: tuple[str, ...] = eqx.field(static=True)
    max_step: float | None = eqx.field(default=None, static=True)


class Drivetrain(eqx.Module):
    """A drivetrain as data: its components, the body the motor drives and the body the load brakes.

    `locks` are in force in this model; `engagements` are the positions `engage(name)` can take.
    `motor_torque` (N m) drives the motor body, or `torque_curve` gives it against the motor speed, or `road`
    sets it to what the road needs at that speed; the load is balanced to it (a constant nominal speed).
    `max_step` (s), if given, is the largest integration step (else 1 / omega_max, `jaxgear.drivetrain.model`).
    """

    name: str = eqx.field(static=True)
    bodies: tuple[Body, ...]
    couplings: tuple[Coupling, ...]
    supports: tuple[Support, ...]
    meshes: tuple[Mesh, ...]
    locks: tuple[Lock, ...] = eqx.field(static=True)
    engagements: tuple[Engagement, ...] = eqx.field(static=True)
    motor: str = eqx.field(static=True)
    load: str = eqx.field(static=True)
    motor_torque: jnp.ndarray  # N m
    torque_curve: jnp.ndarray | None  # (k, 2): motor speed (rev/min), torque (N m); the torque at a speed from it
    road: RoadLoad | None  # the road the load body drives, which sets the motor torque
    max_step: float | None = eqx.field(static=True)

    def __init__(self, name: str, bodies, couplings=(), supports=(), meshes=(), locks=(), engagements=(), *,
                 motor: str, load: str, motor_torque=0.0, torque_curve=None, road: RoadLoad | None = None,
                 max_step: float | None = None):
        self.name = name
        self.bodies, self.couplings = tuple(bodies), tuple(couplings)
        self.supports, self.meshes, self.locks = tuple(supports), tuple(meshes), tuple(locks)
        self.engagements = tuple(engagements)
        self.motor, self.load = motor, load
        self.motor_torque = _leaf(motor_torque)
        self.torque_curve = None if torque_curve is None else jnp.asarray(torque_curve, dtype=jnp.float64).reshape(-1, 2)
        self.road = road
        self.max_step = None if max_step is None else float(max_step)

    def engage(self, name: str) -> "Drivetrain":
        """The drivetrain in engagement `name`: its idle bodies dropped (with what touches them), its locks on."""
        found = [e for e in self.engagements if e.name == name]
        if not found:
            known = ", ".join(e.name for e in self.engagements) or "none"
            raise ParameterError(f"engagement {name!r} is not one of {self.name}'s ({known})")
        e = found[0]
        idle = set(e.idle)
        meshes = [m for m in self.meshes if m.pinion not in idle and m.gear not in idle]
        return Drivetrain(
            f"{self.name} ({name})", [b for b in self.bodies if b.name not in idle],
            [c for c in self.couplings if c.a not in idle and c.b not in idle],
            [s for s in self.supports if s.body not in idle and s.carrier not in idle],
            meshes, self.locks + e.locks, motor=self.motor, load=self.load, motor_torque=self.motor_torque,
            torque_curve=self.torque_curve, road=self.road,
            max_step=e.max_step if e.max_step is not None else self.max_step)

    def body(self, name: str) -> Body:
        return next(b for b in self.bodies if b.name == name)

    def names(self) -> list[str]:
        return [c.name for group in (self.bodies, self.couplings, self.supports, self.meshes) for c in group]

