"""The two-speed transmission in the lane-major layout of `integrate.lanes` (docs/model.md, specification S2-3).

The engaged model's vector field (`twospeed.vector_field`) split as the lane engine wants it:

    d q/dt    = qdot  (theta_s slaved: row 1 copies qdot_p)
    d qdot/dt = -M^-1 [K_L, C_L] y + M^-1 F_ext - M^-1 G^T F_m(t, G q, G qdot)

so A = -M^-1 [K_L, C_L] (20 x 40), c = M^-1 F_ext, B = -M^-1 G^T (20 x 2), P = [G 0; 0 G]
(4 x 40) and phi = the two mesh forces. K_L, C_L are sums of the four couplings and the
bearings, each scaled by one coefficient, so every stiffness and damping of the chain enters
A affinely (`COEFFICIENTS`); the mesh, excitation and load parameters and the input speed
enter only c and phi (`FORCING`); masses, radii and angles change A, B and P (general).

The excitation is evaluated with `physics.sincos` (one sin/cos pair per mesh and stage,
shifted to each series' phase by the angle-addition formulas): the same k(Phi), e(Phi) as
`physics.excitation` to a few ulps (`tests/test_lanes.py`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.integrate.lanes import LaneForm
from jaxgear.models import twospeed as ts
from jaxgear.physics import mesh
from jaxgear.physics.sincos import sincos

__all__ = ["MeshForcing", "lane_form", "lane_dependence", "FORCING", "COEFFICIENTS"]

# Swept leaves that change only c and phi: the matrices of a batch are shared.
FORCING = frozenset({
    "rpm", "mesh_stiffness_1", "mesh_stiffness_2", "mesh_stiffness_0", "tvms_ratio", "tvms_phase",
    "ste_amplitude", "ste_mean", "ste_phase", "backlash", "mesh_damping_ratio", "deadzone_width",
    "motor_torque", "load_torque", "cone_friction", "cone_radius", "cone_angle", "axial_load", "slip_width",
    "lock_speed",
})  # fmt: skip
# Swept leaves that scale one part of A: (array of TwoSpeedArrays, coupling index or None).
COEFFICIENTS = {
    "motor_shaft_stiffness": ("coupling_stiffness", 0), "synchronizer_stiffness": ("coupling_stiffness", 0),
    "intermediate_shaft_stiffness": ("coupling_stiffness", 1), "half_shaft_stiffness": ("coupling_stiffness", 2),
    "tyre_stiffness": ("coupling_stiffness", 3),
    "motor_shaft_damping": ("coupling_damping", 0), "motor_damping": ("coupling_damping", 0),
    "intermediate_shaft_damping": ("coupling_damping", 1), "half_shaft_damping": ("coupling_damping", 2),
    "differential_damping": ("coupling_damping", 2), "tyre_damping": ("coupling_damping", 3),
    "bearing_stiffness": ("bearing_stiffness", None), "bearing_damping": ("bearing_damping", None),
}  # fmt: skip


def lane_dependence(name: str) -> str:
    """How a swept leaf enters the lane form: "forcing", "affine" or "general" (`integrate.lanes.DEPENDENCE`)."""
    if name in FORCING:
        return "forcing"
    return "affine" if name in COEFFICIENTS else "general"


class MeshForcing(eqx.Module):
    """What the mesh forces and the observables read besides G q, G qdot (one point, or lanes last)."""

    frequency: Float[Array, " 2"]  # w_hj (rad/s)
    stiffness: Float[Array, " 2"]  # k_0j (N/m)
    damping: Float[Array, " 2"]  # c_mj (N s/m)
    inv_ratio: Float[Array, ""]  # 1 / R_k (0 for constant stiffness)
    tvms_rotation: Float[Array, " 2"]  # (cos, sin) of the TVMS phase offset
    tvms_harmonics: Float[Array, "h 2"]
    ste_mean: Float[Array, ""]
    ste_amplitude: Float[Array, ""]
    ste_rotation: Float[Array, " 2"]
    ste_harmonics: Float[Array, "h 2"]
    backlash: Float[Array, ""]
    deadzone_width: Float[Array, ""]
    rate_scale: Float[Array, ""]  # s omega_c: the unit of Xdot
    smooth: bool = eqx.field(static=True)
    gate_damping: bool = eqx.field(static=True)
    ste_rate_damping: bool = eqx.field(static=True)
    ste_on_final_drive: bool = eqx.field(static=True)


def _forcing(m: ts.TwoSpeedArrays) -> MeshForcing:
    rot = lambda phase: jnp.stack([jnp.cos(phase), jnp.sin(phase)])  # noqa: E731
    return MeshForcing(
        frequency=m.mesh_frequency, stiffness=m.mesh_stiffness, damping=m.mesh_damping, inv_ratio=1.0 / m.tvms_ratio,
        tvms_rotation=rot(m.tvms_phase), tvms_harmonics=m.tvms_harmonics, ste_mean=m.ste_mean,
        ste_amplitude=m.ste_amplitude, ste_rotation=rot(m.ste_phase), ste_harmonics=m.ste_harmonics,
        backlash=m.backlash, deadzone_width=m.deadzone_width, rate_scale=m.backlash * m.omega_c,
        smooth=m.smooth, gate_damping=m.gate_damping, ste_rate_damping=m.ste_rate_damping,
        ste_on_final_drive=m.ste_on_final_drive,
    )


def _series(sin, cos, phase, coeffs):
    """sum_h (a_h cos h Phi + b_h sin h Phi) and its Phi-derivative, h = 2, 3, ...; coeffs (H, 2, L)."""
    value = slope = jnp.zeros_like(phase)
    for i in range(coeffs.shape[0]):
        h = float(i + 2)
        s, c = sincos(h * phase)
        a, b = coeffs[i, 0], coeffs[i, 1]
        value = value + a * c + b * s
        slope = slope + h * (b * c - a * s)
    return value, slope


def _excitation(t, f: MeshForcing):
    """k (2, L), e (2, L), edot (2, L) at time t (L,): `physics.excitation` with sincos."""
    phase = f.frequency * t
    sin, cos = sincos(phase)
    cos_k = cos * f.tvms_rotation[0] - sin * f.tvms_rotation[1]  # cos(Phi + phi_k)
    cos_e = cos * f.ste_rotation[0] - sin * f.ste_rotation[1]
    sin_e = sin * f.ste_rotation[0] + cos * f.ste_rotation[1]
    k_extra, _ = _series(sin, cos, phase, f.tvms_harmonics)
    e_extra, e_slope = _series(sin, cos, phase, f.ste_harmonics)
    k = f.stiffness * (1.0 + cos_k * f.inv_ratio + k_extra)
    e = f.ste_mean + f.ste_amplitude * cos_e + e_extra
    edot = f.frequency * (-f.ste_amplitude * sin_e + e_slope)
    if not f.ste_on_final_drive:  # per mesh, lanes last
        off = ts.FINAL_DRIVE_OFF.reshape((2,) + (1,) * (e.ndim - 1))
        e, edot = e * off, edot * off
    return k, e, edot


def mesh_force(t, z, f: MeshForcing):
    """F_mj (2, L) from z = [G q; G qdot] (4, L): `twospeed.mesh_forces` in the lane layout."""
    k, e, edot = _excitation(t, f)
    damped = z[2:] - edot if f.ste_rate_damping else z[2:]
    return mesh.mesh_force(z[:2] - e, damped, k, f.damping, f.backlash, smooth=f.smooth,
                           width=f.deadzone_width, gate=f.gate_damping)


def observe(t, z, f: MeshForcing):
    """(X_mj, Xdot_mj) of every lane: `TwoSpeed.observe` in the lane layout."""
    _, e, edot = _excitation(t, f)
    return (z[:2] - e) / f.backlash, (z[2:] - edot) / f.rate_scale


def _coefficient(m: ts.TwoSpeedArrays, name: str):
    """(theta, A_theta): the part of A = -M^-1 [K_L, C_L] that the leaf `name` scales."""
    array, index = COEFFICIENTS[name]
    coupling = array.startswith("coupling")
    unit = jnp.zeros(4).at[index].set(1.0) if coupling else jnp.zeros(4)
    bearing = 0.0 if coupling else 1.0
    stiffness = array.endswith("stiffness")
    # K_L, C_L of that coefficient alone at 1 (the other of the pair is zero)
    K, C = ts.linear_matrices(unit if stiffness else 0 * unit, 0 * unit if stiffness else unit,
                              bearing if stiffness else 0.0, 0.0 if stiffness else bearing)
    theta = getattr(m, array)[index] if coupling else getattr(m, array)
    return theta, -(m.inv_mass[:, None] * jnp.concatenate([K, C], axis=1))[ts.SLAVE_SOURCE]


def lane_form(m: ts.TwoSpeedArrays, coefficients: tuple[str, ...] = ()) -> LaneForm:
    """The engaged model at one point as a `LaneForm` (m prepared or not), with the parts of A named in `coefficients`."""
    Z = jnp.zeros_like(m.G)
    return LaneForm(
        copies=tuple(int(i) for i in ts.N_DOF + np.asarray(ts.SLAVE_SOURCE)),
        linear=-m.linear_acceleration,
        constant=m.external_acceleration,
        injection=-m.mesh_acceleration,
        projection=jnp.concatenate([jnp.concatenate([m.G, Z], axis=1), jnp.concatenate([Z, m.G], axis=1)], axis=0),
        forcing=_forcing(m),
        force=mesh_force,
        observe=observe,
        coefficients={name: _coefficient(m, name) for name in coefficients},
    )
