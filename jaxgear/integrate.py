"""Fixed-step stroboscopic integration: the engine under `simulate` and every sweep.

A diffrax solver is stepped by hand (`solver.step`, diffrax's manual-stepping
pattern) inside `lax.fori_loop`s, so that

* step counts may be traced values: one compiled program serves every speed,
  each point taking its own h = T/N, and under `vmap` or `lax.scan` nothing is
  recompiled per point;
* times are computed as t0 + i h, never accumulated, so the stroboscopic
  section t_k = t0 + k T stays exact over 1e6 steps;
* only what is asked for is kept: Poincare samples once per period, running
  extrema and moments of the observables over every step, and (optionally) a
  series sampled a fixed number of times per period. Memory grows with the
  samples kept, not with the steps taken.

Any model plugs in through a vector field `f(t, y, args)` (diffrax convention)
and an observable `observe(t, y, args) -> (value (k,), rate (k,))`.
"""

from __future__ import annotations

from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp

from jaxgear import solvers


def advance(f, args, y, t0, h, n, solver_name: str = "rk4"):
    """Take `n` (may be traced) fixed steps of size h from (t0, y); returns y(t0 + n h)."""
    solver = solvers.get_solver(solver_name, adaptive=False)
    term = diffrax.ODETerm(f)
    state = solver.init(term, t0, t0 + h, y, args)

    def body(i, carry):
        y, state = carry
        t = t0 + i * h
        y1, _, _, state, _ = solver.step(term, t, t + h, y, args, state, made_jump=False)
        return y1, state

    return jax.lax.fori_loop(0, n, body, (y, state))[0]


class Record(NamedTuple):
    """What `record` keeps of n_periods periods. Observables have a last axis k."""

    poincare: jax.Array  # (P, k) observable at t0 + p T
    poincare_rate: jax.Array  # (P, k)
    poincare_state: jax.Array | None  # (P, n) state at t0 + p T (if keep_states)
    maximum: jax.Array  # (k,) over every step of the record
    minimum: jax.Array  # (k,)
    mean: jax.Array  # (k,) time average (uniform grid, whole periods)
    mean_square: jax.Array  # (k,)
    series: jax.Array | None  # (P * S, k) observable at S samples per period (if keep_series)
    series_rate: jax.Array | None
    series_state: jax.Array | None  # (P * S, n) state at the samples (if keep_series and keep_states)
    final_state: jax.Array  # state at t0 + P T
    final_time: jax.Array
    finite: jax.Array  # bool: every step finite and within `bound`
    log_stretch: jax.Array | None  # (P,) log of the tangent's growth over each period (if tangent given)


def record(f, observe, args, y, t0, period, steps, n_periods: int, samples: int = 1, *, keep_series=False,
           keep_states=False, bound=jnp.inf, solver_name="rk4", tangent=None, project=None, norm=None) -> Record:
    """Integrate `n_periods` periods of length `period` with `steps` (may be traced) steps per period.

    Extrema and moments of the observable are taken at every step (so PPV sees the true
    peaks to the step resolution, at no measurable cost: XLA overlaps the observable with
    the stepping). The series, if kept, holds `samples` equally spaced points per period
    (`steps` must then be a multiple of `samples`), the first on the stroboscopic section.
    `bound` flags |observable| beyond it as a divergence (NaN and inf always are).

    With `tangent` (a state-shaped vector) the derivative of each step map is applied to it as
    well (`jax.linearize`, Benettin), and at the end of every period it is projected
    (`project(v)`), measured (`norm(v)`: a linear scaling, Euclidean by default) and renormalised;
    `log_stretch` holds the logarithms of the growth factors (MLE = sum / (P period)).
    """
    solver = solvers.get_solver(solver_name, adaptive=False)
    term = diffrax.ODETerm(f)
    h = period / steps
    sub = steps // samples
    n_state = y.shape[0]

    scale = (lambda v: v) if norm is None else norm
    proj = (lambda v: v) if project is None else project
    with_tangent = tangent is not None

    def one_period(carry, p):
        y, stats, ok, v = carry
        t_start = t0 + p * period
        value, rate = observe(t_start, y, args)
        k = value.shape[0]
        buf = (jnp.zeros((samples, k)).at[0].set(value), jnp.zeros((samples, k)).at[0].set(rate),
               jnp.zeros((samples, n_state if keep_states else 0)).at[0].set(y if keep_states else jnp.zeros(0)))

        def body(i, c):
            y, state, stats, ok, buf, v = c
            t = t_start + i * h
            if with_tangent:
                y, lin = jax.linearize(lambda z: solver.step(term, t, t + h, z, args, None, made_jump=False)[0], y)
                v = lin(v)
            else:
                y, _, _, state, _ = solver.step(term, t, t + h, y, args, state, made_jump=False)
            val, r = observe(t + h, y, args)
            mx, mn, s1, s2 = stats
            stats = (jnp.maximum(mx, val), jnp.minimum(mn, val), s1 + val, s2 + val * val)
            ok = ok & jnp.all(jnp.abs(val) < bound)  # False for NaN too; the final state is checked whole
            if keep_series:
                j = (i + 1) // sub
                take = ((i + 1) % sub == 0) & (j < samples)

                def store(b):
                    jj = jnp.minimum(j, samples - 1)
                    return (b[0].at[jj].set(val), b[1].at[jj].set(r),
                            b[2].at[jj].set(y) if keep_states else b[2])

                buf = jax.lax.cond(take, store, lambda b: b, buf)
            return y, state, stats, ok, buf, v

        state = solver.init(term, t_start, t_start + h, y, args)
        y, _, stats, ok, buf, v = jax.lax.fori_loop(0, steps, body, (y, state, stats, ok, buf, v))
        log_growth = jnp.zeros(())
        if with_tangent:
            v = proj(v)
            size = jnp.linalg.norm(scale(v))
            log_growth = jnp.log(size)
            v = v / size
        return (y, stats, ok, v), ((value, rate, y_head(carry[0]), log_growth), buf if keep_series else None)

    def y_head(y):
        return y if keep_states else None

    value0, _ = observe(t0, y, args)
    big = jnp.full_like(value0, jnp.inf)
    zero = jnp.zeros_like(value0)
    v0 = jnp.zeros(0)
    if with_tangent:
        v0 = proj(jnp.asarray(tangent, dtype=y.dtype))
        v0 = v0 / jnp.linalg.norm(scale(v0))
    init = (y, (-big, big, zero, zero), jnp.array(True), v0)
    (y_end, (mx, mn, s1, s2), ok, _), ((pv, pr, ps, logs), series) = jax.lax.scan(one_period, init,
                                                                                  jnp.arange(n_periods))
    n = n_periods * steps
    flat = lambda a: a.reshape((n_periods * samples,) + a.shape[2:])  # noqa: E731
    return Record(
        poincare=pv,
        poincare_rate=pr,
        poincare_state=ps,
        maximum=mx,
        minimum=mn,
        mean=s1 / n,
        mean_square=s2 / n,
        series=flat(series[0]) if keep_series else None,
        series_rate=flat(series[1]) if keep_series else None,
        series_state=flat(series[2]) if keep_series and keep_states else None,
        final_state=y_end,
        final_time=t0 + n_periods * period,
        finite=ok & jnp.all(jnp.isfinite(y_end)),
        log_stretch=logs if with_tangent else None,
    )


class Moments(NamedTuple):
    """Extrema and moments of the observable over every step of the record (what `moments` keeps)."""

    maximum: jax.Array  # (k,)
    minimum: jax.Array  # (k,)
    mean: jax.Array  # (k,)
    mean_square: jax.Array  # (k,)
    finite: jax.Array  # bool


def moments(f, observe, args, y, t0, period, steps, n_transient, n_record, *, max_steps: int, max_periods: int,
            bound=jnp.inf, solver_name: str = "rk4", checkpoint: bool = True) -> Moments:
    """Transient + record as one reverse-differentiable loop: the same arithmetic as `advance` then `record`.

    `steps`, `n_transient`, `n_record` may be traced (one program serves every speed); the
    loops run to the static bounds `max_steps` >= steps and `max_periods` >= n_transient +
    n_record, and a `lax.cond` skips what is beyond a point's own counts. That is what makes
    reverse mode possible: a `fori_loop` with a traced trip count is a `while_loop`, which JAX
    cannot transpose. With `checkpoint`, each period is a `jax.checkpoint`: the backward pass
    stores one carry per period and recomputes the steps of one period at a time, so memory is
    O(max_periods + max_steps) states instead of O(max_periods * max_steps).

    Time is formed exactly as `advance` (t0 + i h, i counted from t0) and `record`
    (t_rec + p T + i h) form it, so the values equal `simulate`'s to round-off. Under `vmap`
    the conds become selects: vmap over parameters (whose counts agree), not over speeds.
    """
    solver = solvers.get_solver(solver_name, adaptive=False)
    term = diffrax.ODETerm(f)
    h = period / steps
    t_rec = t0 + n_transient * period
    n_total = n_transient + n_record

    def one_period(carry, p):
        in_record = p >= n_transient
        t_start = t_rec + (p - n_transient) * period
        base = p * steps

        def step(c, i):
            def take(c):
                y, stats, ok = c
                t = jnp.where(in_record, t_start + i * h, t0 + (base + i) * h)
                y1 = solver.step(term, t, t + h, y, args, None, made_jump=False)[0]

                def accumulate(stats, ok):
                    val, _ = observe(t + h, y1, args)
                    mx, mn, s1, s2 = stats
                    return (jnp.maximum(mx, val), jnp.minimum(mn, val), s1 + val, s2 + val * val), \
                        ok & jnp.all(jnp.abs(val) < bound)

                stats, ok = jax.lax.cond(in_record, accumulate, lambda s, o: (s, o), stats, ok)
                return y1, stats, ok

            return jax.lax.cond(i < steps, take, lambda c: c, c), None

        def run(c):
            return jax.lax.scan(step, c, jnp.arange(max_steps))[0]

        return jax.lax.cond(p < n_total, run, lambda c: c, carry), None

    body = jax.checkpoint(one_period) if checkpoint else one_period
    value0, _ = observe(t0, y, args)
    big = jnp.full_like(value0, jnp.inf)
    zero = jnp.zeros_like(value0)
    init = (y, (-big, big, zero, zero), jnp.array(True))
    (y_end, (mx, mn, s1, s2), ok), _ = jax.lax.scan(body, init, jnp.arange(max_periods))
    n = n_record * steps
    return Moments(mx, mn, s1 / n, s2 / n, ok & jnp.all(jnp.isfinite(y_end)))
