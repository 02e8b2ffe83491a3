"""Rigid-body mode, static equilibrium and the closed forms of the specification
(docs/model.md), Secs. S3 and S7 check 4."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.models import twospeed

QUIET = dict(tvms_ratio=np.inf, ste_amplitude=0.0)


@pytest.mark.parametrize("gear, rho_g, rho_v, T_load", [(1, -0.325228, 0.103666, 2411.58), (2, -2.532353, 0.807187, 309.717)])
def test_rigid_mode_and_balanced_load(gear, rho_g, rho_v, T_load):
    m = twospeed.assemble(jg.Params(), gear, 5000.0)
    np.testing.assert_allclose(m.G @ m.rho, 0.0, atol=1e-16)
    np.testing.assert_allclose([m.rho[8], m.rho[3]], [rho_g, rho_v], atol=5e-7)
    np.testing.assert_allclose(m.load_torque, T_load, rtol=2e-6)
    np.testing.assert_allclose(m.rho @ m.external_force, 0.0, atol=1e-10)  # dp_psi/dt = 0


def test_forces_are_invariant_under_rigid_motion():
    m = twospeed.assemble(jg.Params(), 2, 7000.0)
    rng = np.random.default_rng(1)
    y = twospeed.static_equilibrium(m) + 1e-5 * rng.standard_normal(40)
    shifted = y + jnp.concatenate([3.7 * m.rho, -12.0 * m.rho])
    a0 = twospeed.vector_field(2.3e-3, y, m)[20:]
    a1 = twospeed.vector_field(2.3e-3, shifted, m)[20:]
    np.testing.assert_allclose(a1, a0, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(a0))))


@pytest.mark.parametrize(
    "gear, f_n, f_0, twist_in, twist_half, twist_tyre, u_p, u_p0",
    [
        (1, 26.806e-6, 39.589e-6, 0.020972, 0.080386, 0.177322, 358.1e-6, 749.1e-6),
        (2, 5.927e-6, 5.084e-6, 0.020972, None, None, None, None),
    ],
)
def test_static_deflection_closed_forms(gear, f_n, f_0, twist_in, twist_half, twist_tyre, u_p, u_p0):
    p = jg.Params(**QUIET)
    m = twospeed.assemble(p, gear, 3000.0)
    q = twospeed.static_equilibrium(m)[:20]
    x = m.G @ q
    s = p.backlash
    # closed form: f(x_mn) = T_m / (r_pn cos(beta_n) k_0n); f(x_m0) from the torque through the final drive
    r_p, beta = getattr(p, f"pinion_radius_{gear}"), getattr(p, f"helix_angle_{gear}")
    np.testing.assert_allclose(x[0] - s, p.motor_torque / (r_p * np.cos(beta) * getattr(p, f"mesh_stiffness_{gear}")), rtol=1e-9)
    np.testing.assert_allclose(x[1] - s, m.load_torque / (p.gear_radius_0 * np.cos(p.helix_angle_0) * p.mesh_stiffness_0), rtol=1e-9)
    np.testing.assert_allclose([x[0] - s, x[1] - s], [f_n, f_0], rtol=1e-4)
    np.testing.assert_allclose(q[0] - q[4], p.motor_torque / (p.motor_shaft_stiffness + p.synchronizer_stiffness), rtol=1e-9)
    np.testing.assert_allclose(q[0] - q[4], twist_in, rtol=2e-5)
    np.testing.assert_allclose(q[16] - q[2], m.load_torque / p.half_shaft_stiffness, rtol=1e-9)
    np.testing.assert_allclose(q[2] - q[3], m.load_torque / p.tyre_stiffness, rtol=1e-9)
    # supports: u_p = -F n / k_b
    F = p.mesh_stiffness_0 * (x[1] - s)
    np.testing.assert_allclose(q[13:16], -F * m.G[1, 13:16] / p.bearing_stiffness, rtol=1e-9)
    if twist_half is not None:
        np.testing.assert_allclose([q[16] - q[2], q[2] - q[3]], [twist_half, twist_tyre], rtol=2e-5)
        np.testing.assert_allclose([np.linalg.norm(q[5:8]), np.linalg.norm(q[13:16])], [u_p, u_p0], rtol=2e-4)
    # no rigid component among the 19 independent coordinates (theta_s := theta_p is set afterwards)
    np.testing.assert_allclose(m.rho.at[1].set(0.0) @ q, 0.0, atol=1e-15)


def test_static_equilibrium_is_a_fixed_point_of_the_integration():
    sim = jg.simulate(jg.Params(**QUIET), gear=2, rpm=3000.0, transient=0, periods=20)
    y_star = twospeed.static_equilibrium(twospeed.assemble(jg.Params(**QUIET), 2, 3000.0))
    np.testing.assert_allclose(sim.y[:, :20], np.broadcast_to(y_star[:20], (sim.y.shape[0], 20)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.y[:, 20:], 0.0, atol=1e-9)


def test_unbalanced_load_accelerates_uniformly():
    p = jg.Params(load_torque_model="given", load_torque=254.702, **QUIET)
    m = twospeed.assemble(p, 1, 3000.0)
    np.testing.assert_allclose(twospeed.rigid_acceleration(m), 147.1, rtol=2e-3)  # specification S3 (docs/model.md)
    y = twospeed.static_equilibrium(m)
    acc = twospeed.vector_field(0.0, y, m)[20:]
    # quasi-static: every body accelerates rigidly with psiddot rho
    np.testing.assert_allclose(acc, twospeed.rigid_acceleration(m) * m.rho, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("gear, c_n, omega_c", [(1, 1166.8, 56107.5), (2, 854.9, 86069.4)])
def test_derived_mesh_values_of_model_md(gear, c_n, omega_c):
    """Specification S4.2 (docs/model.md): masses 2I/r^2, mesh damping from zeta = 0.07, mesh natural frequency."""
    p = jg.Params()
    m = twospeed.assemble(p, gear, 3000.0)
    np.testing.assert_allclose(m.mesh_damping, [c_n, 1354.0], rtol=1e-4)
    np.testing.assert_allclose(m.omega_c, omega_c, rtol=1e-6)
    masses = {1: (0.3327, 2.772), 2: (2.428, 0.1507)}[gear]
    np.testing.assert_allclose([m.mass[5], m.mass[9], m.mass[13], m.mass[17]], [*masses, 0.2930, 7.812], rtol=2e-4)
    table = twospeed.assemble(p.replace(mesh_damping_model="table_x1000"), gear, 3000.0)
    np.testing.assert_allclose(table.mesh_damping, [806.4, 3291.8])
    merged = twospeed.assemble(p.replace(mesh_inertia="pinion+sleeve"), 1, 3000.0)
    if gear == 1:
        np.testing.assert_allclose(merged.mesh_damping[0], 3468.0, rtol=1e-3)  # the specification, S9 item 9: 3x


@pytest.mark.slow
def test_static_deflection_is_differentiable_and_vmappable():
    import equinox as eqx
    import jax

    def deflection(k, p):
        m = twospeed.assemble(p.replace(mesh_stiffness_2=k), 2, 3000.0)
        return (m.G @ twospeed.static_equilibrium(m)[:20])[0] - p.backlash

    p = jg.Params(**QUIET)
    k = p.mesh_stiffness_2
    r_cb = p.pinion_radius_2 * np.cos(p.helix_angle_2)
    np.testing.assert_allclose(jax.jit(jax.grad(deflection))(k, p), -p.motor_torque / (r_cb * k**2), rtol=1e-8)

    stiff = np.array([1e6, 3.5e7, 8e9])
    batch = p.replace(bearing_stiffness=stiff)
    axes = eqx.tree_at(lambda q: q.bearing_stiffness, jax.tree_util.tree_map(lambda _: None, p), 0,
                       is_leaf=lambda x: x is None)
    q = jax.jit(jax.vmap(lambda b: twospeed.static_equilibrium(twospeed.assemble(b, 2, 3000.0))[:20], in_axes=(axes,)))(batch)
    F0 = p.mesh_stiffness_0 * ((q @ np.asarray(twospeed.assemble(p, 2, 3000.0).G[1])) - p.backlash)
    np.testing.assert_allclose(F0, F0[1], rtol=1e-9)  # the supports carry the same static mesh load
    u = np.linalg.norm(q[:, 13:16], axis=1)
    np.testing.assert_allclose(u * stiff, u[1] * stiff[1], rtol=1e-9)  # |u| = F / k_b
