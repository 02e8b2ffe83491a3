"""The loops over fixed steps that every tool runs: advance, record, differentiable moments, switched modes.

All step with a `Stepper` (diffrax solver, stepped by hand) inside `lax.fori_loop`/`lax.scan`:

* step counts may be traced values, so one compiled program serves every operating point, each
  with its own h = T / N, and nothing is recompiled per point under `vmap` or `lax.scan`;
* times are formed as t0 + i h, never accumulated, so the stroboscopic section
  t_k = t0 + k T stays exact over 1e6 steps;
* only what is asked for is kept: samples once per period (the Poincare section), running
  extrema and moments over every step (`running`), optionally a series sampled S times per
  period, optionally tangents renormalised every period (Lyapunov exponents). Memory grows
  with what is kept, not with the steps taken.

Loops:

* `advance`: n steps, the end state (transients).
* `settle`: a transient of whole periods that ends once the section repeats (or at its maximum).
* `record`: whole periods with everything above; the engine of `simulate`, every sweep and
  the exponents.
* `moments`: transient + record as one reverse-differentiable loop (static bounds, a
  `jax.checkpoint` per period): the engine of the objectives and their gradients.
* `switched`: a hybrid system: one of several vector fields per step, chosen by a mode, and a
  jump map applied at each step's end (mode changes, state resets, bookkeeping): the shift.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, PyTree

from jaxgear.integrate import running
from jaxgear.integrate.running import Moments
from jaxgear.integrate.step import Stepper

__all__ = ["advance", "settle", "record", "Record", "moments", "switched"]


def _hold(go, new, old):
    """`new` where `go` (L,), else `old`, for every leaf with a trailing lane axis: a lane past its own step
    count keeps its carry (leaves without a lane axis, e.g. an empty tangent, are the same in every lane)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(go, a, b) if a.shape[-1:] == go.shape else a, new, old)


def advance(f: Callable, args, y, t0, h, n, solver_name: str = "rk4", first=0):
    """Take `n` (may be traced) fixed steps of size h from (t0 + first h, y); returns y(t0 + (first + n) h).

    In the lane-major layout (y (m, L)) `n` may be (L,), one count per lane (a ragged batch):
    the loop runs to the longest and each lane holds its state once its own count is done, so
    every lane takes exactly the steps it would take alone. `first` (the steps taken before, may
    be traced): a transient taken piecewise forms each step's time as one taken whole does.
    """
    stepper = Stepper(f, args, solver_name)
    state = stepper.init(t0 + first * h, y, h)
    ragged = jnp.ndim(n) > 0

    def body(i, carry):
        y, state = carry
        new = stepper.take(t0 + (first + i) * h, y, h, state)
        return _hold(i < n, new, carry) if ragged else new

    return jax.lax.fori_loop(0, jnp.max(n) if ragged else n, body, (y, state))[0]


def settle(f: Callable, args, y, t0, period, steps, n_max, *, observe: Callable, history: int, tol: float,
           lanes: bool = False, rate_factor=1.0, solver_name: str = "rk4"):
    """A transient of at most `n_max` whole periods (may be traced; (L,) with `lanes`) that ends once settled.

    After each period p (`advance` over one period from t0 + p T) the section
    s_p = (value, rate * rate_factor * T) of `observe` (dimensionless where the observables are)
    is compared with the last `history` sections: for each n = 1..history, run_n counts the
    consecutive periods with max |s_p - s_{p-n}| <= tol (1 + max |s_p|). The transient is settled
    once run_n >= n for some n: one whole orbit of n periods has repeated within `tol`. A point
    that never settles runs `n_max` periods, as a fixed transient would.

    With `lanes` (y (n, L)), each lane settles on its own and is held from then on (its state and
    count kept); the loop ends when every lane has settled or reached its own `n_max`.
    Returns (y, periods run) ((L,) with lanes).
    """
    h = period / steps
    width = y.shape[-1:] if lanes else ()
    orbit = jnp.arange(1, history + 1).reshape((history,) + (1,) * len(width))

    def section(t, y):
        value, rate = observe(t, y, args)
        return jnp.concatenate([value, rate * rate_factor * period])

    def body(carry):
        p, y, past, run, done, used = carry
        y_new = advance(f, args, y, t0, h, steps, solver_name, first=p * steps)  # the times a fixed transient has
        y = jnp.where(done, y, y_new) if lanes else y_new
        s = section(t0 + (p + 1) * period, y)
        scale = 1.0 + jnp.max(jnp.abs(s), axis=0)
        repeats = (jnp.max(jnp.abs(s[None] - past), axis=1) <= tol * scale) & (orbit <= p + 1)
        run = jnp.where(repeats, run + 1, 0)
        now = done | jnp.any(run >= orbit, axis=0) | (p + 1 >= n_max)
        used = jnp.where(done, used, p + 1)
        past = jnp.concatenate([s[None], past[:-1]])
        return p + 1, y, past, run, now, used

    s0 = section(t0, y)
    past = jnp.broadcast_to(s0, (history,) + s0.shape)
    start = jnp.zeros(width, bool) | (n_max <= 0)
    count = jnp.asarray(n_max).dtype  # the periods run, of the type the fixed transient's count has
    init = (jnp.zeros((), count), y, past, jnp.zeros((history,) + width, count), start, jnp.zeros(width, count))
    cond = lambda c: ~jnp.all(c[4])  # noqa: E731
    _, y, _, _, _, used = jax.lax.while_loop(cond, body, init)
    return y, used


class Record(eqx.Module):
    """What `record` keeps of `P` periods; observables have a last axis k (None where not asked for)."""

    poincare: Float[Array, "P k"] | None  # observable at t0 + p T
    poincare_rate: Float[Array, "P k"] | None
    poincare_state: Float[Array, "P n"] | None  # state at t0 + p T (keep_states)
    moments: Moments | None  # over every step of the record
    series: Float[Array, "PS k"] | None  # observable at S samples per period (keep_series)
    series_rate: Float[Array, "PS k"] | None
    series_state: Float[Array, "PS n"] | None  # state at the samples (keep_series and keep_states)
    final_state: Float[Array, " n"]  # state at t0 + P T
    final_time: Float[Array, ""]
    finite: Bool[Array, ""]  # every step finite and within `bound`
    log_stretch: Float[Array, " P"] | Float[Array, "P m"] | None  # log growth of the tangent(s) per period
    final_tangent: Float[Array, " n"] | Float[Array, "n m"] | None


def record(f: Callable, args, y, t0, period, steps, n_periods: int, *, observe: Callable | None = None,
           samples: int = 1, keep_series: bool = False, keep_states: bool = False, bound=jnp.inf,
           solver_name: str = "rk4", tangent=None, project: Callable | None = None,
           norm: Callable | None = None, lanes: bool = False, rate_factor=1.0) -> Record:
    """Integrate `n_periods` periods of length `period` with `steps` (may be traced) steps per period.

    `observe(t, y, args) -> (value (k,), rate (k,))`: extrema and moments of `value` are taken
    at every step, the extrema over each step's cubic Hermite interpolant (`running.add_step`,
    with d value/dt = rate * `rate_factor`), so PPV sees peaks between the steps to O(h^4); the
    section keeps value and rate once per period. The series, if kept, holds `samples` equally spaced points per period (`steps`
    must then be a multiple of `samples`), the first on the section. |value| beyond `bound`
    (or not finite) flags a divergence.

    With `tangent` (n,) or (n, m), the derivative of each step map is applied to it as well
    (`jax.linearize`, Benettin) and at every period's end it is renormalised
    (`running.renormalise` with `project`, `norm`); `log_stretch` holds the logarithms of the
    growth factors (maximal exponent = sum / (P period)). Tangents step statelessly (RK4).

    With `lanes`, y is a batch in the lane-major layout (n, L) (`integrate.lanes`): t0,
    period may be (L,), `observe` returns (k, L), a tangent is (n, L) (one per lane) and
    `project`, `norm` act on (n, L); the checks, the renormalisation and the flags are per
    lane, and every field of the result gains a trailing lane axis. `steps` may then be (L,)
    too (a ragged batch, no series): each period runs to the longest count, and a lane past
    its own holds everything it carries (state, moments, tangent), so each lane's numbers are
    those of its own steps.
    """
    stepper = Stepper(f, args, solver_name)
    h = period / steps
    ragged = lanes and jnp.ndim(steps) > 0
    if ragged and keep_series:
        raise ValueError("record: a series needs one step count for the batch (steps of shape (), not (L,))")
    sub = steps // samples
    with_tangent = tangent is not None
    with_observe = observe is not None

    def every(x):  # all(), per lane in the lane-major layout
        return jnp.all(x.reshape(-1, x.shape[-1]), axis=0) if lanes else jnp.all(x)

    def one_period(carry, p):
        y, stats, ok, v = carry
        t_start = t0 + p * period
        if with_observe:
            value, rate = observe(t_start, y, args)
            head_state = y if keep_states else jnp.zeros(0)
            buf = tuple(jnp.zeros((samples,) + a.shape).at[0].set(a) for a in (value, rate, head_state))
        else:
            value = rate = jnp.zeros(0)
            buf = None

        def body(i, c):
            new = step(i, c)
            return _hold(i < steps, new, c) if ragged else new

        def step(i, c):
            y, state, stats, ok, buf, v, before = c
            t = t_start + i * h
            if with_tangent:
                y, lin = jax.linearize(lambda z: stepper.map(t, z, h), y)
                v = lin(v) if v.ndim == y.ndim else jax.vmap(lin, in_axes=1, out_axes=1)(v)
            else:
                y, state = stepper.take(t, y, h, state)
            if with_observe:
                val, r = observe(t + h, y, args)
                now = (val, r * rate_factor)
                stats = running.add_step(stats, before, now, h)
                before = now
                ok = ok & every(jnp.abs(val) < bound)  # False for NaN too; the final state is checked whole
                if keep_series:
                    j = (i + 1) // sub
                    take = ((i + 1) % sub == 0) & (j < samples)

                    def store(b):
                        jj = jnp.minimum(j, samples - 1)
                        return (b[0].at[jj].set(val), b[1].at[jj].set(r),
                                b[2].at[jj].set(y) if keep_states else b[2])

                    buf = jax.lax.cond(take, store, lambda b: b, buf)
            return y, state, stats, ok, buf, v, before

        state = stepper.init(t_start, y, h)
        before = (value, rate * rate_factor) if with_observe else None
        n_loop = jnp.max(steps) if ragged else steps
        y, _, stats, ok, buf, v, _ = jax.lax.fori_loop(0, n_loop, body, (y, state, stats, ok, buf, v, before))
        log_growth = jnp.zeros(())
        if with_tangent:
            v, log_growth = (running.renormalise_lanes if lanes else running.renormalise)(v, project, norm)
        head = carry[0] if keep_states else None
        return (y, stats, ok, v), ((value, rate, head, log_growth), buf if keep_series else None)

    stats0 = running.start(observe(t0, y, args)[0]) if with_observe else ()
    if with_tangent:
        v0 = jnp.asarray(tangent, dtype=y.dtype)
        v0 = running.renormalise_lanes(v0, project, norm)[0] if lanes else running.unit_tangents(v0, project, norm)
    else:
        v0 = jnp.zeros(0)
    init = (y, stats0, jnp.ones(y.shape[-1:] if lanes else (), bool), v0)
    (y_end, stats, ok, v_end), ((pv, pr, ps, logs), series) = jax.lax.scan(one_period, init, jnp.arange(n_periods))
    flat = lambda a: a.reshape((n_periods * samples,) + a.shape[2:])  # noqa: E731
    # an observable may stay finite while its square overflows (1e160 m/s^2): that is no result either
    finite = ok & every(jnp.isfinite(y_end)) & (every(jnp.isfinite(stats[3])) if with_observe else True)
    return Record(
        poincare=pv if with_observe else None,
        poincare_rate=pr if with_observe else None,
        poincare_state=ps,
        moments=running.finish(stats, n_periods * steps, finite) if with_observe else None,
        series=flat(series[0]) if keep_series else None,
        series_rate=flat(series[1]) if keep_series else None,
        series_state=flat(series[2]) if keep_series and keep_states else None,
        final_state=y_end,
        final_time=t0 + n_periods * period,
        finite=finite,
        log_stretch=logs if with_tangent else None,
        final_tangent=v_end if with_tangent else None,
    )


def moments(f: Callable, args, y, t0, period, steps, n_transient, n_record, *, observe: Callable, max_steps: int,
            max_periods: int, bound=jnp.inf, solver_name: str = "rk4", checkpoint: bool = True,
            rate_factor=1.0) -> Moments:
    """Transient + record as one reverse-differentiable loop: the same arithmetic as `advance` then `record`.

    `steps`, `n_transient`, `n_record` may be traced (one program serves every speed); the
    loops run to the static bounds `max_steps` >= steps and `max_periods` >= n_transient +
    n_record, and a `lax.cond` skips what is beyond a point's own counts. That is what makes
    reverse mode possible: a `fori_loop` with a traced trip count is a `while_loop`, which JAX
    cannot transpose. With `checkpoint`, each period is a `jax.checkpoint`: the backward pass
    stores one carry per period and recomputes the steps of one period at a time, so memory is
    O(max_periods + max_steps) states instead of O(max_periods * max_steps).

    Time is formed exactly as `advance` (t0 + i h, i counted from t0) and `record`
    (t_rec + p T + i h) form it, and the extrema are taken over the same Hermite interpolants
    (`rate_factor` as in `record`), so the values equal `simulate`'s to round-off. Under `vmap`
    the conds become selects: vmap over parameters (whose counts agree), not over speeds.
    Stateless steps (RK4).
    """
    stepper = Stepper(f, args, solver_name)
    h = period / steps
    t_rec = t0 + n_transient * period
    n_total = n_transient + n_record

    def one_period(carry, p):
        in_record = p >= n_transient
        t_start = t_rec + (p - n_transient) * period
        base = p * steps

        def step(c, i):
            def take(c):
                y, stats, ok, before = c
                t = jnp.where(in_record, t_start + i * h, t0 + (base + i) * h)
                y1 = stepper.map(t, y, h)

                def accumulate(stats, ok, before):
                    val, rate = observe(t + h, y1, args)
                    now = (val, rate * rate_factor)
                    return running.add_step(stats, before, now, h), ok & jnp.all(jnp.abs(val) < bound), now

                stats, ok, before = jax.lax.cond(in_record, accumulate, lambda s, o, b: (s, o, b), stats, ok, before)
                return y1, stats, ok, before

            return jax.lax.cond(i < steps, take, lambda c: c, c), None

        def run(c):
            y, stats, ok = c
            value, rate = observe(t_start, y, args)  # the first step's start (used in the record only)
            return jax.lax.scan(step, (y, stats, ok, (value, rate * rate_factor)), jnp.arange(max_steps))[0][:3]

        return jax.lax.cond(p < n_total, run, lambda c: c, carry), None

    body = jax.checkpoint(one_period) if checkpoint else one_period
    init = (y, running.start(observe(t0, y, args)[0]), jnp.array(True))
    (y_end, stats, ok), _ = jax.lax.scan(body, init, jnp.arange(max_periods))
    return running.finish(stats, n_record * steps, ok & jnp.all(jnp.isfinite(y_end)))


def switched(fields: Callable[[PyTree], Sequence[tuple[Callable, Any]]], carry: PyTree, h, n_samples: int,
             every: int, *,
             mode: Callable[[PyTree], Array], state: Callable[[PyTree], Array],
             jump: Callable[[PyTree, Array, Array, Array], PyTree], sample: Callable[[PyTree, Array], PyTree],
             solver_name: str = "rk4"):
    """A hybrid system stepped with fixed h from t = 0: `n_samples` samples, one every `every` steps.

    `fields(carry)[k] = (f_k, args_k)` is the vector field of mode k (its arrays may depend on
    the carry, e.g. on the time of an event that changes a forcing). Each step takes the state
    `state(carry)` one step with the field of `mode(carry)` (`lax.switch`, so one program holds
    all modes), then `jump(carry, t, h, y1) -> carry` applies what happens at the step's end
    (a mode change, a reset map of the state, running bookkeeping) as array selects: no Python
    control flow, so the whole run stays differentiable. After every `every` steps
    `sample(carry, t)` is stored. Returns (final carry, samples stacked along a leading axis).
    Stateless steps (RK4), since a jump may change the state.
    """
    def one(c, i):
        t = i * h
        steppers = [Stepper(f, a, solver_name) for f, a in fields(c)]
        branches = [lambda y, s=s: s.map(t, y, h) for s in steppers]
        y1 = jax.lax.switch(mode(c), branches, state(c))
        return jump(c, t, h, y1), None

    def block(c, k):
        c, _ = jax.lax.scan(one, c, k * every + jnp.arange(every))
        return c, sample(c, (k + 1) * every * h)

    return jax.lax.scan(block, carry, jnp.arange(n_samples))
