"""Lyapunov exponents by tangent propagation (Benettin et al. 1980), for any vector field and any model.

The state is advanced by fixed RK4 steps y_{i+1} = Phi_h(t_i, y_i) (diffrax's convention
`f(t, y, args)`), and tangent vectors by the derivative of that same step map,
v_{i+1} = DPhi_h(t_i, y_i) v_i, obtained with `jax.linearize` (one linearisation per step,
shared by all k tangent vectors through `vmap`; no Jacobian is formed). Every `renorm_every`
steps the tangent vectors are re-orthonormalised (k = 1: normalised; k > 1: QR) and the
logarithms of the stretch factors accumulated:

    lambda_j = (1 / (n tau)) sum_blocks log |R_jj|,    tau = renorm_every * dt.

Because the exponents are those of the numerical map, they converge to the flow's as the
step shrinks (at the integrator's order). For the backlash dead zone see docs/lyapunov.md.
The loop is the engine's `integrate.record` (a renormalisation block is one of its periods).

* `spectrum`, `max_exponent`, `two_trajectory`: of a vector field f(t, y, args) from y0; pure,
  usable under `jax.jit` and `jax.vmap`, with the running estimate after every block.
* `lyapunov(model, ...)`: the maximal exponent of a model at its operating point or over a
  sweep (the sweep engine with `lyapunov=True`), as a labelled Dataset.
"""

from __future__ import annotations

from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import xarray as xr
from jaxtyping import Array, Float

from jaxgear import integrate
from jaxgear.integrate import running

__all__ = ["Exponents", "spectrum", "max_exponent", "two_trajectory", "lyapunov"]


class Exponents(eqx.Module):
    exponents: Float[Array, " k"]  # per unit time, decreasing
    running: Float[Array, "blocks k"]  # running estimates after each block
    final_state: Float[Array, " n"]
    final_tangents: Float[Array, "n k"] | None  # orthonormal in the measuring metric


def _blocks(t_total, dt, renorm_every):
    n_blocks = int(round(t_total / (dt * renorm_every)))
    if n_blocks < 1:
        raise ValueError("t_total must cover at least one renormalisation interval (renorm_every * dt)")
    return n_blocks


def spectrum(f, y0, args, *, k: int, dt: float, t_transient: float, t_total: float, renorm_every: int,
             t0: float = 0.0, V0=None, project: Callable | None = None, norm: Callable | None = None,
             key=None) -> Exponents:
    """The k largest Lyapunov exponents of dy/dt = f(t, y, args), per unit time, in decreasing order.

    Arguments:
        y0: initial state; integrated for `t_transient` before the exponents are measured over `t_total`.
        dt: RK4 step; renorm_every: steps between re-orthonormalisations.
        V0: initial tangents (n, k); default random (`key`) orthonormal.
        project: v -> v with neutral directions removed (applied to each column);
        norm: v -> the linear scaling whose Euclidean norm measures growth (default Euclidean).
    """
    y0 = jnp.asarray(y0, dtype=jnp.float64)
    n_transient = int(round(t_transient / dt))
    n_blocks = _blocks(t_total, dt, renorm_every)
    y = integrate.advance(f, args, y0, t0, dt, n_transient)
    if V0 is None:
        key = jax.random.key(0) if key is None else key
        V0 = jnp.linalg.qr(jax.random.normal(key, (y0.shape[0], k)))[0]
    tau = renorm_every * dt
    rec = integrate.record(f, args, y, t0 + n_transient * dt, tau, renorm_every, n_blocks, tangent=V0,
                           project=project, norm=norm)
    running_estimate = jnp.cumsum(rec.log_stretch, axis=0) / (tau * jnp.arange(1, n_blocks + 1))[:, None]
    return Exponents(running_estimate[-1], running_estimate, rec.final_state, rec.final_tangent)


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
    n_blocks = _blocks(t_total, dt, renorm_every)
    y = integrate.advance(f, args, y0, t0, dt, n_transient)
    u = jnp.ones_like(y0) if direction is None else jnp.asarray(direction, dtype=jnp.float64)
    u = running.unit_tangents(u, proj, scale)

    tau = renorm_every * dt
    h = tau / renorm_every  # the step `record` takes in a block of length tau
    t_start = t0 + n_transient * dt

    def block(c, p):
        y1, y2 = c
        tb = t_start + p * tau  # block times formed as `record` forms them, so y1 is `max_exponent`'s trajectory
        # each trajectory on its own (not vmapped): the arithmetic of a single state
        y1 = integrate.advance(f, args, y1, tb, h, renorm_every)
        y2 = integrate.advance(f, args, y2, tb, h, renorm_every)
        sep = proj(y2 - y1)
        d = jnp.linalg.norm(scale(sep))
        return (y1, y1 + sep * (d0 / d)), jnp.log(d / d0)

    (y, _), logs = jax.lax.scan(block, (y, y + d0 * u), jnp.arange(n_blocks))
    running_estimate = (jnp.cumsum(logs) / (tau * jnp.arange(1, n_blocks + 1)))[:, None]
    return Exponents(running_estimate[-1], running_estimate, y, None)


def lyapunov(model=None, *, gear: int | None = None, rpm=None, param: str | None = None, values=None,
             transient: int | None = None, periods: int | None = None, steps: int | None = None,
             progress: bool = False) -> xr.Dataset:
    """The maximal Lyapunov exponent of a model: at its operating point, or over speeds and/or a parameter.

    Every point from the model's initial state (the sweep engine, `lyapunov=True`): `mle` (per
    unit of the model's time), `mle_per_period`, `regime` ('chaotic' where the model's
    threshold says so), with the Poincare samples and PPV/RMS of the same run. Without `rpm`
    and `param`, the one point the model is at (a Dataset of scalars). `progress`: points done,
    rate and ETA on stderr (`jaxgear.progress`).
    """
    from jaxgear.models import as_model
    from jaxgear.studies.sweep import bifurcation

    m = as_model(model, gear=gear)
    single = rpm is None and param is None
    if single and m.speed_axis is not None:
        rpm = [float(getattr(m, m.speed_axis))]
    elif single:  # no speed axis: a one-value axis of a parameter, at the model's own value
        param = m.differentiable_parameters()[0]
        values = [float(getattr(m.params, param))]
    ds = bifurcation(m, rpm=rpm, param=param, values=values, sweep="independent", transient=transient,
                     periods=periods, steps=steps, lyapunov=True, progress=progress)
    if single:
        ds = ds.isel({d: 0 for d in ds["mle"].dims}).drop_vars([c for c in ds.coords if c != "sample"])
    return ds
