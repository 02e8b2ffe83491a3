"""Lyapunov exponents of flows with published values, and identities any correct implementation obeys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.studies import exponents as lyapunov


def lorenz(t, y, args):
    s, r, b = 10.0, 28.0, 8.0 / 3.0
    return jnp.stack([s * (y[1] - y[0]), y[0] * (r - y[2]) - y[1], y[0] * y[1] - b * y[2]])


def rossler(t, y, args):
    a, b, c = 0.2, 0.2, 5.7
    return jnp.stack([-y[1] - y[2], y[0] + a * y[1], b + y[2] * (y[0] - c)])


@pytest.fixture(scope="module")
def lorenz_spectrum():
    return lyapunov.spectrum(lorenz, jnp.array([1.0, 1.0, 20.0]), None, k=3, dt=0.005, t_transient=50.0,
                             t_total=1000.0, renorm_every=10)


def test_lorenz_matches_published_spectrum(lorenz_spectrum):
    # Sprott, Chaos and Time-Series Analysis (OUP 2003), Table A.1: 0.9056, 0, -14.5723
    np.testing.assert_allclose(lorenz_spectrum.exponents, [0.9056, 0.0, -14.5723], atol=0.03)


def test_sum_of_the_spectrum_is_the_mean_divergence(lorenz_spectrum):
    # the Lorenz divergence is the constant -(sigma + 1 + beta)
    np.testing.assert_allclose(jnp.sum(lorenz_spectrum.exponents), -(10.0 + 1.0 + 8.0 / 3.0), rtol=1e-4)


def test_rossler_matches_published_spectrum():
    # Sprott (2003), Table A.1: 0.0714, 0, -5.3943
    res = lyapunov.spectrum(rossler, jnp.array([1.0, 1.0, 0.0]), None, k=3, dt=0.02, t_transient=200.0,
                            t_total=4000.0, renorm_every=10)
    np.testing.assert_allclose(res.exponents, [0.0714, 0.0, -5.3943], atol=0.01)


def test_stable_linear_system_returns_its_eigenvalues():
    A = jnp.array([[-1.0, 10.0], [0.0, -3.0]])  # non-normal: transient growth must not fool the estimate
    res = lyapunov.spectrum(lambda t, y, a: A @ y, jnp.array([1.0, 1.0]), None, k=2, dt=0.01, t_transient=0.0,
                            t_total=200.0, renorm_every=20)
    np.testing.assert_allclose(res.exponents, [-1.0, -3.0], atol=0.01)


def test_forced_flow_has_a_zero_exponent_along_the_phase():
    # Ueda/Duffing oscillator written autonomously with the forcing phase as a state
    def duffing(t, y, args):
        x, v, phase = y
        return jnp.stack([v, -0.3 * v + x - x**3 + 0.5 * jnp.cos(phase), 1.2])

    res = lyapunov.spectrum(duffing, jnp.array([0.1, 0.0, 0.0]), None, k=3, dt=0.01, t_transient=100.0,
                            t_total=2000.0, renorm_every=20)
    lam = np.asarray(res.exponents)
    assert lam[0] > 0.05  # chaotic for these parameters
    assert np.min(np.abs(lam)) < 5e-3
    np.testing.assert_allclose(lam.sum(), -0.3, atol=1e-3)  # divergence -delta


def test_max_exponent_is_independent_of_the_initial_tangent_and_vmaps():
    kw = dict(dt=0.005, t_transient=50.0, t_total=400.0, renorm_every=10)
    a = lyapunov.max_exponent(lorenz, jnp.array([1.0, 1.0, 20.0]), None, v0=jnp.array([1.0, 0.0, 0.0]), **kw)
    b = lyapunov.max_exponent(lorenz, jnp.array([1.0, 1.0, 20.0]), None, v0=jnp.array([0.0, 0.3, -1.0]), **kw)
    # different starting tangents align within a few blocks: the estimates differ by O(1/T) only
    np.testing.assert_allclose(a.exponents, b.exponents, atol=0.01)
    starts = jnp.array([[1.0, 1.0, 20.0], [-3.0, 2.0, 25.0]])
    batch = jax.jit(jax.vmap(lambda y0: lyapunov.max_exponent(lorenz, y0, None, **kw).exponents))(starts)
    np.testing.assert_allclose(batch[:, 0], 0.9056, atol=0.06)
    assert a.running.shape == (8000, 1)


# --- the gearbox and the gear pair ------------------------------------------------------------

from jaxgear.models import gear_pair, twospeed  # noqa: E402
from jaxgear.studies.sweep import bifurcation, exponent_derivative  # noqa: E402
import jaxgear as jg  # noqa: E402


def gearbox_point(rpm, transient=300, periods=200):
    p = jg.Params()
    m = twospeed.prepare(twospeed.assemble(p, 2, rpm))  # operators once, not per step
    N = int(jg.TwoSpeed(p, 2, rpm).default_steps())
    T = float(m.mesh_period)
    kw = dict(dt=T / N, t_transient=transient * T, t_total=periods * T, renorm_every=N,
              project=lambda v: twospeed.project_tangent(v, m), norm=lambda v: twospeed.scaled_tangent(v, m))
    return m, twospeed.static_equilibrium(m), kw


@pytest.mark.parametrize("rpm, chaotic", [(8000.0, True), (3000.0, False)])
def test_two_trajectory_method_agrees_with_tangent_propagation(rpm, chaotic):
    m, y0, kw = gearbox_point(rpm)
    v0 = jg.TwoSpeed(gear=2).tangent_start(m)
    jvp = float(lyapunov.max_exponent(twospeed.vector_field, y0, m, v0=v0, **kw).exponents[0])
    two = float(lyapunov.two_trajectory(twospeed.vector_field, y0, m, direction=v0, **kw).exponents[0])
    if chaotic:
        assert jvp > 1000 and abs(two - jvp) < 0.05 * jvp
    else:
        assert jvp < 0 and abs(two - jvp) < 2.0  # 1/s, regular: both the slowest decay rate


@pytest.mark.slow
def test_spectrum_sum_is_the_constant_divergence_of_the_gearbox():
    """With ungated linear damping the divergence is -sum_k C_kk / M_k (C with the mesh dampers)."""
    m, y0, kw = gearbox_point(5000.0, transient=20, periods=20)
    # all 40 directions, Euclidean metric: volume growth does not depend on the metric. A quarter
    # of the default step: RK4's own damping of the 126 kHz shaft mode (|R(i h w)| < 1) adds
    # ~ -1e3 1/s at the default step, ~ -1 1/s here.
    kw = {k: v for k, v in kw.items() if k not in ("project", "norm")}
    kw.update(dt=kw["dt"] / 4, renorm_every=kw["renorm_every"] * 4)
    res = lyapunov.spectrum(twospeed.vector_field, y0, m, k=40, **kw)
    K, C = twospeed.linear_matrices(m.coupling_stiffness, m.coupling_damping, m.bearing_stiffness, m.bearing_damping)
    C = np.asarray(C) + np.einsum("j,ja,jb->ab", np.asarray(m.mesh_damping), np.asarray(m.G), np.asarray(m.G))
    keep = [i for i in range(20) if i != twospeed.SLEEVE]
    divergence = -np.sum(np.diag(C)[keep] / np.asarray(m.mass)[keep])
    np.testing.assert_allclose(float(jnp.sum(res.exponents)), divergence, rtol=1e-4)


@pytest.mark.slow
def test_exponent_is_unchanged_as_the_smooth_dead_zone_closes():
    # 2nd gear at 17000 rpm: periodic with contact loss in every shaft period, so the tangent
    # crosses the kinks |x| = s hundreds of times over the record
    exact = bifurcation(gear=2, rpm=[17000.0], lyapunov=True, periods=612)
    assert float(exact["Xm2"].min()) < 1.0  # the teeth separate
    lam = float(exact["mle"][0])
    assert lam < 0
    gaps = {}
    for w in (1e-1, 1e-2, 1e-3, 1e-4):
        ds = bifurcation(jg.Params(deadzone="smooth", deadzone_width=w), gear=2, rpm=[17000.0], lyapunov=True,
                         periods=612)
        gaps[w] = abs(float(ds["mle"][0]) - lam) / abs(lam)
    assert gaps[1e-1] > 1e-3  # a wide smooth zone is a different system
    assert max(gaps[1e-2], gaps[1e-3], gaps[1e-4]) < 5e-4


@pytest.mark.slow
def test_derivative_of_the_exponent_through_tangent_propagation():
    # linear branch of the pair: mle = -zeta exactly, so d mle / d zeta = -1
    p = gear_pair.GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02, frequency=0.6)
    mle, dmle = exponent_derivative(jg.GearPair(p), param="damping_ratio", periods=300)
    np.testing.assert_allclose([float(mle), float(dmle)], [-0.05, -1.0], rtol=2e-3)
    # the gearbox at a regular point, against central finite differences
    q = jg.Params()
    kw = dict(gear=2, rpm=3000.0, param="bearing_damping", transient=200, periods=100)
    mle, dmle = exponent_derivative(q, **kw)
    step = 0.01 * q.bearing_damping
    hi = exponent_derivative(q.replace(bearing_damping=q.bearing_damping + step), **kw)[0]
    lo = exponent_derivative(q.replace(bearing_damping=q.bearing_damping - step), **kw)[0]
    np.testing.assert_allclose(float(dmle), float(hi - lo) / (2 * step), rtol=1e-3)
