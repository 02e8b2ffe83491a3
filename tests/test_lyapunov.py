"""Lyapunov exponents of flows with published values, and identities any correct implementation obeys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear import lyapunov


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
