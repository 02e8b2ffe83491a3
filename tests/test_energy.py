"""Energy conservation (undamped) and the power balance (damped, excited) of the specification
(docs/model.md), Sec. S7 checks 5-6."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.models import twospeed

UNDAMPED = dict(motor_shaft_damping=0.0, motor_damping=0.0, intermediate_shaft_damping=0.0, half_shaft_damping=0.0,
                differential_damping=0.0, tyre_damping=0.0, bearing_damping=0.0, mesh_damping_ratio=0.0,
                tvms_ratio=np.inf, ste_amplitude=0.0)  # fmt: skip


def kicked(m, scale):
    """Static equilibrium plus a velocity kick along the mesh direction (rigid part removed)."""
    y = twospeed.static_equilibrium(m)
    kick = jnp.zeros(40).at[20:].set(scale * m.G[0] / jnp.linalg.norm(m.G[0]))
    return twospeed.remove_rigid_motion(y + kick, m)


def energy_series(p, gear, rpm, y0, periods, steps, **kw):
    sim = jg.simulate(p, gear=gear, rpm=rpm, transient=0, periods=periods, steps=steps, y0=y0, samples_per_period=8, **kw)
    m = twospeed.assemble(p, gear, rpm)
    H = jax.vmap(twospeed.energy, in_axes=(0, 0, None))(sim.t, sim.y, m)
    return np.asarray(H), sim, m


@pytest.mark.parametrize("gear", [1, 2])
@pytest.mark.slow
def test_undamped_energy_is_conserved_without_impacts(gear):
    p = jg.Params(**UNDAMPED)
    m = twospeed.assemble(p, gear, 5000.0)
    y0 = kicked(m, 0.02)
    H_eq = float(twospeed.energy(0.0, twospeed.static_equilibrium(m), m))
    # tight adaptive integration: conserved to 1e-8 of the perturbation energy
    H, sim, _ = energy_series(p, gear, 5000.0, y0, 40, 64, solver="dopri8", adaptive=True, rtol=1e-12, atol=1e-16)
    assert np.all(np.abs(np.asarray(sim.X)) > 1.0)  # teeth never separate
    excess = H[0] - H_eq
    assert excess > 0
    assert np.max(np.abs(H - H[0])) < 1e-8 * excess
    # fixed-step RK4: the drift is the integrator's (RK4 damps the stiff modes), shrinking as h^4
    drift = [np.max(np.abs(energy_series(p, gear, 5000.0, y0, 40, n)[0] - H[0])) for n in (256, 512)]
    assert drift[1] < drift[0] / 10 and drift[1] < 1e-6 * excess


def test_undamped_energy_with_impacts_drifts_only_at_integrator_accuracy():
    p = jg.Params(**UNDAMPED)
    m = twospeed.assemble(p, 2, 5000.0)
    y0 = kicked(m, 2.0)
    H, sim, _ = energy_series(p, 2, 5000.0, y0, 40, 1024)
    X = np.asarray(sim.X)
    assert X.min() < -1.0  # back-flank impacts happen
    H_eq = float(twospeed.energy(0.0, twospeed.static_equilibrium(m), m))
    assert np.max(np.abs(H - H[0])) < 1e-4 * (H[0] - H_eq)


@pytest.mark.parametrize("reading", [dict(gate_damping=False), dict(gate_damping=True),
                                     dict(ste_rate_damping=False, ste_meshes="gear-ratio")])
def test_power_balance_with_damping_and_parametric_excitation(reading):
    """H(t) - H(0) = integral of dH/dt (dissipation and excitation), through impacts; for each reading of the paper."""
    p = jg.Params(**reading)
    gear, rpm = 2, 4246.0
    m = twospeed.assemble(p, gear, rpm)
    y0 = twospeed.static_equilibrium(m)

    def augmented(t, z, m):
        return jnp.concatenate([twospeed.vector_field(t, z[:40], m), twospeed.power(t, z[:40], m)[None]])

    T = float(m.mesh_period)
    ts = jnp.linspace(0.0, 30 * T, 31)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(augmented), diffrax.Dopri8(), 0.0, float(ts[-1]), T / 200, jnp.append(y0, 0.0), args=m,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.PIDController(rtol=1e-11, atol=1e-14),
        max_steps=200_000,
    )
    H = jax.vmap(twospeed.energy, in_axes=(0, 0, None))(ts, sol.ys[:, :40], m)
    W = sol.ys[:, 40]
    X = jax.vmap(lambda t, y: twospeed.mesh_state(t, y[:20], y[20:40], m).x)(ts, sol.ys) / p.backlash
    assert float(jnp.min(X)) < 1.0  # contact is lost: the balance is checked through the kinks
    # scale: the energy that flowed through the dampers and the excitation
    P = jax.vmap(lambda t, y: twospeed.power(t, y[:40], m))(ts, sol.ys)
    flow = float(jnp.max(jnp.abs(P))) * float(ts[-1])
    assert flow > 0
    np.testing.assert_allclose(H - H[0], W, rtol=0, atol=1e-8 * flow)
