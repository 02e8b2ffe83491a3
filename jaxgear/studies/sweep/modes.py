"""The sweep's compiled programs: one operating point, independent batches, continuation chains.

* `point`: set the point's leaves on the model, assemble, (re)start, transient, record (with
  the maximal exponent's tangent on request). Pure: vmapped and scanned.
* `run_independent`: every point from the model's initial state (or a perturbed one for an
  ensemble): batches of points that share their loop bounds, vmapped, in a `lax.map`; the
  batches laid out and dealt over the devices by `jaxgear.placement.layout`.
* `run_chains`: numerical continuation along the sweep axis: each point starts from the final
  state of its neighbour with the forcing phase kept continuous (t0' = t_end w_old / w_new); a
  chain is a `lax.scan`, the lanes of one position (the other axis) are vmapped, chains run one
  after another on a device. A point that diverges restarts its successor from the initial state.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear import integrate, progress as reporting
from jaxgear.integrate.running import Moments
from jaxgear.models import Model
from jaxgear.placement import devices, layout
from jaxgear.studies.sweep.grid import Grid, point_values

__all__ = ["PointResult", "point", "lane_points", "lane_coefficients", "run_independent", "run_chains"]


class PointResult(eqx.Module):
    """What a sweep keeps of one point."""

    poincare: Float[Array, "P k"]
    poincare_rate: Float[Array, "P k"]
    moments: Moments  # of the observables over every step of the record (and whether all were finite)
    log_stretch: Float[Array, " P"]  # per-period log growth of the tangent ((0,) without Lyapunov)
    period: Float[Array, ""]  # stroboscopic period (units of t)


def _start(model: Model, param, x, y_start, phase_start, fresh, key):
    """A point's model and arrays, and where it starts: its equilibrium (perturbed by `key`) at t = 0 when
    `fresh`, else the given state at the time of the given forcing phase. Returns (m, args, y0, t0, forcing rate)."""
    m = model.with_values(point_values(model, param, x))
    args = m.prepare(m.arrays())
    y_eq = m.initial_state(args)
    if key is not None:
        y_eq = m.perturb(args, y_eq, key)
    rate = m.forcing_rate(args)
    return m, args, jnp.where(fresh, y_eq, y_start), jnp.where(fresh, 0.0, phase_start / rate), rate


def point(model: Model, param, n_record, samples, x, y_start, phase_start, fresh, steps, n_transient, key=None,
          lyapunov=False):
    """One operating point: set its leaves, assemble, (re)start, transient, record. Pure; vmapped and scanned.

    `steps` should not be batched under `vmap` (a loop whose trip count differs between lanes
    runs in lockstep with a select on every carry); `n_transient` may be, as a sweep's batch
    batches it so that every point takes its own transient.
    """
    m, args, y0, t0, rate = _start(model, param, x, y_start, phase_start, fresh, key)
    T = m.period(args)
    h = T / steps
    y = integrate.advance(m.vector_field, args, y0, t0, h, n_transient * steps)
    tangent = dict(tangent=m.tangent_start(args), project=lambda v: m.tangent_project(v, args),
                   norm=lambda v: m.tangent_norm(v, args)) if lyapunov else {}
    rec = integrate.record(m.vector_field, args, y, t0 + n_transient * T, T, steps, n_record, observe=m.observe,
                           samples=samples, bound=m.bound, rate_factor=m.rate_factor(args), **tangent)
    logs = rec.log_stretch if lyapunov else jnp.zeros(0)
    out = PointResult(rec.poincare, rec.poincare_rate, rec.moments, logs, T)
    return out, rec.final_state, rec.final_time * rate, rec.finite


def lane_coefficients(model: Model, param) -> tuple[str, ...] | None:
    """The coefficients a lane-major batch of this sweep splits off (`integrate.lanes`), or None: vmap instead.

    None where the model has no lane form or a swept leaf enters its matrices other than affinely.
    """
    if type(model).lane_form is Model.lane_form:
        return None
    swept = list(point_values(model, param, {"rpm": 0.0, "value": 0.0}))
    kinds = {name: model.lane_dependence(name) for name in swept}
    if any(kind not in ("forcing", "affine") for kind in kinds.values()):
        return None
    return tuple(name for name, kind in kinds.items() if kind == "affine")


def lane_points(model: Model, param, n_record, samples, coefficients, x, y_start, phase_start, fresh, steps,
                n_transient, key=None, lyapunov=False):
    """`vmap(point)` of a batch (leaves of x, y_start (L, n), ... with a leading lane axis) in the lane-major layout.

    Each point is set up as `point` sets it up (vmapped: assembly, initial state, period); the
    batch then steps as one (n, L) system (`integrate.lanes`) through the same loops. Returns
    what `vmap(point)` returns, to rounding (`tests/test_lanes.py`). `steps` and `n_transient`
    may be scalars or (L,): a ragged batch, each lane taking its own counts (`integrate.loops`
    holds a lane once its own are done), so a point's numbers do not depend on its batch.
    """
    def setup(x1, y1, ph1, fr1, k1):
        m, args, y0, t0, rate = _start(model, param, x1, y1, ph1, fr1, k1)
        tangent = m.tangent_start(args) if lyapunov else jnp.zeros(0)
        factor = jnp.asarray(m.rate_factor(args), dtype=jnp.float64)
        return args, model.lane_form(args, coefficients), y0, t0, m.period(args), rate, tangent, factor

    args, forms, y0, t0, T, rate, v0, factor = jax.vmap(setup)(x, y_start, phase_start, fresh, key)
    batch = integrate.lanes.pack(forms, coefficients)
    h = T / steps
    y = integrate.advance(integrate.lanes.field, batch, y0.T, t0, h, n_transient * steps)
    tangent = {}
    if lyapunov:
        per_lane = lambda fn: lambda v: jax.vmap(fn, in_axes=(1, 0), out_axes=1)(v, args)  # noqa: E731
        tangent = dict(tangent=v0.T, project=per_lane(model.tangent_project), norm=per_lane(model.tangent_norm))
    rec = integrate.record(integrate.lanes.field, batch, y, t0 + n_transient * T, T, steps, n_record,
                           observe=integrate.lanes.observe, samples=samples, bound=model.bound, lanes=True,
                           rate_factor=factor, **tangent)
    first = lambda a: jnp.moveaxis(a, -1, 0)  # noqa: E731  lanes back to the leading axis
    logs = first(rec.log_stretch) if lyapunov else jnp.zeros((T.shape[0], 0))
    out = PointResult(first(rec.poincare), first(rec.poincare_rate), jax.tree_util.tree_map(first, rec.moments), logs, T)
    return out, rec.final_state.T, rec.final_time * rate, rec.finite


# Chains are stepped side by side from this many lanes on: below it the lane engine's batch step costs more than
# the chains' single-lane steps one after another (2 lanes: 3.2-4.9 us per lane-step against 1.7 alone; 8: 0.9-1.2)
MERGED_CHAIN_LANES = 8


def _state_like(model: Model):
    """Zeros of the state's shape (a continuation's 'previous state' before its first point)."""
    shape = jax.eval_shape(lambda: model.initial_state(model.prepare(model.arrays()))).shape
    return jnp.zeros(shape)


def _report(live, count, out):
    """With a live progress bar, tell it `count` more points are done once `out` is computed (nothing otherwise)."""
    if live:
        jax.debug.callback(reporting.tick, count, jnp.sum(out.period))


@eqx.filter_jit
def _independent(model, param, n_record, samples, lyapunov, live, parts):
    """One device's share. parts: one (xs, steps, transient, keys, points) per batch width, xs leaves,
    steps and transient (batches, B), points (batches,) the real ones in each: lax.map over the
    batches. A batch of a model with a lane form runs in the lane engine (ragged: each member its
    own steps and transient; one point alone as L = 1, which is faster than its vector field);
    else vmapped, its members sharing their steps per period (the layout puts only equal counts
    together) and each taking its own transient."""
    zero = _state_like(model)
    coefficients = lane_coefficients(model, param)

    def batch(item):
        x, n, tr, key, count = item
        width = jax.tree_util.tree_leaves(x)[0].shape[0]
        if coefficients is not None:
            keys = None if key is None else jax.vmap(jax.random.wrap_key_data)(key)
            y_zero = jnp.zeros((width,) + zero.shape)
            if width == 1:
                n, tr = n[0], tr[0]  # scalar bounds: the plain loops, nothing held
            out = lane_points(model, param, n_record, samples, coefficients, x, y_zero, jnp.zeros(width),
                              jnp.ones(width, bool), n, tr, keys, lyapunov)[0]
        else:
            def one(x1, tr1, k1):
                k1 = None if k1 is None else jax.random.wrap_key_data(k1)
                return point(model, param, n_record, samples, x1, zero, 0.0, True, n[0], tr1, k1, lyapunov)[0]

            out = jax.vmap(one)(x, tr, key)
        _report(live, count, out)
        return out

    return tuple(jax.lax.map(batch, part) for part in parts)


@eqx.filter_jit
def _continuation(model, param, n_record, samples, lyapunov, live, xs, steps, transient, kept):
    """One device's chains of continuation: xs leaves (chains, L, lanes); steps, transient (chains, L);
    kept (chains, L) the points of each position that are the sweep's (for the progress bar).

    A chain is a lax.scan along the sweep axis, with the lanes of one position (the other axis:
    same speed, hence the same steps and transient) stepped together. In the lane engine the
    device's chains (directions, chunks) run side by side as lanes of one scan when they make at
    least `MERGED_CHAIN_LANES` lanes, each lane with its own bounds (a ragged batch); otherwise, and
    without a lane form, they run one after another.
    """
    zero = _state_like(model)
    coefficients = lane_coefficients(model, param)

    def chain(item):
        xc, nc, tc, kc = item
        lanes = jax.tree_util.tree_leaves(xc)[0].shape[1]

        def step(carry, pos):
            y_prev, phase_prev, ok_prev, is_first = carry
            x, n, tr, count = pos
            fresh = is_first | ~ok_prev
            if coefficients is not None:  # at every width: L = 1 too is faster than the point's field
                out, y_end, phase_end, ok = lane_points(model, param, n_record, samples, coefficients, x, y_prev,
                                                        phase_prev, fresh, n, tr, lyapunov=lyapunov)
            else:
                def one(x1, y1, ph1, fr1):
                    return point(model, param, n_record, samples, x1, y1, ph1, fr1, n, tr, lyapunov=lyapunov)

                out, y_end, phase_end, ok = jax.vmap(one)(x, y_prev, phase_prev, fresh)
            _report(live, count, out)
            return (y_end, phase_end, ok, jnp.array(False)), out

        init = (jnp.zeros((lanes,) + zero.shape), jnp.zeros(lanes), jnp.ones(lanes, bool), jnp.array(True))
        return jax.lax.scan(step, init, (xc, nc, tc, kc))[1]

    n_chains, length, lanes = jax.tree_util.tree_leaves(xs)[0].shape[:3]
    counts = kept * lanes
    if coefficients is None or n_chains == 1 or n_chains * lanes < MERGED_CHAIN_LANES:
        return jax.lax.map(chain, (xs, steps, transient, counts))
    # the lane engine steps every chain of the device side by side, as lanes of one chain: each lane keeps
    # its own position's bounds (ragged), so a chain's numbers are those it has when it runs alone
    merge = lambda a: jnp.swapaxes(a, 0, 1).reshape((length, n_chains * lanes) + a.shape[3:])  # noqa: E731
    widen = lambda a: jnp.repeat(a.T, lanes, axis=1)  # noqa: E731  (chains, L) -> (L, chains * lanes)
    merged = chain((jax.tree_util.tree_map(merge, xs), widen(steps), widen(transient), jnp.sum(counts, axis=0)))
    split = lambda a: jnp.swapaxes(a.reshape((length, n_chains, lanes) + a.shape[2:]), 0, 1)  # noqa: E731
    return jax.tree_util.tree_map(split, merged)


def _as_dict(res: PointResult) -> dict[str, np.ndarray]:
    """Host arrays by name, the moments' fields (maximum, ..., finite) among them."""
    out = {name: np.asarray(getattr(res, name)) for name in ("poincare", "poincare_rate", "log_stretch", "period")}
    out.update({name: np.asarray(getattr(res.moments, name)) for name in Moments.__dataclass_fields__})
    return out


def run_independent(model: Model, param, grid: Grid, n_record, samples, K, seed, batch_size, lyapunov, live=False):
    """Every point (x K members) from the initial state; arrays (1, n_values, n_speeds, K, ...).

    `live`: report finished batches to the progress bar showing now (`jaxgear.progress.tick`)."""
    n_v, n_r = grid.shape
    iv, ir = np.meshgrid(np.arange(n_v), np.arange(n_r), indexing="ij")
    iv, ir = np.repeat(iv.ravel(), K), np.repeat(ir.ravel(), K)
    member = np.tile(np.arange(K), n_v * n_r)
    steps, transient = grid.steps[iv, ir], grid.transient_fresh[iv, ir]
    lanes = lane_coefficients(model, param) is not None
    costs = layout.LANE_COST if lanes else layout.VMAP_COST
    n_dev, plans = layout.plan(steps, transient, n_record, batch_size, devices.count_for(iv.size), costs, ragged=lanes)
    parts = []
    for b in plans:
        keys = None
        if K > 1:
            # one key per point (not per slot), so the random starts do not depend on the layout
            point_id = jnp.asarray(b.filled.ravel())
            keys = jax.random.key_data(jax.vmap(lambda i: jax.random.fold_in(jax.random.key(seed), i))(point_id))
            keys = keys.reshape(b.filled.shape + keys.shape[1:])  # raw key data: a host value, the same on every process
        points = jnp.asarray((b.members >= 0).sum(axis=1))
        parts.append((grid.leaves(iv[b.filled], ir[b.filled]), jnp.asarray(b.steps), jnp.asarray(b.transient), keys,
                      points))
    statics = (param, n_record, samples, lyapunov, bool(live))
    outs = devices.map_blocks(lambda m, ps: _independent(m, *statics, ps), model, tuple(parts), n_dev=n_dev)
    res = {}
    for b, out in zip(plans, outs):
        valid = b.members >= 0
        p = b.members[valid]
        for name, a in _as_dict(out).items():
            if name not in res:
                res[name] = np.zeros((1, n_v, n_r, K) + a.shape[2:], dtype=a.dtype)
            res[name][0, iv[p], ir[p], member[p]] = a[valid]
    return res


def run_chains(model: Model, param, grid: Grid, n_record, samples, directions, along_speed, chunks, overlap,
               lyapunov, live=False):
    """Continuation along the sweep axis in each direction; arrays (directions, n_values, n_speeds, ...).

    `live`: report each finished position to the progress bar showing now (`jaxgear.progress.tick`)."""
    n_v, n_r = grid.shape
    n_axis, n_lanes = (n_r, n_v) if along_speed else (n_v, n_r)
    chunks = int(max(1, min(chunks or 1, n_axis)))
    overlap = int(max(0, overlap))
    length = math.ceil(n_axis / chunks)
    rows, keeps, dirs = [], [], []
    for d, direction in enumerate(directions):
        order = np.arange(n_axis) if direction == "forward" else np.arange(n_axis)[::-1]
        for c in range(chunks):
            core = order[c * length : (c + 1) * length]
            if core.size == 0:
                continue
            lead = order[max(0, c * length - overlap) : c * length]
            rows.append(np.concatenate([lead, core]))
            keeps.append(np.concatenate([np.zeros(lead.size, bool), np.ones(core.size, bool)]))
            dirs.append(d)
    L = max(r.size for r in rows)
    n_dev = devices.count_for(len(rows))
    deal = devices.balance(len(rows), n_dev=n_dev)  # chains of equal length: equal counts balance the work
    rows = [rows[i] if i >= 0 else rows[0] for i in deal]
    keeps = [keeps[i] if i >= 0 else np.zeros_like(keeps[0]) for i in deal]
    dirs = [dirs[i] if i >= 0 else dirs[0] for i in deal]
    axis_idx = np.stack([np.concatenate([r, np.full(L - r.size, r[-1])]) for r in rows])  # (chains, L)
    keep = np.stack([np.concatenate([k, np.zeros(L - k.size, bool)]) for k in keeps])
    lane = np.arange(n_lanes)
    if along_speed:
        iv = np.broadcast_to(lane[None, None, :], axis_idx.shape + (n_lanes,))
        ir = np.broadcast_to(axis_idx[..., None], iv.shape)
    else:
        ir = np.broadcast_to(lane[None, None, :], axis_idx.shape + (n_lanes,))
        iv = np.broadcast_to(axis_idx[..., None], ir.shape)
    xs = grid.leaves(iv, ir)
    # the lanes of one position share their loop bounds (the longest of them); fresh at a chain's start
    steps = grid.steps[iv, ir].max(axis=-1)
    transient = grid.transient_continued[iv, ir].max(axis=-1)
    transient[:, 0] = grid.transient_fresh[iv[:, 0], ir[:, 0]].max(axis=-1)
    statics = (param, n_record, samples, lyapunov, bool(live))
    out = _as_dict(devices.map_blocks(lambda m, u: _continuation(m, *statics, *u), model,
                                      (xs, jnp.asarray(steps), jnp.asarray(transient), jnp.asarray(keep, dtype=jnp.int32)),
                                      n_dev=n_dev))
    res = {}
    sel = np.nonzero(keep)
    d_idx = np.asarray(dirs)[sel[0]]
    for name, a in out.items():
        dst = np.zeros((len(directions), n_v, n_r) + a.shape[3:], dtype=a.dtype)
        dst[d_idx[:, None], iv[sel], ir[sel]] = a[sel]
        res[name] = dst
    return res
