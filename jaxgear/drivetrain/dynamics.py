"""The equations of motion of an assembled drivetrain: arrays, vector field, static equilibrium.

With q the vibration about the nominal rigid rotation rho Omega t (`assembly`), y = [q, qdot]:

    M qddot = F_ext - K_L q - C_L qdot - sum_j F_mj G_j,
    F_mj    = k_j(t) f(x_mj; s_j) + c_mj xdot_mj,     x_mj = G_j . q - e_j(t),  xdot_mj = G_j . qdot - edot_j(t),
    k_j(t)  = k_0j (1 + cos(Phi_j + phi_kj) / R_j + sum_h ...),   e_j(t) = e_0j + E_j cos(Phi_j + phi_ej) + sum_h ...,

with the mesh phase from time, Phi_j = w_hj t (`assembly.mesh_frequencies`: exact tooth ratios
through the train), f the dead zone of half width s_j (`jaxgear.physics.mesh`), c_mj = 2 zeta_j
sqrt(k_0j m_ej), F_ext = T_m e_motor - T_load e_load and the balanced load T_load = T_m / rho_load
(the rigid mode neither accelerates nor drifts: rho . F_ext = 0). These are the equations of
`jaxgear.models.twospeed` for any train; for the paper's transmission the two agree to rounding
(tests/test_drivetrain.py).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.drivetrain import assembly
from jaxgear.drivetrain.components import Drivetrain
from jaxgear.integrate.linalg import cholesky_solve
from jaxgear.physics import excitation, mesh

__all__ = ["DrivetrainArrays", "motor_torque_at", "loaded_flanks", "assemble", "vector_field", "acceleration", "mesh_deflections", "static_equilibrium",
           "remove_rigid_motion", "project_tangent", "energy", "power"]


class DrivetrainArrays(eqx.Module):
    """A drivetrain at one motor speed, as the arrays its vector field reads (SI units)."""

    mass: Float[Array, " n"]  # kg m^2 or kg
    stiffness: Float[Array, "n n"]  # K_L
    damping: Float[Array, "n n"]  # C_L
    G: Float[Array, "m n"]
    rho: Float[Array, " n"]
    external_force: Float[Array, " n"]  # N m
    mesh_stiffness: Float[Array, " m"]  # k_0j, N/m
    mesh_damping: Float[Array, " m"]  # c_mj, N s/m
    mesh_frequency: Float[Array, " m"]  # w_hj, rad/s
    tvms_ratio: Float[Array, " m"]
    tvms_phase: Float[Array, " m"]
    tvms_harmonics: Float[Array, "m h 2"]
    ste_mean: Float[Array, " m"]
    ste_amplitude: Float[Array, " m"]
    ste_phase: Float[Array, " m"]
    ste_harmonics: Float[Array, "m h 2"]
    backlash: Float[Array, " m"]
    flank: Float[Array, " m"]  # +1 / -1: the sign of x_m on the flank a positive motor torque loads
    motor_torque: Float[Array, ""]
    deadzone_width: Float[Array, ""]
    smooth: bool = eqx.field(static=True)
    gate_damping: bool = eqx.field(static=True)


def _stacked_harmonics(rows) -> jnp.ndarray:
    """Per-mesh harmonic tables (H_j, 2) padded with zeros to one (m, H, 2) array."""
    H = max([r.shape[0] for r in rows] + [0])
    return jnp.stack([jnp.concatenate([r, jnp.zeros((H - r.shape[0], 2))]) for r in rows])


def motor_torque_at(dt: Drivetrain, rpm, lay: assembly.Layout | None = None):
    """The motor torque T_m (N m) at motor speed `rpm` (rev/min): the constant one, the torque curve's value
    (linear between its points), or what the road needs there (`RoadLoad`: T_road |rho_load|, power balanced)."""
    if dt.road is not None:
        lay = lay or assembly.Layout(dt)
        ratio = jnp.abs(assembly.rigid_mode(dt, lay)[lay.rotation[dt.load]])
        return dt.road.wheel_torque(ratio * 2.0 * jnp.pi * rpm / 60.0) * ratio
    if dt.torque_curve is not None:
        return jnp.interp(rpm, dt.torque_curve[:, 0], dt.torque_curve[:, 1])
    return dt.motor_torque


def assemble(dt: Drivetrain, rpm, motor_torque, *, smooth: bool = False, deadzone_width=1e-3,
             gate_damping: bool = False, flank: tuple[float, ...] | None = None) -> DrivetrainArrays:
    """The arrays of `dt` at motor speed `rpm` (rev/min) and motor torque `motor_torque` (N m), balanced load;
    `flank` the loaded flanks (default `loaded_flanks(dt)`: give them where dt's numbers are traced)."""
    lay = assembly.Layout(dt)
    K, C = assembly.linear_matrices(dt, lay)
    rho = assembly.rigid_mode(dt, lay)
    T_m = jnp.asarray(motor_torque, dtype=jnp.float64)
    load = lay.rotation[dt.load]
    F = jnp.zeros(lay.n).at[lay.rotation[dt.motor]].set(T_m).at[load].add(-T_m / rho[load])
    ms = dt.meshes
    stack = lambda name: jnp.stack([getattr(m, name) for m in ms])  # noqa: E731
    return DrivetrainArrays(
        mass=assembly.mass_matrix(dt, lay), stiffness=K, damping=C, G=assembly.mesh_gradients(dt, lay), rho=rho,
        external_force=F, mesh_stiffness=stack("stiffness"), mesh_damping=assembly.mesh_damping(dt, lay),
        mesh_frequency=assembly.mesh_frequencies(dt, rpm, lay), tvms_ratio=stack("tvms_ratio"),
        tvms_phase=stack("tvms_phase"), tvms_harmonics=_stacked_harmonics([m.tvms_harmonics for m in ms]),
        ste_mean=stack("ste_mean"), ste_amplitude=stack("ste_amplitude"), ste_phase=stack("ste_phase"),
        ste_harmonics=_stacked_harmonics([m.ste_harmonics for m in ms]), backlash=stack("backlash"),
        flank=jnp.asarray(loaded_flanks(dt, lay) if flank is None else flank, dtype=jnp.float64),
        motor_torque=T_m, deadzone_width=jnp.asarray(deadzone_width, dtype=jnp.float64), smooth=bool(smooth),
        gate_damping=bool(gate_damping))


def loaded_flanks(dt: Drivetrain, lay: assembly.Layout | None = None) -> tuple[float, ...]:
    """The sign of x_m on the flank a positive motor torque loads, mesh by mesh (`static_equilibrium`).

    From the train's own statics, on the host: the linear static state under T_m = 1 N m (every mesh in
    contact at k_0, no backlash, no STE), (K_L + sum_j k_0j G_j G_j^T) q = F_ext on the complement of rho, and
    flank_j = sign(G_j . q): whichever member drives (a pinion, a gear downstream of it, a planet between its
    sun and its ring, a held sun). A mesh that carries no load there (|x| below 1e-9 of the largest) takes
    the pinion-drives rule, side sign(rho_p). Needs the description's numbers (not traced ones): a model
    passes those of its description (`DrivetrainModel.arrays`)."""
    lay = lay or assembly.Layout(dt)
    A = assembly.stiffness_in_contact(dt, lay)
    G = np.asarray(assembly.mesh_gradients(dt, lay))
    rho = np.asarray(assembly.rigid_mode(dt, lay))
    load = lay.rotation[dt.load]
    F = np.zeros(lay.n)
    F[lay.rotation[dt.motor]] += 1.0
    F[load] -= 1.0 / rho[load]
    b = rho / np.linalg.norm(rho)
    x = G @ np.linalg.solve(A + np.trace(A) / lay.n * np.outer(b, b), F - b * (b @ F))
    rule = np.array([m.side * np.sign(rho[lay.rotation[m.pinion]]) for m in dt.meshes])
    loaded = np.abs(x) > 1e-9 * max(np.abs(x).max(), 1e-300)
    return tuple(float(v) for v in np.where(loaded, np.sign(x), rule))


def _excitation(t, a: DrivetrainArrays):
    phase, rate = a.mesh_frequency * t, a.mesh_frequency
    k, kdot = jax.vmap(excitation.tvms)(phase, rate, a.mesh_stiffness, a.tvms_ratio, a.tvms_phase, a.tvms_harmonics)
    e, edot = jax.vmap(excitation.ste)(phase, rate, a.ste_mean, a.ste_amplitude, a.ste_phase, a.ste_harmonics)
    return k, kdot, e, edot


def mesh_deflections(t, q, qdot, a: DrivetrainArrays):
    """(x_m, xdot_m, k, F_m) of every mesh at time t, time-based phase."""
    k, _, e, edot = _excitation(t, a)
    x = a.G @ q - e
    xdot = a.G @ qdot - edot
    force = mesh.mesh_force(x, xdot, k, a.mesh_damping, a.backlash, smooth=a.smooth, width=a.deadzone_width,
                            gate=a.gate_damping)
    return x, xdot, k, force


def acceleration(q, qdot, force, a: DrivetrainArrays):
    """qddot = M^-1 (F_ext - K_L q - C_L qdot - G^T F_m) (rad/s^2, m/s^2) from the mesh forces F_m (N)."""
    return (a.external_force - a.stiffness @ q - a.damping @ qdot - a.G.T @ force) / a.mass


def vector_field(t, y, a: DrivetrainArrays):
    """dy/dt for y = [q, qdot] (t in s; q in rad and m)."""
    n = a.mass.shape[0]
    q, qdot = y[:n], y[n:]
    _, _, _, force = mesh_deflections(t, q, qdot, a)
    return jnp.concatenate([qdot, acceleration(q, qdot, force, a)])


def remove_rigid_motion(y, a: DrivetrainArrays):
    """y with the rigid rotation projected out: of q (Euclidean) and of qdot (mass-weighted: no rigid momentum)."""
    n = a.mass.shape[0]
    q, qdot, r = y[:n], y[n:], a.rho
    q = q - r * (r @ q) / (r @ r)
    qdot = qdot - r * (r @ (a.mass * qdot)) / (r @ (a.mass * r))
    return jnp.concatenate([q, qdot])


def project_tangent(v, a: DrivetrainArrays):
    """A tangent with the neutral rigid direction removed, mass-orthogonally in q and in qdot (no spurious 0 exponent)."""
    n = a.mass.shape[0]
    r, M = a.rho, a.mass
    dq, dv = v[:n], v[n:]
    dq = dq - r * (r @ (M * dq)) / (r @ (M * r))
    dv = dv - r * (r @ (M * dv)) / (r @ (M * r))
    return jnp.concatenate([dq, dv])


def static_equilibrium(a: DrivetrainArrays):
    """y* of static equilibrium: teeth on the loaded flank, e = e_0, k = k_0, qdot = 0, no rigid component.

    The flank a mesh's teeth are pressed on follows the power flow (`loaded_flanks`: where the pinion
    drives, the torque reaching it has the sign of T_m rho_p and the mesh torque on it, -F side r_p
    cos(beta), balances it, so F and x_m have the sign of sign(T_m) sign(rho_p) side). Solves
    (K_L + sum_j k_0j G_j G_j^T) q = F_ext + sum_j k_0j (sign(T_m) flank_j s_j + e_0j) G_j on the
    complement of rho (the matrix plus c b b^T, b = rho / |rho|, is positive definite: an unrolled
    Cholesky, no LAPACK inside a batched program)."""
    n = a.mass.shape[0]
    K = a.stiffness + a.G.T @ (a.mesh_stiffness[:, None] * a.G)
    side = jnp.where(a.motor_torque >= 0, 1.0, -1.0)
    rhs = a.external_force + (a.mesh_stiffness * (side * a.flank * a.backlash + a.ste_mean)) @ a.G
    b = a.rho / jnp.linalg.norm(a.rho)
    scale = jnp.trace(K) / n
    q = cholesky_solve(K + scale * jnp.outer(b, b), rhs - b * (b @ rhs))
    return jnp.concatenate([q, jnp.zeros(n)])


def energy(t, y, a: DrivetrainArrays):
    """H = T + V_L + sum_j k_j(t) V(x_mj) - F_ext . q (J): conserved without damping and with constant k and e.

    V is the dead-zone potential (dV/dx = f), so contact loss and impacts conserve it too."""
    n = a.mass.shape[0]
    q, qdot = y[:n], y[n:]
    x, _, k, _ = mesh_deflections(t, q, qdot, a)
    V = mesh.deadzone_energy(x, a.backlash, smooth=a.smooth, width=a.deadzone_width)
    return 0.5 * qdot @ (a.mass * qdot) + 0.5 * q @ (a.stiffness @ q) + k @ V - a.external_force @ q


def power(t, y, a: DrivetrainArrays):
    """dH/dt along the motion (W): the parametric excitation's work less the dissipation,

    sum_j [kdot_j V_j - k_j f_j edot_j - c_mj g_j xdot_mj (xdot_mj + edot_j)] - qdot^T C_L qdot,
    g_j the contact gate (1 unless `gate_damping`)."""
    n = a.mass.shape[0]
    q, qdot = y[:n], y[n:]
    k, kdot, e, edot = _excitation(t, a)
    x, xdot = a.G @ q - e, a.G @ qdot - edot
    kw = dict(smooth=a.smooth, width=a.deadzone_width)
    f = mesh.deadzone(x, a.backlash, **kw)
    viscous = mesh.mesh_force(x, xdot, k, a.mesh_damping, a.backlash, gate=a.gate_damping, **kw) - k * f
    parametric = kdot * mesh.deadzone_energy(x, a.backlash, **kw) - k * f * edot
    return jnp.sum(parametric - viscous * (xdot + edot)) - qdot @ (a.damping @ qdot)
