"""The 20-DOF two-speed helical-gear EV transmission with the synchronizer engaged (docs/model.md, specification S1-3).

State `y = [q, qdot]` (40 entries), coordinates in the order of `COORDINATES`:
angles (rad) relative to the nominal rigid rotation `rho * Omega_p * t`,
translations (m) of the four gear bodies on their bearings. Slots 4-11 hold
the engaged stage's pinion p_n and wheel g_n; the idle stage is dropped.

Equations (docs/model.md, specification S2.5), with the sleeve locked to p_n (mode E_n):

    M qddot = F_ext - K_L q - C_L qdot - sum_j F_mj G_j,      F_mj = k_j(t) f(x_mj) + c_mj xdot_mj
    x_mj    = G_j . q - e_j(t),                              j in {n, 0}

M is diagonal with the merged inertia I_p + I_s in row 4; theta_s (row 1) is
slaved: d q1/dt = qdot4, d qdot1/dt = qddot4. K_L, C_L come from four torsional
couplings (motor-pinion, intermediate shaft, half shafts, tyre) and twelve
isotropic bearing springs. No force depends on the nominal speed except through
the mesh phase Phi_j = w_hj t.

Three layers: `TwoSpeed`, the model (parameters, engaged gear, input speed: what a user
edits, sweeps and differentiates); `TwoSpeedArrays`, the arrays assembled from it (`assemble`,
each quantity once); `Operators`, the products M^-1 [K_L, C_L], M^-1 F_ext and M^-1 G^T that
the vector field applies, derived from the arrays once per integration (`prepare`) or on the
fly when an unprepared `TwoSpeedArrays` is passed (the same numbers, computed per call).
"""

from __future__ import annotations

import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.integrate.linalg import cholesky_solve, pseudo_inverse_rows
from jaxgear.integrate.running import Moments
from jaxgear.models.base import Model
from jaxgear.params import ParameterError, Params
from jaxgear.physics import excitation, mesh

__all__ = [
    "TwoSpeed", "TwoSpeedArrays", "Operators", "MeshState", "Forces", "assemble", "prepare", "vector_field",
    "mesh_state", "mesh_forces", "angle_phase", "acceleration", "body_accelerations", "forces", "linear_matrices",
    "stiffness_matrix", "static_equilibrium", "rigid_acceleration", "remove_rigid_motion", "energy", "power",
    "project_tangent", "scaled_tangent", "check_gear", "check_speed", "COORDINATES", "N_DOF",
]

COORDINATES = (
    "theta_m", "theta_s", "theta_h", "theta_v",
    "theta_p", "x_p", "y_p", "z_p",
    "theta_g", "x_g", "y_g", "z_g",
    "theta_p0", "x_p0", "y_p0", "z_p0",
    "theta_g0", "x_g0", "y_g0", "z_g0",
)  # fmt: skip
N_DOF = 20
MOTOR, SLEEVE, HUB, VEHICLE, PINION, GEAR, PINION0, GEAR0 = 0, 1, 2, 3, 4, 8, 12, 16
# Body index of each gear's translations (x, y, z follow the angle).
BODIES = {"p": PINION, "g": GEAR, "p0": PINION0, "g0": GEAR0}
BODY_NAMES = tuple(BODIES)
AXES = ("x", "y", "z")

# Torsional couplings (i, j): torque T = K (q_i - q_j) + C (qdot_i - qdot_j), -T on i, +T on j.
COUPLINGS = ("input", "intermediate_shaft", "half_shafts", "tyre")
COUPLING_PAIRS = ((MOTOR, PINION), (GEAR, PINION0), (GEAR0, HUB), (HUB, VEHICLE))


def _incidence(pairs):
    D = np.zeros((len(pairs), N_DOF))
    for row, (i, j) in enumerate(pairs):
        D[row, i], D[row, j] = 1.0, -1.0
    return D


INCIDENCE = _incidence(COUPLING_PAIRS)
# Sleeve slipping (mode S_n, shifts): the input coupling ends on the sleeve, not on the pinion.
SLIPPING_INCIDENCE = _incidence(((MOTOR, SLEEVE),) + COUPLING_PAIRS[1:])
TRANSLATION_MASK = np.zeros(N_DOF)
for _b in BODIES.values():
    TRANSLATION_MASK[_b + 1 : _b + 4] = 1.0
# Engaged: row 1 (theta_s) takes the rate and acceleration of row 4 (theta_p).
SLAVE_SOURCE = np.arange(N_DOF)
SLAVE_SOURCE[SLEEVE] = PINION
MESHES = ("n", "0")  # active stage, final drive
# The translational coordinates of the four gear bodies, (x, y, z) of p_n, g_n, p0, g0 in that order.
TRANSLATIONS = np.array([b + 1 + a for b in BODIES.values() for a in range(3)])

# Largest RK4 step kept by default (s), per gear: the accuracy/cost study of
# docs/integration.md; RK4 is unstable above 5.7 us (1st) / 3.6 us (2nd).
MAX_STEP = {1: 2.0e-6, 2: 1.0e-6}
MIN_STEPS_PER_PERIOD = 128
# |X| beyond this is a numerical blow-up, not a vibration (the gap is |X| <= 1).
DIVERGENCE_BOUND = 1e4


def check_gear(gear) -> int:
    if isinstance(gear, bool) or gear not in (1, 2):
        raise ParameterError(f"gear = {gear!r} does not exist: must be 1 or 2")
    return int(gear)


FINAL_DRIVE_OFF = np.array([1.0, 0.0])  # (stage n, final drive): `ste_meshes = "gear-ratio"`
# Mesh phase per tooth passing (rad): 2 pi, or 1 as the paper's Eq. 3 writes w = Omega z / 60 (docs/model.md, specification S9 item 1).
_MESH_CYCLE = {"angular": 2.0 * np.pi, "eq3_literal": 1.0}
MAX_RPM = 1e6  # an input speed above this is not a gearbox's (and its mesh phase would overflow the record)


def check_speed(rpm) -> None:
    """One-line error unless `rpm` is a number (or an array of numbers) in (0, MAX_RPM] rev/min."""
    if isinstance(rpm, jax.core.Tracer):
        return
    if isinstance(rpm, (str, bytes, bool, np.bool_)):
        raise ParameterError(f"rpm = {rpm!r} is not allowed: input speed must be a number > 0 (rpm)")
    try:
        arr = np.asarray(rpm, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"rpm = {rpm!r} is not allowed: input speed must be a number > 0 (rpm)") from None
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0)):
        raise ParameterError(f"rpm = {rpm!r} is not allowed: input speed must be > 0 and finite (rpm)")
    if np.any(arr > MAX_RPM):
        raise ParameterError(f"rpm = {float(np.max(arr)):g} is not allowed: input speed must be at most {MAX_RPM:g} rpm")


class Operators(eqx.Module):
    """What the vector field applies, derived from `TwoSpeedArrays` (row 1 := row 4: the slaved sleeve)."""

    linear: Float[Array, "20 40"]  # M^-1 [K_L, C_L]
    external: Float[Array, " 20"]  # M^-1 F_ext
    mesh: Float[Array, "20 2"]  # M^-1 G^T


class TwoSpeedArrays(eqx.Module):
    """The model assembled for one engaged gear at one input speed: arrays in SI units, each quantity once.

    Built by `assemble(params, gear, rpm)` (a pure function, so it vmaps and differentiates);
    passed as `args` to `vector_field`. `operators` is None unless `prepare` filled it in.
    """

    gear: int = eqx.field(static=True)
    mass: Float[Array, " 20"]  # M_eff: merged I_p + I_s in row 4, 0 in the slaved row 1 [kg or kg m^2]
    coupling_stiffness: Float[Array, " 4"]  # N m/rad, in COUPLINGS order
    coupling_damping: Float[Array, " 4"]  # N m s/rad
    bearing_stiffness: Float[Array, ""]  # N/m
    bearing_damping: Float[Array, ""]  # N s/m
    G: Float[Array, "2 20"]  # gradients of x_mj [m/rad or 1]
    mesh_stiffness: Float[Array, " 2"]  # mean k_0j, N/m
    mesh_damping: Float[Array, " 2"]  # c_mj, N s/m
    mesh_frequency: Float[Array, " 2"]  # w_hj, rad/s
    tvms_ratio: Float[Array, ""]
    tvms_phase: Float[Array, ""]
    tvms_harmonics: Float[Array, "h 2"]
    ste_mean: Float[Array, ""]
    ste_amplitude: Float[Array, ""]
    ste_phase: Float[Array, ""]
    ste_harmonics: Float[Array, "h 2"]
    backlash: Float[Array, ""]  # m
    deadzone_width: Float[Array, ""]
    motor_torque: Float[Array, ""]  # N m
    load_torque: Float[Array, ""]  # N m
    rho: Float[Array, " 20"]  # rigid-body mode, rho_p = 1
    omega_c: Float[Array, ""]  # rad/s, natural frequency of the active mesh (X scaling)
    radius: Float[Array, " 20"]  # r_k of each coordinate's body (1 for translations), m
    smooth: bool = eqx.field(static=True)
    gate_damping: bool = eqx.field(static=True)
    ste_rate_damping: bool = eqx.field(static=True)
    ste_on_final_drive: bool = eqx.field(static=True)  # `ste_meshes`
    operators: Operators | None = None

    @property
    def mesh_period(self):
        """Active-stage mesh period T_hn = 2 pi / w_hn (s)."""
        return 2 * jnp.pi / self.mesh_frequency[0]

    @property
    def external_force(self):
        """F_ext = T_m e_0 - T_load e_3 (generalised force, N m)."""
        return _external_force(self.motor_torque, self.load_torque)

    @property
    def inv_mass(self):
        """1 / M_eff, 0 in the slaved row 1."""
        return jnp.where(jnp.arange(N_DOF) == SLEEVE, 0.0, 1.0 / jnp.where(self.mass > 0, self.mass, 1.0))

    @property
    def length_scale(self):
        """L_k of docs/model.md, specification S5: s (translations), s / r_k (angles), m or rad."""
        return self.backlash / self.radius

    def _operators(self) -> Operators:
        return self.operators if self.operators is not None else _make_operators(self)

    @property
    def linear_acceleration(self):
        """M^-1 [K_L, C_L] (20 x 40), row 1 := row 4."""
        return self._operators().linear

    @property
    def external_acceleration(self):
        """M^-1 F_ext (20,), row 1 := row 4."""
        return self._operators().external

    @property
    def mesh_acceleration(self):
        """M^-1 G^T (20 x 2), row 1 := row 4."""
        return self._operators().mesh


def _external_force(motor_torque, load_torque):
    return jnp.zeros(N_DOF).at[MOTOR].set(motor_torque).at[VEHICLE].add(-load_torque)


def linear_matrices(coupling_stiffness, coupling_damping, bearing_stiffness, bearing_damping, incidence=INCIDENCE):
    """K_L and C_L (20 x 20) assembled from the four torsional couplings and the twelve bearing springs.

    `incidence` (4 x 20) says which coordinates each coupling joins: `INCIDENCE` engaged,
    `SLIPPING_INCIDENCE` with the sleeve free (the input coupling on the sleeve).
    """
    D = jnp.asarray(incidence)
    mask = jnp.asarray(TRANSLATION_MASK)
    K = D.T @ (coupling_stiffness[:, None] * D) + jnp.diag(mask * bearing_stiffness)
    C = D.T @ (coupling_damping[:, None] * D) + jnp.diag(mask * bearing_damping)
    return K, C


def _make_operators(m: TwoSpeedArrays) -> Operators:
    K_L, C_L = linear_matrices(m.coupling_stiffness, m.coupling_damping, m.bearing_stiffness, m.bearing_damping)
    inv_mass = m.inv_mass
    slave = lambda a: a[SLAVE_SOURCE]  # noqa: E731
    return Operators(
        linear=slave(inv_mass[:, None] * jnp.concatenate([K_L, C_L], axis=1)),
        external=slave(inv_mass * m.external_force),
        mesh=slave(inv_mass[:, None] * m.G.T),
    )


def prepare(m: TwoSpeedArrays) -> TwoSpeedArrays:
    """`m` with its `Operators` computed once (before a loop), so that each step only applies them."""
    return eqx.tree_at(lambda a: a.operators, m, _make_operators(m), is_leaf=lambda x: x is None)


def stage_constants(p: Params, gear: int) -> dict:
    """Per-body constants of the engaged stage n and the final drive (0), in SI units."""
    n = check_gear(gear)
    get = lambda name: getattr(p, name)  # noqa: E731
    c = {}
    for stage, tag in ((str(n), "n"), ("0", "0")):
        for body in ("pinion", "gear"):
            c[f"{body}_inertia_{tag}"] = get(f"{body}_inertia_{stage}")
            c[f"{body}_radius_{tag}"] = get(f"{body}_radius_{stage}")
            c[f"{body}_teeth_{tag}"] = get(f"{body}_teeth_{stage}")
            c[f"{body}_width_{tag}"] = get(f"face_width_{body}_{stage}")
        c[f"helix_angle_{tag}"] = get(f"helix_angle_{stage}")
        c[f"pressure_angle_{tag}"] = get(f"pressure_angle_{stage}")
        c[f"mesh_stiffness_{tag}"] = get(f"mesh_stiffness_{stage}")
    return c


def gear_masses(p: Params, c: dict) -> dict:
    """Translational masses of p_n, g_n, p0, g0 (kg): 2 I / r^2, or solid steel discs."""
    out = {}
    for body, key in (("pinion", "p"), ("gear", "g")):
        for tag in ("n", "0"):
            name = key if tag == "n" else key + "0"
            I, r = c[f"{body}_inertia_{tag}"], c[f"{body}_radius_{tag}"]
            if p.mass_model == "inertia":
                out[name] = 2.0 * I / r**2
            else:
                out[name] = p.density * jnp.pi * r**2 * c[f"{body}_width_{tag}"]
    return out


def equivalent_mass(I_p, I_g, r_p, r_g):
    """Mesh equivalent mass m_e = I_p I_g / (I_p r_g^2 + I_g r_p^2) (kg), Eq. 9 / docs/model.md, specification S9.9."""
    return I_p * I_g / (I_p * r_g**2 + I_g * r_p**2)


_TABLE_DAMPING = {"table_x1000": (806.4, 806.4, 3291.8), "table_literal": (0.8064, 0.8064, 3.2918)}


def assemble(p: Params, gear: int, rpm) -> TwoSpeedArrays:
    """Assemble the engaged-gear model at input (pinion) speed `rpm` (rev/min).

    Pure and differentiable in every numeric field of `p`; `gear` is static.
    """
    n = check_gear(gear)
    check_speed(rpm)
    c = stage_constants(p, n)
    m = gear_masses(p, c)
    f64 = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731

    I_pn = c["pinion_inertia_n"] + p.sleeve_inertia  # sleeve locked to p_n
    mass = jnp.stack([
        f64(p.motor_inertia), f64(0.0), f64(p.hub_inertia), f64(p.vehicle_inertia),
        f64(I_pn), f64(m["p"]), f64(m["p"]), f64(m["p"]),
        f64(c["gear_inertia_n"]), f64(m["g"]), f64(m["g"]), f64(m["g"]),
        f64(c["pinion_inertia_0"]), f64(m["p0"]), f64(m["p0"]), f64(m["p0"]),
        f64(c["gear_inertia_0"]), f64(m["g0"]), f64(m["g0"]), f64(m["g0"]),
    ])  # fmt: skip

    coupling_stiffness = jnp.stack([
        f64(p.motor_shaft_stiffness + p.synchronizer_stiffness),
        f64(p.intermediate_shaft_stiffness), f64(p.half_shaft_stiffness), f64(p.tyre_stiffness),
    ])  # fmt: skip
    coupling_damping = jnp.stack([
        f64(p.motor_shaft_damping + p.motor_damping),
        f64(p.intermediate_shaft_damping), f64(p.half_shaft_damping + p.differential_damping), f64(p.tyre_damping),
    ])  # fmt: skip

    n_n = mesh.line_of_action(f64(c["pressure_angle_n"]), f64(c["helix_angle_n"]), 1.0)
    n_0 = mesh.line_of_action(f64(c["pressure_angle_0"]), f64(c["helix_angle_0"]), -1.0)
    cb_n, cb_0 = jnp.cos(f64(c["helix_angle_n"])), jnp.cos(f64(c["helix_angle_0"]))
    G_n = (
        jnp.zeros(N_DOF)
        .at[PINION].set(c["pinion_radius_n"] * cb_n)
        .at[GEAR].set(c["gear_radius_n"] * cb_n)
        .at[PINION + 1 : PINION + 4].set(n_n)
        .at[GEAR + 1 : GEAR + 4].set(-n_n)
    )
    G_0 = (
        jnp.zeros(N_DOF)
        .at[PINION0].set(-c["pinion_radius_0"] * cb_0)
        .at[GEAR0].set(-c["gear_radius_0"] * cb_0)
        .at[PINION0 + 1 : PINION0 + 4].set(n_0)
        .at[GEAR0 + 1 : GEAR0 + 4].set(-n_0)
    )

    I_p_mesh = I_pn if p.mesh_inertia == "pinion+sleeve" else c["pinion_inertia_n"]
    m_e = jnp.stack([
        f64(equivalent_mass(I_p_mesh, c["gear_inertia_n"], c["pinion_radius_n"], c["gear_radius_n"])),
        f64(equivalent_mass(c["pinion_inertia_0"], c["gear_inertia_0"], c["pinion_radius_0"], c["gear_radius_0"])),
    ])  # fmt: skip
    k0 = jnp.stack([f64(c["mesh_stiffness_n"]), f64(c["mesh_stiffness_0"])])
    if p.mesh_damping_model == "ratio":
        c_m = 2.0 * p.mesh_damping_ratio * jnp.sqrt(k0 * m_e)
    else:
        table = _TABLE_DAMPING[p.mesh_damping_model]
        c_m = jnp.array([table[n - 1], table[2]])

    w_hn = _MESH_CYCLE[p.mesh_frequency_model] * c["pinion_teeth_n"] * f64(rpm) / 60.0
    w_h0 = w_hn * c["pinion_teeth_0"] / c["gear_teeth_n"]  # exact tooth kinematics

    ratio_n = c["pinion_radius_n"] / c["gear_radius_n"]
    rho_g = -ratio_n
    rho_v = ratio_n * c["pinion_radius_0"] / c["gear_radius_0"]
    rho = jnp.stack([
        f64(1.0), f64(1.0), f64(rho_v), f64(rho_v),
        f64(1.0), f64(0.0), f64(0.0), f64(0.0),
        f64(rho_g), f64(0.0), f64(0.0), f64(0.0),
        f64(rho_g), f64(0.0), f64(0.0), f64(0.0),
        f64(rho_v), f64(0.0), f64(0.0), f64(0.0),
    ])  # fmt: skip
    load_torque = p.motor_torque / rho_v if p.load_torque_model == "balanced" else p.load_torque
    G = jnp.stack([G_n, G_0])
    r_p, r_g, r_p0, r_g0 = (f64(c[k]) for k in ("pinion_radius_n", "gear_radius_n", "pinion_radius_0", "gear_radius_0"))
    one = f64(1.0)
    radius = jnp.stack([r_p, r_p, r_g0, r_g0, r_p, one, one, one, r_g, one, one, one,
                        r_p0, one, one, one, r_g0, one, one, one])  # fmt: skip

    return TwoSpeedArrays(
        gear=n,
        mass=mass,
        coupling_stiffness=coupling_stiffness,
        coupling_damping=coupling_damping,
        bearing_stiffness=f64(p.bearing_stiffness),
        bearing_damping=f64(p.bearing_damping),
        G=G,
        mesh_stiffness=k0,
        mesh_damping=c_m,
        mesh_frequency=jnp.stack([w_hn, w_h0]),
        tvms_ratio=f64(p.tvms_ratio),
        tvms_phase=f64(p.tvms_phase),
        tvms_harmonics=jnp.asarray(p.tvms_harmonics, dtype=jnp.float64).reshape(-1, 2),
        ste_mean=f64(p.ste_mean),
        ste_amplitude=f64(p.ste_amplitude),
        ste_phase=f64(p.ste_phase),
        ste_harmonics=jnp.asarray(p.ste_harmonics, dtype=jnp.float64).reshape(-1, 2),
        backlash=f64(p.backlash),
        deadzone_width=f64(p.deadzone_width),
        motor_torque=f64(p.motor_torque),
        load_torque=f64(load_torque),
        rho=rho,
        omega_c=jnp.sqrt(k0[0] / m_e[0]),
        radius=radius,
        smooth=p.deadzone == "smooth",
        gate_damping=bool(p.gate_damping),
        ste_rate_damping=bool(p.ste_rate_damping),
        ste_on_final_drive=p.ste_meshes == "all",
    )


class MeshState(eqx.Module):
    """Both active meshes at one instant; each field has shape (2,) = (stage n, final drive)."""

    x: Float[Array, " 2"]  # relative displacement x_mj = G_j.q - e_j (m)
    xdot: Float[Array, " 2"]  # its rate (m/s)
    stiffness: Float[Array, " 2"]  # k_j(t) (N/m)
    stiffness_rate: Float[Array, " 2"]  # kdot_j (N/(m s))
    ste: Float[Array, " 2"]  # e_j (m)
    ste_rate: Float[Array, " 2"]  # edot_j (m/s)
    force: Float[Array, " 2"]  # F_mj (N)


def mesh_forces(phase, phase_rate, q, qdot, m: TwoSpeedArrays) -> MeshState:
    """Line-of-action kinematics and mesh forces at mesh phases `phase` (2,) rad turning at `phase_rate` rad/s."""
    k, kdot = excitation.tvms(phase, phase_rate, m.mesh_stiffness, m.tvms_ratio, m.tvms_phase, m.tvms_harmonics)
    e, edot = excitation.ste(phase, phase_rate, m.ste_mean, m.ste_amplitude, m.ste_phase, m.ste_harmonics)
    if not m.ste_on_final_drive:  # static: the default's program is the one without this reading
        e, edot = e * FINAL_DRIVE_OFF, edot * FINAL_DRIVE_OFF
    x = m.G @ q - e
    xdot = m.G @ qdot - edot
    damped = xdot if m.ste_rate_damping else m.G @ qdot
    force = mesh.mesh_force(
        x, damped, k, m.mesh_damping, m.backlash, smooth=m.smooth, width=m.deadzone_width, gate=m.gate_damping
    )
    return MeshState(x, xdot, k, kdot, e, edot, force)


def mesh_state(t, q, qdot, m: TwoSpeedArrays) -> MeshState:
    """Both meshes with time-based phase Phi_j = w_hj t (steady state, docs/model.md, specification S2.2)."""
    return mesh_forces(m.mesh_frequency * t, m.mesh_frequency, q, qdot, m)


def angle_phase(q, qdot, pinion_teeth, final_pinion_teeth):
    """Angle-based mesh phase (shifts, absolute angles): Phi_n = z_pn theta_p, Phi_0 = -z_p0 theta_p0; and its rate."""
    phase = jnp.stack([pinion_teeth * q[PINION], -final_pinion_teeth * q[PINION0]])
    rate = jnp.stack([pinion_teeth * qdot[PINION], -final_pinion_teeth * qdot[PINION0]])
    return phase, rate


class Forces(eqx.Module):
    """Generalised forces on the 20 coordinates, element by element (N or N m)."""

    couplings: Float[Array, "4 20"]  # one row per torsional coupling in COUPLINGS order
    bearings: Float[Array, " 20"]
    meshes: Float[Array, "2 20"]  # -F_mj G_j
    external: Float[Array, " 20"]
    mesh: MeshState

    def total(self):
        return self.couplings.sum(0) + self.bearings + self.meshes.sum(0) + self.external


def forces(t, q, qdot, m: TwoSpeedArrays) -> Forces:
    """Every generalised force, kept apart so the third law can be checked element by element."""
    D = jnp.asarray(INCIDENCE)
    torque = m.coupling_stiffness * (D @ q) + m.coupling_damping * (D @ qdot)
    couplings = -D * torque[:, None]
    mask = jnp.asarray(TRANSLATION_MASK)
    bearings = -mask * (m.bearing_stiffness * q + m.bearing_damping * qdot)
    ms = mesh_state(t, q, qdot, m)
    meshes = -ms.force[:, None] * m.G
    return Forces(couplings, bearings, meshes, m.external_force, ms)


def vector_field(t, y, m: TwoSpeedArrays):
    """dy/dt for y = [q, qdot] (diffrax convention `f(t, y, args)`), engaged gear `m.gear`.

    Units: t in s; q in rad / m; returns [qdot, qddot]. With `m` prepared (`prepare`) the
    operators are read, otherwise derived on the fly: the same numbers either way.
    """
    q, qdot = y[:N_DOF], y[N_DOF:]
    # The linear part as one (20 x 40) product, assembled from the same elements as `forces`
    # (tests check they agree): a few large ops instead of many small ones, which is what
    # XLA's CPU backend runs fastest, batched or not.
    ms = mesh_state(t, q, qdot, m)
    acc = acceleration(y, ms, m)
    return jnp.concatenate([qdot[:SLEEVE], qdot[PINION : PINION + 1], qdot[SLEEVE + 1 :], acc])


def acceleration(y, ms: MeshState, m: TwoSpeedArrays):
    """qddot (20,) from the state and the mesh forces: M^-1 (F_ext - K_L q - C_L qdot - F_m G), row 1 := row 4."""
    ops = m._operators()
    return ops.external - ops.linear @ y - ops.mesh @ ms.force


def body_accelerations(t, y, m: TwoSpeedArrays):
    """Translational accelerations (12,) in m/s^2: (x, y, z) of p_n, g_n, p0, g0 (the order of `BODIES`).

    The Fig. 6 quantity of docs/model.md, specification S6: x, y radial, z axial; input shaft = p_n,
    intermediate = p0 (and g_n), output = g0.
    """
    q, qdot = y[:N_DOF], y[N_DOF:]
    return acceleration(y, mesh_state(t, q, qdot, m), m)[TRANSLATIONS]


def stiffness_matrix(m: TwoSpeedArrays, contact=(1.0, 1.0)):
    """Linear stiffness K_L + sum_j c_j k_0j G_j G_j^T (20 x 20, N/m, N m/rad); `contact` selects meshes."""
    K, _ = linear_matrices(m.coupling_stiffness, m.coupling_damping, m.bearing_stiffness, m.bearing_damping)
    return K + jnp.einsum("j,j,ja,jb->ab", jnp.asarray(contact), m.mesh_stiffness, m.G, m.G)


def _null_basis(m: TwoSpeedArrays):
    """Orthonormal basis (2, 20) of the engaged null space: the slaved theta_s and the rigid mode rho."""
    e1 = jnp.zeros(N_DOF).at[SLEEVE].set(1.0)
    r = m.rho.at[SLEEVE].set(0.0)
    return jnp.stack([e1, r / jnp.linalg.norm(r)])


def rigid_acceleration(m: TwoSpeedArrays):
    """Uniform acceleration of the rigid mode psiddot = (T_m - rho_v T_load)/J_psi (rad/s^2); 0 when balanced."""
    return (m.rho @ m.external_force) / (m.rho @ (m.mass * m.rho))


def static_equilibrium(m: TwoSpeedArrays):
    """State y* (40,) of static equilibrium: teeth in contact on the loaded flank, e = e_0, k = k_0, qdot = 0.

    Solves K_tot q = F_ext + sum_j k_0j (sign(T_m) s + e_0) G_j (docs/model.md, specification S3) on the
    complement of the null space {theta_s, rho} (K_tot + c B^T B is then positive definite:
    an unrolled Cholesky), so q has no rigid component. For an
    unbalanced load the d'Alembert load -M rho psiddot of the uniformly accelerating
    chain is included (quasi-static deflection). Then theta_s := theta_p.
    """
    K = stiffness_matrix(m)
    side = jnp.where(m.motor_torque >= 0, 1.0, -1.0)
    rhs = m.external_force + (m.mesh_stiffness * (side * m.backlash + m.ste_mean)) @ m.G
    rhs = rhs - m.mass * m.rho * rigid_acceleration(m)
    B = _null_basis(m)
    scale = jnp.trace(K) / N_DOF
    # written-out Cholesky, not LAPACK: batched over a swept stiffness, LAPACK deadlocks XLA's CPU pool
    q = cholesky_solve(K + scale * B.T @ B, rhs - B.T @ (B @ rhs))
    q = q.at[SLEEVE].set(q[PINION])
    return jnp.concatenate([q, jnp.zeros(N_DOF)])


def remove_rigid_motion(y, m: TwoSpeedArrays):
    """Project the rigid-body mode out of q (Euclidean) and out of qdot (mass-weighted, p_psi = 0)."""
    q, qdot = y[:N_DOF], y[N_DOF:]
    r = m.rho
    q = q - r * (r @ q) / (r @ r)
    qdot = qdot - r * (r @ (m.mass * qdot)) / (r @ (m.mass * r))
    return jnp.concatenate([q.at[SLEEVE].set(q[PINION]), qdot.at[SLEEVE].set(qdot[PINION])])


def energy(t, y, m: TwoSpeedArrays):
    """Mechanical energy H = T + V_L + sum_j k_j(t) V(x_mj) - F_ext . q (J), docs/model.md, specification S7.5-S7.6.

    V is the dead-zone potential (exact or smooth), so dH/dt = `power(t, y, m)`
    when the external torques are constant.
    """
    q, qdot = y[:N_DOF], y[N_DOF:]
    kinetic = 0.5 * jnp.sum(m.mass * qdot**2)
    D = jnp.asarray(INCIDENCE)
    elastic = 0.5 * jnp.sum(m.coupling_stiffness * (D @ q) ** 2) + 0.5 * m.bearing_stiffness * jnp.sum(
        jnp.asarray(TRANSLATION_MASK) * q**2
    )
    ms = mesh_state(t, q, qdot, m)
    mesh_potential = jnp.sum(ms.stiffness * mesh.deadzone_energy(ms.x, m.backlash, smooth=m.smooth, width=m.deadzone_width))
    return kinetic + elastic + mesh_potential - m.external_force @ q


def power(t, y, m: TwoSpeedArrays):
    """dH/dt from damping and parametric excitation (W), docs/model.md, specification S7.6:

    sum_j [kdot_j V_j - k_j f_j edot_j - c_mj g_j xdot_mj (xdot_mj + edot_j)] - qdot^T C_L qdot,
    with g_j the contact gate (1 unless `gate_damping`).
    """
    q, qdot = y[:N_DOF], y[N_DOF:]
    ms = mesh_state(t, q, qdot, m)
    kw = dict(smooth=m.smooth, width=m.deadzone_width)
    f = mesh.deadzone(ms.x, m.backlash, **kw)
    viscous = ms.force - ms.stiffness * f
    parametric = ms.stiffness_rate * mesh.deadzone_energy(ms.x, m.backlash, **kw) - ms.stiffness * f * ms.ste_rate
    D = jnp.asarray(INCIDENCE)
    chain_loss = jnp.sum(m.coupling_damping * (D @ qdot) ** 2) + m.bearing_damping * jnp.sum(
        jnp.asarray(TRANSLATION_MASK) * qdot**2
    )
    return jnp.sum(parametric - viscous * (ms.xdot + ms.ste_rate)) - chain_loss


def project_tangent(v, m: TwoSpeedArrays):
    """Remove the rigid-body direction from a tangent (mass-orthogonally, in q and qdot) and slave theta_s.

    docs/model.md, specification S6: without this the neutral rigid mode adds a spurious exponent 0, and the
    slaved coordinate keeps a constant offset that pulls the estimate toward 0.
    """
    r, M = m.rho, m.mass
    dq, dv = v[:N_DOF], v[N_DOF:]
    dq = dq - r * (r @ (M * dq)) / (r @ (M * r))
    dv = dv - r * (r @ (M * dv)) / (r @ (M * r))
    return jnp.concatenate([dq.at[SLEEVE].set(dq[PINION]), dv.at[SLEEVE].set(dv[PINION])])


def scaled_tangent(v, m: TwoSpeedArrays):
    """The dimensionless tangent of docs/model.md, specification S5 (q_k / L_k, qdot_k / (L_k omega_c)), theta_s left out."""
    keep = jnp.asarray(np.arange(N_DOF) != SLEEVE, dtype=v.dtype)
    L = m.length_scale
    return jnp.concatenate([keep * v[:N_DOF] / L, keep * v[N_DOF:] / (L * m.omega_c)])


def mesh_period(params: Params, gear: int, rpm) -> np.ndarray:
    """T_hn = 2 pi / w_hn = 60 / (z_pn N_p) (s; 2 pi times that with `mesh_frequency_model='eq3_literal'`), host side."""
    z = getattr(params, f"pinion_teeth_{check_gear(gear)}")
    return 2.0 * np.pi / float(_MESH_CYCLE[params.mesh_frequency_model]) * 60.0 / (z * np.asarray(rpm, dtype=float))


class TwoSpeed(Model):
    """The two-speed transmission in gear `gear` at input speed `rpm`: the model every tool runs.

    Fields: `params` (`Params`, SI units), `gear` (1 or 2, static: the engaged stage) and
    `rpm` (input pinion speed, rev/min: the operating leaf `bifurcation(rpm=...)` sweeps).
    Observables X_mn = x_mn / s and X_m0 (named `Xm<gear>`, `Xm0`), with rates
    xdot / (s omega_c); extra outputs the translational accelerations of the four gear bodies
    (`acc_<x|y|z>_<p|g|p0|g0>`, m/s^2). Defaults of docs/model.md, specification S5: RK4 with N = max(128,
    ceil(T_hn / h_max)) steps per mesh period (h_max = 2 us in 1st gear, 1 us in 2nd), a
    transient of max(0.1 s, 300 T_hn) (max(20 ms, 200 T_hn) per continuation step), a record of
    max(300, 4 z_gn) mesh periods in whole intermediate-shaft periods.
    """

    params: Params = eqx.field(default_factory=Params)
    gear: int = eqx.field(default=2, static=True)
    rpm: float = 3000.0

    name: ClassVar[str] = "twospeed"
    speed_axis: ClassVar[str] = "rpm"
    time_unit: ClassVar[str] = "s"
    exponent_unit: ClassVar[str] = "1/s"
    bound: ClassVar[float] = DIVERGENCE_BOUND

    def __check_init__(self):
        if not isinstance(self.params, Params):
            raise ParameterError(f"the twospeed model takes Params, got {type(self.params).__name__}")
        check_gear(self.gear)
        check_speed(self.rpm)
        if not isinstance(self.rpm, jax.core.Tracer) and np.ndim(self.rpm) != 0:
            raise ParameterError(f"rpm = {self.rpm!r} is not allowed: a model runs at one speed (sweep speeds "
                                 "with bifurcation(rpm=...))")

    def check_operating(self, name: str, values) -> None:
        check_speed(values)

    @property
    def observables(self) -> tuple[str, ...]:
        return (f"Xm{self.gear}", "Xm0")

    def observable_meaning(self, name: str) -> tuple[str, float | None, str]:
        """Xm<j> = x_mj / s: the mesh deflection along the line of action over the half backlash s."""
        if name not in self.observables:
            raise ParameterError(f"observable {name!r} is not one of {', '.join(self.observables)} (gear {self.gear})")
        s = float(self.params.backlash)
        return f"x_m{name[2:]} / s (s = {s * 1e6:.4g} um, half backlash)", s, "m"

    @property
    def extra_outputs(self) -> tuple[str, ...]:
        return tuple(f"acc_{a}_{b}" for b in BODY_NAMES for a in AXES)

    @property
    def output_units(self) -> tuple[str, ...]:
        return ("1", "1") + ("m/s^2",) * len(TRANSLATIONS)

    @property
    def coordinates(self) -> tuple[str, ...]:
        return COORDINATES

    @property
    def state_names(self) -> tuple[str, ...]:
        return COORDINATES + tuple(c + "_dot" for c in COORDINATES)

    @property
    def operating_units(self) -> dict[str, str]:
        return {"rpm": "rev/min"}

    def arrays(self) -> TwoSpeedArrays:
        return assemble(self.params, self.gear, self.rpm)

    def prepare(self, args: TwoSpeedArrays) -> TwoSpeedArrays:
        return prepare(args)

    def vector_field(self, t, y, args: TwoSpeedArrays):
        return vector_field(t, y, args)

    def initial_state(self, args: TwoSpeedArrays):
        return static_equilibrium(args)

    def lane_form(self, args: TwoSpeedArrays, coefficients: tuple[str, ...] = ()):
        from jaxgear.models import twospeed_lanes  # it builds on this module

        return twospeed_lanes.lane_form(args, coefficients)

    def lane_dependence(self, name: str) -> str:
        from jaxgear.models import twospeed_lanes

        return twospeed_lanes.lane_dependence(name)

    def period(self, args: TwoSpeedArrays):
        return args.mesh_period

    def forcing_rate(self, args: TwoSpeedArrays):
        return args.mesh_frequency[0]

    def observe(self, t, y, args: TwoSpeedArrays):
        ms = mesh_state(t, y[:N_DOF], y[N_DOF:], args)
        return ms.x / args.backlash, ms.xdot / (args.backlash * args.omega_c)

    def rate_factor(self, args: TwoSpeedArrays):
        return args.omega_c  # Xdot is in units of s omega_c

    def contact_margins(self, t, y, args: TwoSpeedArrays):
        """X - 1 and X + 1 of each mesh (drive flank lost below 0; back flank struck below 0), half backlashes."""
        X, Xdot = self.observe(t, y, args)
        rate = Xdot * args.omega_c
        return jnp.concatenate([X - 1.0, X + 1.0]), jnp.concatenate([rate, rate])

    def extras(self, t, y, args: TwoSpeedArrays):
        return body_accelerations(t, y, args)

    def output_values(self, t, y, args: TwoSpeedArrays):
        # one mesh state for both the observables and the accelerations
        ms = mesh_state(t, y[:N_DOF], y[N_DOF:], args)
        acc = acceleration(y, ms, args)[TRANSLATIONS]
        value = jnp.concatenate([ms.x / args.backlash, acc])
        return value, jnp.concatenate([ms.xdot / (args.backlash * args.omega_c), jnp.zeros_like(acc)])

    def perturb(self, args: TwoSpeedArrays, y, key):
        """Mesh displacements within +-2 half backlashes and rates within +-1 (units of s omega_c), rigid part removed."""
        a, b = jax.random.split(key)
        dx = jax.random.uniform(a, (2,), minval=-2.0, maxval=2.0) * args.backlash
        dv = jax.random.uniform(b, (2,), minval=-1.0, maxval=1.0) * args.backlash * args.omega_c
        # displace each mesh along its own gradient: delta x_mj = dx_j (the G_j are nearly orthogonal)
        Ginv = pseudo_inverse_rows(args.G)  # (20, 2), no LAPACK (see integrate.linalg)
        return remove_rigid_motion(y + jnp.concatenate([Ginv @ dx, Ginv @ dv]), args)

    def default_steps(self, points=None, multiple: int = 32) -> np.ndarray:
        """N = max(128, ceil(T_hn / h_max)), rounded up to a multiple of `multiple`, at each point."""
        T = mesh_period(self.params, self.gear, self._points(points, "rpm"))
        n = np.maximum(MIN_STEPS_PER_PERIOD, np.ceil(T / MAX_STEP[self.gear] - 1e-9))
        n = multiple * np.ceil(n / multiple)
        return np.broadcast_to(n.astype(np.int64), self._shape(points) or np.shape(n)).copy()

    def default_transient(self, points=None, continuation: bool = False) -> np.ndarray:
        """max(0.1 s, 300 T_hn) from the static equilibrium; max(20 ms, 200 T_hn) per continuation step."""
        T = mesh_period(self.params, self.gear, self._points(points, "rpm"))
        seconds, periods = (0.02, 200) if continuation else (0.1, 300)
        n = np.maximum(periods, np.ceil(seconds / T - 1e-9)).astype(np.int64)
        return np.broadcast_to(n, self._shape(points) or np.shape(n)).copy()

    def default_record(self) -> int:
        """max(300, 4 z_gn) mesh periods, rounded up to whole intermediate-shaft periods z_gn."""
        z_g = getattr(self.params, f"gear_teeth_{self.gear}")
        return z_g * math.ceil(max(300, 4 * z_g) / z_g)

    def settle_history(self) -> int:
        """Orbits of up to one turn of the gear of the engaged mesh (z_g periods): its response repeats per turn."""
        return int(getattr(self.params, f"gear_teeth_{self.gear}"))

    def tangent_start(self, args: TwoSpeedArrays):
        """Along the active mesh's gradient (one backlash of x_mn)."""
        return jnp.concatenate([args.G[0] / jnp.sum(args.G[0] ** 2) * args.backlash, jnp.zeros(N_DOF)])

    def tangent_project(self, v, args: TwoSpeedArrays):
        return project_tangent(v, args)

    def tangent_norm(self, v, args: TwoSpeedArrays):
        return scaled_tangent(v, args)

    def is_chaotic(self, mle, mle_per_period):
        # docs/model.md, specification S6: regular motion gives -4 to -60 1/s with finite-time scatter of ~10 1/s
        return (mle_per_period > 0.01) & (mle > 50.0)

    def objective_names(self) -> list[str]:
        """PPV/RMS/RMS-of-the-fluctuation of every output, then the RMS accelerations per axis and overall."""
        return super().objective_names() + [f"rms_acc_{a}" for a in AXES] + ["rms_acc"]

    def objective(self, name: str, moments: Moments, args):
        if name == "rms_acc" or (name.startswith("rms_acc_") and name[len("rms_acc_"):] in AXES):
            acc_ms = moments.mean_square[2:].reshape(len(BODY_NAMES), len(AXES))
            if name == "rms_acc":
                return jnp.sqrt(jnp.mean(acc_ms))
            return jnp.sqrt(jnp.mean(acc_ms[:, AXES.index(name[-1])]))
        return super().objective(name, moments, args)

    def objective_unit(self, name: str) -> str:
        return "m/s^2" if name.startswith("rms_acc") else super().objective_unit(name)

    def check_objective(self, name: str) -> str:
        names = self.objective_names()
        if name not in names:
            raise ParameterError(f"objective {name!r} is not available in gear {self.gear}: choose one of "
                                 f"{', '.join(names)}")
        return name

    def label(self) -> str:
        return f"gear {self.gear} at {float(self.rpm):g} rpm"

    def describe(self, args: TwoSpeedArrays) -> dict:
        return dict(gear=self.gear, rpm=float(self.rpm),
                    mesh_frequency_hz=float(args.mesh_frequency[0]) / (2 * np.pi),
                    final_mesh_frequency_hz=float(args.mesh_frequency[1]) / (2 * np.pi),
                    time_scale=float(args.mesh_period), length_scale=float(args.backlash),
                    display_periods=2 * int(getattr(self.params, f"gear_teeth_{self.gear}")))
