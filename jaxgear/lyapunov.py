"""Lyapunov exponents by tangent propagation (Benettin et al. 1980), for any vector field.

The state is advanced by fixed RK4 steps y_{i+1} = Phi_h(t_i, y_i) (diffrax's convention
`f(t, y, args)`), and tangent vectors by the derivative of that same step map,
v_{i+1} = DPhi_h(t_i, y_i) v_i, obtained with `jax.linearize` / `jax.jvp` (one linearisation
per step, shared by all k tangent vectors through `vmap`; no Jacobian is formed). Every
`renorm_every` steps the tangent vectors are re-orthonormalised (k = 1: normalised; k > 1:
QR) and the logarithms of the stretch factors accumulated:

    lambda_j = (1 / (n tau)) sum_blocks log |R_jj|,    tau = renorm_every * dt.

Because the exponents are those of the numerical map, they converge to the flow's as the
step shrinks (at the integrator's order). For the backlash dead zone see docs/lyapunov.md.

Both functions are pure: usable under `jax.jit` and `jax.vmap` (step counts derived from the
Python floats dt, t_transient, t_total, renorm_every are static), and they return the running
estimate after every block for convergence plots.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import diffrax
import jax
import jax.numpy as jnp

from jaxgear import integrate, solvers


class Exponents(NamedTuple):
    exponents: jax.Array  # (k,) per unit time, decreasing
    running: jax.Array  # (n_blocks, k) running estimates after each block
    final_state: jax.Array
    final_tangents: jax.Array  # (n, k) orthonormal


def _step_map(f, args, solver_name="rk4"):
    solver = solvers.get_solver(solver_name, adaptive=False)
    term = diffrax.ODETerm(f)

    def step(t, y, h):
        return solver.step(term, t, t + h, y, args, None, made_jump=False)[0]

    return step


def tangent_blocks(f, args, y, V, t0, h, steps_per_block, n_blocks: int, *, project: Callable | None = None,
                   norm: Callable | None = None, solver_name: str = "rk4"):
    """Propagate state y and tangents V (n, k) for n_blocks blocks of `steps_per_block` (may be traced) steps.

    After each block the tangents are projected (`project(v) -> v`, applied to each column, e.g.
    to remove a symmetry direction), measured in the inner product of `norm` (`norm(v) -> scaled
    v`, a linear map; Euclidean by default) and re-orthonormalised by QR. Returns (log stretch factors (n_blocks, k), y, V, t).
    """
    step = _step_map(f, args, solver_name)
    scale = (lambda v: v) if norm is None else norm
    proj = (lambda V: V) if project is None else jax.vmap(project, in_axes=1, out_axes=1)

    def one_step(i, c):
        y, V, tb = c
        t = tb + i * h
        y1, lin = jax.linearize(lambda z: step(t, z, h), y)
        return y1, jax.vmap(lin, in_axes=1, out_axes=1)(V), tb

    def block(c, _):
        y, V, tb = c
        y, V, _ = jax.lax.fori_loop(0, steps_per_block, one_step, (y, V, tb))
        V = proj(V)
        W = jax.vmap(scale, in_axes=1, out_axes=1)(V)
        Q, R = jnp.linalg.qr(W)
        d = jnp.diagonal(R)
        sign = jnp.where(d < 0, -1.0, 1.0)
        # back to state coordinates: V = W R^-1 in the scaled metric, i.e. unscale Q
        V = jnp.linalg.solve(R.T, V.T).T * sign
        return (y, V, tb + steps_per_block * h), jnp.log(jnp.abs(d))

    (y, V, t_end), logs = jax.lax.scan(block, (y, V, t0), None, length=n_blocks)
    return logs, y, V, t_end


def spectrum(f, y0, args, *, k: int, dt: float, t_transient: float, t_total: float, renorm_every: int,
             t0: float = 0.0, V0=None, project=None, norm=None, key=None) -> Exponents:
    """The k largest Lyapunov exponents of dy/dt = f(t, y, args), per unit time, in decreasing order.

    Arguments:
        y0: initial state; integrated for `t_transient` before the exponents are measured over `t_total`.
        dt: RK4 step; renorm_every: steps between re-orthonormalisations.
        V0: initial tangents (n, k); default random (`key`) orthonormal.
        project, norm: see `tangent_blocks`.
    """
    y0 = jnp.asarray(y0, dtype=jnp.float64)
    n_transient = int(round(t_transient / dt))
    n_blocks = int(round(t_total / (dt * renorm_every)))
    if n_blocks < 1:
        raise ValueError("t_total must cover at least one renormalisation interval (renorm_every * dt)")
    y = integrate.advance(f, args, y0, t0, dt, n_transient)
    if V0 is None:
        key = jax.random.key(0) if key is None else key
        V0 = jnp.linalg.qr(jax.random.normal(key, (y0.shape[0], k)))[0]
    V0 = V0 if project is None else jax.vmap(project, in_axes=1, out_axes=1)(V0)
    # start orthonormal in the measuring metric, so the first block counts growth only
    W0 = V0 if norm is None else jax.vmap(norm, in_axes=1, out_axes=1)(V0)
    V0 = jnp.linalg.solve(jnp.linalg.qr(W0)[1].T, V0.T).T
    logs, y, V, _ = tangent_blocks(f, args, y, V0, t0 + n_transient * dt, dt, renorm_every, n_blocks,
                                   project=project, norm=norm)
    tau = renorm_every * dt
    running = jnp.cumsum(logs, axis=0) / (tau * jnp.arange(1, n_blocks + 1))[:, None]
    return Exponents(running[-1], running, y, V)


def max_exponent(f, y0, args, *, dt: float, t_transient: float, t_total: float, renorm_every: int,
                 t0: float = 0.0, v0=None, project=None, norm=None, key=None) -> Exponents:
    """The maximal Lyapunov exponent (one tangent vector, Benettin); `exponents` has shape (1,)."""
    V0 = None if v0 is None else jnp.asarray(v0, dtype=jnp.float64)[:, None] / jnp.linalg.norm(v0)
    return spectrum(f, y0, args, k=1, dt=dt, t_transient=t_transient, t_total=t_total, renorm_every=renorm_every,
                    t0=t0, V0=V0, project=project, norm=norm, key=key)


def two_trajectory(f, y0, args, *, dt: float, t_transient: float, t_total: float, renorm_every: int,
                   d0: float = 1e-8, t0: float = 0.0, direction=None, project=None, norm=None) -> Exponents:
    """The maximal exponent by the two-nearby-trajectories method, an independent check of `max_exponent`.

    A companion trajectory starts `d0` away (in the metric of `norm`) along `direction`; every
    `renorm_every` steps the separation is measured, its log growth accumulated, and the companion
    pulled back to distance d0 along the current separation (Benettin's renormalisation, with a
    finite difference instead of the linearised step).
    """
    y0 = jnp.asarray(y0, dtype=jnp.float64)
    scale = (lambda v: v) if norm is None else norm
    proj = (lambda v: v) if project is None else project
    n_transient = int(round(t_transient / dt))
    n_blocks = int(round(t_total / (dt * renorm_every)))
    y = integrate.advance(f, args, y0, t0, dt, n_transient)
    u = jnp.ones_like(y0) if direction is None else jnp.asarray(direction, dtype=jnp.float64)
    u = proj(u)
    u = u / jnp.linalg.norm(scale(u))
    step = _step_map(f, args)

    def block(c, _):
        y1, y2, tb = c

        def one(i, cc):
            a, b = cc
            t = tb + i * dt
            return step(t, a, dt), step(t, b, dt)

        y1, y2 = jax.lax.fori_loop(0, renorm_every, one, (y1, y2))
        sep = proj(y2 - y1)
        d = jnp.linalg.norm(scale(sep))
        return (y1, y1 + sep * (d0 / d), tb + renorm_every * dt), jnp.log(d / d0)

    (y, _, _), logs = jax.lax.scan(block, (y, y + d0 * u, t0 + n_transient * dt), None, length=n_blocks)
    tau = renorm_every * dt
    running = (jnp.cumsum(logs) / (tau * jnp.arange(1, n_blocks + 1)))[:, None]
    return Exponents(running[-1], running, y, None)
