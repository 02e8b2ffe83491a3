"""A described drivetrain in the lane-major layout of `integrate.lanes`: its sweeps step as one (n, L) system.

The vector field of `dynamics` split as the lane engine wants it:

    d q/dt    = qdot
    d qdot/dt = -M^-1 [K_L, C_L] y + M^-1 F_ext - M^-1 G^T F_m(t, G q, G qdot)

so A = -M^-1 [K_L, C_L] (n x 2n), c = M^-1 F_ext, B = -M^-1 G^T (n x m), P = [G 0; 0 G] (2m x 2n) and
phi the m mesh forces. Every coupling's and every support entry's stiffness and damping enters K_L or C_L
linearly, theta U with a unit pattern U fixed by the layout (`units`): sweeping one is the affine split
theta A_theta, A_theta = -M^-1 U. The meshes' stiffness, damping ratio, backlash and excitation, the motor
torque and the speed enter only c and phi ("forcing"); masses, inertias, radii and angles change A, B and P
("general": such a sweep vmaps the point vector field).

The excitation is evaluated with `physics.sincos` (one sin/cos pair per mesh, shifted to each series' phase
by the angle-addition formulas): `physics.excitation`'s k(Phi), e(Phi) to a few ulps.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.drivetrain import assembly
from jaxgear.drivetrain.components import Drivetrain
from jaxgear.integrate.lanes import LaneForm
from jaxgear.physics import mesh
from jaxgear.physics.sincos import sincos

__all__ = ["MeshForcing", "lane_form", "lane_dependence", "units", "FORCING_FIELDS"]

# mesh fields that enter only the force (and the observables' scale): their sweeps share the matrices
FORCING_FIELDS = frozenset({"stiffness", "damping_ratio", "damping", "backlash", "tvms_ratio", "tvms_phase", "ste_mean",
                            "ste_amplitude", "ste_phase"})


def lane_dependence(name: str) -> str:
    """How a swept leaf enters the lane form: "forcing", "affine" or "general" (`integrate.lanes.DEPENDENCE`)."""
    if name in ("rpm", "motor_torque", "motor_torque_curve", "deadzone_width") or name.startswith("road_load."):
        return "forcing"
    table, _, rest = name.partition(".")
    field = rest.rpartition(".")[2]
    if table == "mesh" and field in FORCING_FIELDS:
        return "forcing"
    if table in ("coupling", "support") and (field.startswith("stiffness") or field.startswith("damping")):
        return "affine"
    return "general"


def units(dt: Drivetrain, lay: assembly.Layout, name: str) -> np.ndarray:
    """U (n x 2n): the pattern [dK, dC] a unit of the coupling or support leaf `name` adds to [K_L, C_L]
    (a JAX array for a pin on a carrier: it holds the pin's radius and angle)."""
    n = lay.n
    U = np.zeros((n, 2 * n))
    table, _, rest = name.partition(".")
    component, _, field = rest.rpartition(".")
    column = 0 if field.startswith("stiffness") else n
    if table == "coupling":
        c = next(c for c in dt.couplings if c.name == component)
        d = assembly.coupling_incidence(c, lay)
        U[:, column:column + n] = np.outer(d, d)
        return U
    s = next(s for s in dt.supports if s.name == component)
    axes = dt.body(s.body).axes
    which = field.partition("_")[2]  # "" (isotropic), "x" (per axis) or "xy" (a matrix entry)
    E = np.zeros((len(axes), len(axes)))  # the unit entry of the support's block over its body's axes
    for a, b in ([(a, a) for a in axes] if not which else [(which[0], which[-1])]):
        if a in axes and b in axes:
            E[axes.index(a), axes.index(b)] = E[axes.index(b), axes.index(a)] = 1.0
    if s.carrier is None:
        B = assembly.support_incidence(dt, s, lay, array=np)
        U[:, column:column + n] = B.T @ E @ B
        return U
    B = assembly.support_incidence(dt, s, lay)  # a pin's place on its carrier: a leaf, traced within a sweep
    return jnp.asarray(U).at[:, column:column + n].set(B.T @ jnp.asarray(E) @ B)


class MeshForcing(eqx.Module):
    """What the mesh forces and the observables read besides G q, G qdot: one entry per mesh (lanes last)."""

    frequency: Float[Array, " m"]  # w_hj, rad/s
    stiffness: Float[Array, " m"]  # k_0j, N/m
    damping: Float[Array, " m"]  # c_mj, N s/m
    inv_ratio: Float[Array, " m"]  # 1 / R_j (0: constant stiffness)
    tvms_rotation: Float[Array, "2 m"]  # (cos, sin) of the TVMS phase offsets
    tvms_harmonics: Float[Array, "m h 2"]
    ste_mean: Float[Array, " m"]
    ste_amplitude: Float[Array, " m"]
    ste_rotation: Float[Array, "2 m"]
    ste_harmonics: Float[Array, "m h 2"]
    backlash: Float[Array, " m"]
    deadzone_width: Float[Array, ""]
    rate_scale: Float[Array, " m"]  # s_j omega_c: the unit of Xdot
    smooth: bool = eqx.field(static=True)
    gate_damping: bool = eqx.field(static=True)


def _series(phase, coeffs):
    """sum_h (a_h cos h Phi + b_h sin h Phi) and its Phi-derivative, h = 2, 3, ...; coeffs (m, H, 2, L)."""
    value = slope = jnp.zeros_like(phase)
    for i in range(coeffs.shape[1]):
        h = float(i + 2)
        s, c = sincos(h * phase)
        a, b = coeffs[:, i, 0], coeffs[:, i, 1]
        value = value + a * c + b * s
        slope = slope + h * (b * c - a * s)
    return value, slope


def _excitation(t, f: MeshForcing):
    """k, e, edot (m, L) at times t (L,)."""
    phase = f.frequency * t
    sin, cos = sincos(phase)
    cos_k = cos * f.tvms_rotation[0] - sin * f.tvms_rotation[1]  # cos(Phi + phi_k)
    cos_e = cos * f.ste_rotation[0] - sin * f.ste_rotation[1]
    sin_e = sin * f.ste_rotation[0] + cos * f.ste_rotation[1]
    k_extra, _ = _series(phase, f.tvms_harmonics)
    e_extra, e_slope = _series(phase, f.ste_harmonics)
    k = f.stiffness * (1.0 + cos_k * f.inv_ratio + k_extra)
    e = f.ste_mean + f.ste_amplitude * cos_e + e_extra
    edot = f.frequency * (-f.ste_amplitude * sin_e + e_slope)
    return k, e, edot


def mesh_force(t, z, f: MeshForcing):
    """F_mj (m, L) from z = [G q; G qdot] (2m, L): `dynamics.mesh_deflections`' force in the lane layout."""
    k, e, edot = _excitation(t, f)
    m = k.shape[0]
    return mesh.mesh_force(z[:m] - e, z[m:] - edot, k, f.damping, f.backlash, smooth=f.smooth,
                           width=f.deadzone_width, gate=f.gate_damping)


def observe(t, z, f: MeshForcing):
    """(X_mj, Xdot_mj) of every lane: `DrivetrainModel.observe` in the lane layout."""
    _, e, edot = _excitation(t, f)
    m = e.shape[0]
    return (z[:m] - e) / f.backlash, (z[m:] - edot) / f.rate_scale


def lane_form(a, omega_c, coefficients: dict) -> LaneForm:
    """The train at one point as a `LaneForm`: `a` its `dynamics.DrivetrainArrays`, omega_c the rates' frequency,
    `coefficients` {name: (theta, U)} the swept affine leaves with their values and unit patterns (`units`)."""
    inv = 1.0 / a.mass
    G = a.G
    Z = jnp.zeros_like(G)
    rot = lambda phase: jnp.stack([jnp.cos(phase), jnp.sin(phase)])  # noqa: E731
    forcing = MeshForcing(
        frequency=a.mesh_frequency, stiffness=a.mesh_stiffness, damping=a.mesh_damping, inv_ratio=1.0 / a.tvms_ratio,
        tvms_rotation=rot(a.tvms_phase), tvms_harmonics=a.tvms_harmonics, ste_mean=a.ste_mean,
        ste_amplitude=a.ste_amplitude, ste_rotation=rot(a.ste_phase), ste_harmonics=a.ste_harmonics,
        backlash=a.backlash, deadzone_width=a.deadzone_width, rate_scale=a.backlash * omega_c, smooth=a.smooth,
        gate_damping=a.gate_damping)
    n = a.mass.shape[0]
    return LaneForm(
        copies=tuple(range(n, 2 * n)),
        linear=-(inv[:, None] * jnp.concatenate([a.stiffness, a.damping], axis=1)),
        constant=inv * a.external_force,
        injection=-(inv[:, None] * G.T),
        projection=jnp.concatenate([jnp.concatenate([G, Z], axis=1), jnp.concatenate([Z, G], axis=1)], axis=0),
        forcing=forcing,
        force=mesh_force,
        observe=observe,
        coefficients={name: (theta, -(inv[:, None] * jnp.asarray(U))) for name, (theta, U) in coefficients.items()},
    )
