"""Periodic orbits by shooting: fixed points of the stroboscopic map, and their Floquet multipliers.

A forced model's stroboscopic map over N forcing periods,

    P^N(y; lam) = y(N T(lam)),   y(0) = y,  the phase of the forcing 0 at t = 0,

is taken with the same fixed RK4 steps the simulator takes (`integrate.advance`, h = T / steps),
so an orbit found here is an orbit of the numerical map every other tool integrates. A
periodic orbit of period N T is a root of r(y) = P^N(y) - y, found by Newton's method with the
exact derivative of the map from forward-mode AD through the steps (`jax.jacfwd`: one tangent
per state component, vmapped):

    (M - I) dy = -r,    M = dP^N/dy  (the monodromy matrix of the numerical map).

Neutral directions (the 20-DOF model's rigid-body rotation and its slaved sleeve angle) make
the orbit a member of a family, not isolated; as the Lyapunov code does, the model's
`tangent_project` removes them: the correction is sought in the range of the projector Pi (an
orthonormal basis Q of it), the residual measured after Pi, and the multipliers are the
eigenvalues of Pi M restricted to range(Pi), Q^T Pi M Q (the map on the quotient by the
neutral directions). Stability: every multiplier inside the unit circle.

The Newton iteration runs on the host (a handful of small dense solves, LAPACK allowed there);
the map and its Jacobian are one jitted program per (model, parameter name, N, steps).
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxgear import integrate
from jaxgear.models import Model
from jaxgear.params import ParameterError

__all__ = ["Orbit", "period_map", "map_and_jacobian", "neutral_basis", "multipliers", "settle", "shoot", "ShootingFailed"]


class ShootingFailed(ValueError):
    """Newton's method did not converge to a periodic orbit: the reason, in one line."""


class Orbit(eqx.Module):
    """A periodic orbit of period `periods` forcing periods at parameter value `value` (host arrays).

    `state`: the state on the section t = 0 mod T; `multipliers`: Floquet multipliers (complex,
    the neutral directions removed), sorted by decreasing modulus; `residual`: |Pi (P^N(y) - y)|
    in the model's tangent metric (`tangent_norm`), relative to |y| in the same metric;
    `drift`: the part of P^N(y) - y along the neutral directions (relative, as `residual`);
    `iterations`: Newton steps taken.
    """

    state: np.ndarray
    value: float
    periods: int = eqx.field(static=True)
    multipliers: np.ndarray
    residual: float
    drift: float
    iterations: int

    @property
    def stable(self) -> bool:
        return bool(np.max(np.abs(self.multipliers)) < 1.0)


def _point(model: Model, name: str, value):
    m = model.with_values({name: value})
    return m, m.prepare(m.arrays())


def period_map(model: Model, name: str, periods: int, steps: int, y, value):
    """P^N(y) at parameter `name` = value: `periods` forcing periods of `steps` RK4 steps from phase 0."""
    m, args = _point(model, name, value)
    T = m.period(args)
    return integrate.advance(m.vector_field, args, y, 0.0, T / steps, periods * steps)


@partial(jax.jit, static_argnums=(1, 2, 3))
def map_and_jacobian(model: Model, name: str, periods: int, steps: int, y, value):
    """(P^N(y), dP^N/dy (n, n), dP^N/dvalue (n,)): forward-mode AD through the fixed steps."""
    u = jnp.concatenate([y, jnp.atleast_1d(value)])
    n = y.shape[0]
    fn = lambda u: period_map(model, name, periods, steps, u[:n], u[n])  # noqa: E731
    J = jax.jacfwd(fn)(u)
    return fn(u), J[:, :n], J[:, n]


@partial(jax.jit, static_argnums=(1,))
def _operators(model: Model, name: str, value):
    """The projector Pi (n, n) onto the non-neutral directions and the metric W (n, n), as matrices."""
    m, args = _point(model, name, value)
    n = m.initial_state(args).shape[0]
    eye = jnp.eye(n)
    Pi = jax.vmap(lambda e: m.tangent_project(e, args), out_axes=1)(eye)
    W = jax.vmap(lambda e: m.tangent_norm(e, args), out_axes=1)(eye)
    return Pi, W


def neutral_basis(model: Model, name: str, value):
    """(Pi, Q, W): the model's projector, an orthonormal basis Q (n, r) of its range, and its metric."""
    Pi, W = (np.asarray(a) for a in _operators(model, name, value))
    U, s, _ = np.linalg.svd(Pi)
    rank = int(np.sum(s > 1e-9 * s[0]))
    return Pi, U[:, :rank], W


def multipliers(M: np.ndarray, Pi: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Floquet multipliers of the monodromy M on the quotient by the neutral directions, by decreasing modulus."""
    mu = np.linalg.eigvals(Q.T @ Pi @ M @ Q)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def settle(model: Model, name: str, value: float, steps: int, transient: int | None = None) -> np.ndarray:
    """The state on the section after a brute-force transient from the model's initial state at `name` = value
    (`transient` periods, default the model's): the usual first guess for `shoot`."""
    n = int(model.with_values({name: value}).default_transient()) if transient is None else int(transient)
    return np.asarray(_settle(model, name, steps, value, n))


@partial(jax.jit, static_argnums=(1, 2))
def _settle(model: Model, name: str, steps: int, value, n):
    m, args = _point(model, name, value)
    T = m.period(args)
    return integrate.advance(m.vector_field, args, m.initial_state(args), 0.0, T / steps, n * steps)


def _size(W, v):
    return float(np.linalg.norm(W @ v))


def shoot(model: Model, name: str, value: float, y_guess, *, periods: int = 1, steps: int, tol: float = 1e-10,
          max_iter: int = 20) -> Orbit:
    """The periodic orbit of `periods` forcing periods near `y_guess` at `name` = value, by Newton's method.

    Converged when the projected residual, relative to the state (both in the model's tangent
    metric), is below `tol`. Raises `ShootingFailed` with the reason when it does not (no
    decrease, a non-finite map, `max_iter` steps), never returns an unconverged orbit.
    """
    if periods < 1 or steps < 1:
        raise ParameterError(f"periods = {periods}, steps = {steps}: both must be >= 1")
    Pi, Q, W = neutral_basis(model, name, value)
    y = np.asarray(y_guess, dtype=float)
    scale = max(_size(W, y), 1e-300)
    last = np.inf
    for it in range(max_iter + 1):
        Py, M, _ = (np.asarray(a) for a in map_and_jacobian(model, name, periods, steps, jnp.asarray(y), value))
        if not (np.all(np.isfinite(Py)) and np.all(np.isfinite(M))):
            raise ShootingFailed(f"shooting at {name} = {value:.6g}: the period map is not finite (the motion diverged)")
        r = Py - y
        res = _size(W, Pi @ r) / scale
        if res < tol:
            drift = _size(W, r - Pi @ r) / scale
            return Orbit(y, float(value), periods, multipliers(M, Pi, Q), res, drift, it)
        if it == max_iter or (it >= 3 and res > 0.9 * last):
            why = "no decrease" if it < max_iter else f"{max_iter} iterations"
            raise ShootingFailed(f"shooting at {name} = {value:.6g}, period {periods}: Newton did not converge "
                                 f"({why}; residual {res:.2e} > {tol:.0e})")
        last = res
        A = Pi @ (M - np.eye(y.size)) @ Q
        dz = np.linalg.lstsq(W @ A, -(W @ (Pi @ r)), rcond=None)[0]
        y = y + Q @ dz
    raise AssertionError("unreachable")
