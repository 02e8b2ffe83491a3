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
from jaxgear.params import ParameterError
from jaxgear.placement import devices, layout
from jaxgear.analysis import classify
from jaxgear.studies.sweep.dataset import point_regimes
from jaxgear.studies.sweep.grid import Grid, point_values

__all__ = ["PointResult", "point", "lane_points", "lane_coefficients", "run_independent", "run_chains"]


class PointResult(eqx.Module):
    """What a sweep keeps of one point."""

    poincare: Float[Array, "P k"]
    poincare_rate: Float[Array, "P k"]
    moments: Moments  # of the observables over every step of the record (and whether all were finite)
    log_stretch: Float[Array, " P"]  # per-period log growth of the tangent ((0,) without Lyapunov)
    period: Float[Array, ""]  # stroboscopic period (units of t)
    transient: Array  # periods of transient run (fewer than asked where the section settled)


# A transient settles once one whole orbit of its section repeats within this, relative to 1 + the section's
# size (the observables' own, dimensionless scale). A mode that decays by a factor m per orbit is left at up to
# SETTLE_TOLERANCE / (1 - m): on the gear pair PPV and RMS move by < 4e-7 and 1e-10 (docs/sweeps.md)
SETTLE_TOLERANCE = 1e-8


def _transient(field, args, y0, t0, T, steps, n_transient, settle: int, lanes=False, observe=None, factor=1.0):
    """The transient: `n_transient` whole periods, or with `settle` > 0 until the section repeats
    (`integrate.settle`, orbits of up to `settle` periods looked for: the model's `settle_history`, taken on the
    host). Returns (state, periods run)."""
    if not settle:
        return integrate.advance(field, args, y0, t0, T / steps, n_transient * steps), n_transient
    return integrate.settle(field, args, y0, t0, T, steps, n_transient, observe=observe, history=int(settle),
                            tol=SETTLE_TOLERANCE, lanes=lanes, rate_factor=factor)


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
          lyapunov=False, settle: int = 0):
    """One operating point: set its leaves, assemble, (re)start, transient, record. Pure; vmapped and scanned.

    `steps` should not be batched under `vmap` (a loop whose trip count differs between lanes
    runs in lockstep with a select on every carry); `n_transient` may be, as a sweep's batch
    batches it so that every point takes its own transient.
    """
    m, args, y0, t0, rate = _start(model, param, x, y_start, phase_start, fresh, key)
    T = m.period(args)
    y, ran = _transient(m.vector_field, args, y0, t0, T, steps, n_transient, settle, observe=m.observe,
                        factor=m.rate_factor(args))
    tangent = dict(tangent=m.tangent_start(args), project=lambda v: m.tangent_project(v, args),
                   norm=lambda v: m.tangent_norm(v, args)) if lyapunov else {}
    rec = integrate.record(m.vector_field, args, y, t0 + ran * T, T, steps, n_record, observe=m.observe,
                           samples=samples, bound=m.bound, rate_factor=m.rate_factor(args), **tangent)
    logs = rec.log_stretch if lyapunov else jnp.zeros(0)
    out = PointResult(rec.poincare, rec.poincare_rate, rec.moments, logs, T, jnp.asarray(ran))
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
                n_transient, key=None, lyapunov=False, settle: int = 0):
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
    y, ran = _transient(integrate.lanes.field, batch, y0.T, t0, T, steps, n_transient, settle, lanes=True,
                        observe=integrate.lanes.observe, factor=factor)
    tangent = {}
    if lyapunov:
        per_lane = lambda fn: lambda v: jax.vmap(fn, in_axes=(1, 0), out_axes=1)(v, args)  # noqa: E731
        tangent = dict(tangent=v0.T, project=per_lane(model.tangent_project), norm=per_lane(model.tangent_norm))
    rec = integrate.record(integrate.lanes.field, batch, y, t0 + ran * T, T, steps, n_record,
                           observe=integrate.lanes.observe, samples=samples, bound=model.bound, lanes=True,
                           rate_factor=factor, **tangent)
    first = lambda a: jnp.moveaxis(a, -1, 0)  # noqa: E731  lanes back to the leading axis
    logs = first(rec.log_stretch) if lyapunov else jnp.zeros((T.shape[0], 0))
    out = PointResult(first(rec.poincare), first(rec.poincare_rate), jax.tree_util.tree_map(first, rec.moments), logs, T,
                      jnp.broadcast_to(ran, T.shape))
    return out, rec.final_state.T, rec.final_time * rate, rec.finite


def _state_like(model: Model):
    """Zeros of the state's shape (a continuation's 'previous state' before its first point)."""
    shape = jax.eval_shape(lambda: model.initial_state(model.prepare(model.arrays()))).shape
    return jnp.zeros(shape)


def _report(live, count, out):
    """With a live progress bar, tell it `count` more points are done once `out` is computed (nothing otherwise)."""
    if live:
        jax.debug.callback(reporting.tick, count, jnp.sum(out.period))


@eqx.filter_jit
def _independent(model, param, n_record, samples, lyapunov, settle, live, parts):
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
                              jnp.ones(width, bool), n, tr, keys, lyapunov, settle)[0]
        else:
            def one(x1, tr1, k1):
                k1 = None if k1 is None else jax.random.wrap_key_data(k1)
                return point(model, param, n_record, samples, x1, zero, 0.0, True, n[0], tr1, k1, lyapunov, settle)[0]

            out = jax.vmap(one)(x, tr, key)
        _report(live, count, out)
        return out

    return tuple(jax.lax.map(batch, part) for part in parts)


@eqx.filter_jit
def _continuation(model, param, n_record, samples, lyapunov, settle, live, merge, xs, steps, transient, kept, start):
    """One device's chains of continuation: xs leaves (chains, L, lanes); steps, transient (chains, L);
    kept (chains, L) the points of each position that are the sweep's (for the progress bar); start:
    (y (chains, lanes, n), forcing phase (chains, lanes), fresh (chains, lanes), run (chains,)): where each
    chain starts (from the initial state where fresh) and which chains run at all.

    A chain is a lax.scan along the sweep axis, with the lanes of one position (the other axis:
    same speed, hence the same steps and transient) stepped together. With `merge`, in the lane
    engine, the device's chains run side by side as lanes of one scan when they make at least
    `MERGED_CHAIN_LANES` lanes, each lane with its own bounds (a ragged batch); otherwise they run one
    after another, and a chain that is not to run costs nothing (a recompute pass of a few chains).
    Returns the points' results and, per position, the state and forcing phase each lane ends in.
    """
    coefficients = lane_coefficients(model, param)

    def chain(item):
        xc, nc, tc, kc, (y0, ph0, fresh0, _) = item

        def step(carry, pos):
            y_prev, phase_prev, restart = carry
            x, n, tr, count = pos
            if coefficients is not None:  # at every width: L = 1 too is faster than the point's field
                out, y_end, phase_end, ok = lane_points(model, param, n_record, samples, coefficients, x, y_prev,
                                                        phase_prev, restart, n, tr, lyapunov=lyapunov, settle=settle)
            else:
                def one(x1, y1, ph1, fr1):
                    return point(model, param, n_record, samples, x1, y1, ph1, fr1, n, tr, lyapunov=lyapunov,
                                 settle=settle)

                out, y_end, phase_end, ok = jax.vmap(one)(x, y_prev, phase_prev, restart)
            _report(live, count, out)
            return (y_end, phase_end, ~ok), (out, y_end, phase_end)  # a point that diverged: its successor restarts

        return jax.lax.scan(step, (y0, ph0, fresh0), (xc, nc, tc, kc))[1]

    n_chains, length, lanes = jax.tree_util.tree_leaves(xs)[0].shape[:3]
    counts = kept * lanes
    items = (xs, steps, transient, counts, start)
    if not merge or coefficients is None or n_chains == 1 or n_chains * lanes < layout.MERGED_CHAIN_LANES:
        def maybe(item):
            shapes = jax.eval_shape(chain, item)
            return jax.lax.cond(item[-1][-1], chain, lambda _: jax.tree_util.tree_map(
                lambda a: jnp.zeros(a.shape, a.dtype), shapes), item)

        return jax.lax.map(maybe, items)
    # the lane engine steps every chain of the device side by side, as lanes of one chain: each lane keeps
    # its own position's bounds (ragged), so a chain's numbers are those it has when it runs alone
    side = lambda a: jnp.swapaxes(a, 0, 1).reshape((length, n_chains * lanes) + a.shape[3:])  # noqa: E731
    widen = lambda a: jnp.repeat(a.T, lanes, axis=1)  # noqa: E731  (chains, L) -> (L, chains * lanes)
    flat = lambda a: a.reshape((n_chains * lanes,) + a.shape[2:])  # noqa: E731
    y0, ph0, fresh0, run = start
    merged = chain((jax.tree_util.tree_map(side, xs), widen(steps), widen(transient), jnp.sum(counts, axis=0),
                    (flat(y0), flat(ph0), flat(fresh0), run)))
    split = lambda a: jnp.swapaxes(a.reshape((length, n_chains, lanes) + a.shape[2:]), 0, 1)  # noqa: E731
    return jax.tree_util.tree_map(split, merged)


def _as_dict(res: PointResult) -> dict[str, np.ndarray]:
    """Host arrays by name, the moments' fields (maximum, ..., finite) among them."""
    out = {name: np.asarray(getattr(res, name))
           for name in ("poincare", "poincare_rate", "log_stretch", "period", "transient")}
    out.update({name: np.asarray(getattr(res.moments, name)) for name in Moments.__dataclass_fields__})
    return out


def run_independent(model: Model, param, grid: Grid, n_record, samples, K, seed, batch_size, lyapunov, live=False,
                    settle: int = 0):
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
    statics = (param, n_record, samples, lyapunov, int(settle), bool(live))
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
               lyapunov, live=False, attractor_tolerance: float = 0.1, parallel: bool | None = None,
               verify: bool = True, settle: int = 0):
    """Continuation along the sweep axis in each direction; (arrays (directions, n_values, n_speeds, ...), facts).

    The axis is cut into pieces of about equal work (`chunks` of them per direction, or as many as
    `layout.chain_plan` finds quickest with the engine's cost table; `parallel` False: one chain per
    direction), each a chain of its own, all run side by side. A piece's chain starts `overlap` points
    early from the initial state; at each seam those points are compared with the same points of the
    chain before it (`_seam_agrees`: the regime and the Poincare set's quantiles, as the ensemble tells
    attractors apart). Where they differ (a hysteresis band, coexisting attractors), the chain is run
    again from its predecessor's end state, once that predecessor is itself final, until every seam
    agrees: every point is then on the attractor that one sequential chain follows, as far as that test
    tells attractors apart (two of the same regime whose quantiles agree within `attractor_tolerance`
    pass as one). `facts`: pieces per direction, seams recomputed, passes.

    `live`: report each finished position of the first pass to the progress bar showing now. `verify` False
    keeps the first pass as it is (each piece from its own start: for tests of the engine, not a sweep's result)."""
    n_v, n_r = grid.shape
    n_axis, n_lanes = (n_r, n_v) if along_speed else (n_v, n_r)
    lane = np.arange(n_lanes)

    def indices(axis_idx):
        """(iv, ir) of shape axis_idx.shape + (lanes,)."""
        a = np.asarray(axis_idx)
        other = np.broadcast_to(lane, a.shape + (n_lanes,))
        along = np.broadcast_to(a[..., None], other.shape)
        return (other, along) if along_speed else (along, other)

    iv_axis, ir_axis = indices(np.arange(n_axis))
    steps_axis = grid.steps[iv_axis, ir_axis].max(axis=-1)
    continued = grid.transient_continued[iv_axis, ir_axis].max(axis=-1)
    fresh = grid.transient_fresh[iv_axis, ir_axis].max(axis=-1)
    lane_engine = lane_coefficients(model, param) is not None
    n_dirs = len(directions)
    if verify and chunks is not None and chunks > 1 and overlap < 1:
        raise ParameterError("overlap = 0 leaves the seams of a chunked continuation unchecked: give overlap >= 1")
    plan = layout.chain_plan((steps_axis * (continued + n_record)).astype(float),
                             (steps_axis * (fresh + n_record)).astype(float), tuple(directions), n_lanes, int(overlap),
                             devices.count_for(n_dirs * n_axis), lane_engine,
                             pieces=None if chunks is None else int(max(1, min(chunks, n_axis))), parallel=parallel)
    rows = [np.concatenate([c.lead, c.core]) for c in plan]
    L = max(r.size for r in rows)
    zero = np.zeros(_state_like(model).shape)
    statics = (param, n_record, samples, lyapunov, int(settle))

    def run(which, starts, merge, report):
        """Run the chains `which` (indices into plan, -1: a chain that does not run), dealt in that order over
        the devices; starts: None (fresh, with its lead) or, per chain, its predecessor's end (y, phase, ok)
        at the point before its core (then its core alone). Returns per chain (host arrays by name, end states, end phases)."""
        n = len(which)
        axis_idx = np.zeros((n, L), int)
        keep = np.zeros((n, L), bool)
        pad = np.ones((n, L), bool)
        y0 = np.zeros((n, n_lanes) + zero.shape)
        ph0 = np.zeros((n, n_lanes))
        fresh0 = np.ones((n, n_lanes), bool)
        for i, j in enumerate(which):
            if j < 0:
                continue
            c = plan[j]
            if starts is None or starts[i] is None:
                r, k = rows[j], np.concatenate([np.zeros(c.lead.size, bool), np.ones(c.core.size, bool)])
            else:
                r, k = c.core, np.ones(c.core.size, bool)
                y0[i], ph0[i], ok = starts[i]
                fresh0[i] = ~ok
            axis_idx[i, : r.size], axis_idx[i, r.size :] = r, r[-1]
            keep[i, : r.size], pad[i, : r.size] = k, False
        iv, ir = indices(axis_idx)
        steps = grid.steps[iv, ir].max(axis=-1)
        transient = grid.transient_continued[iv, ir].max(axis=-1)
        first = np.array([starts is None or starts[i] is None for i in range(n)])  # from the initial state
        transient[first, 0] = grid.transient_fresh[iv[first, 0], ir[first, 0]].max(axis=-1)
        steps[pad], transient[pad] = 1, 0  # padding after a short chain's end: a cheap point, discarded
        start = (jnp.asarray(y0), jnp.asarray(ph0), jnp.asarray(fresh0), jnp.asarray(np.asarray(which) >= 0))
        n_dev = devices.count_for(n)
        out, y_end, ph_end = devices.map_blocks(
            lambda m, u: _continuation(m, *statics, bool(report and live), merge, *u), model,
            (grid.leaves(iv, ir), jnp.asarray(steps), jnp.asarray(transient), jnp.asarray(keep, dtype=jnp.int32), start),
            n_dev=n_dev)
        return _as_dict(out), np.asarray(y_end), np.asarray(ph_end), axis_idx, keep

    # the first pass: every chain from the initial state, dealt by its work so that the devices finish together
    work = np.array([float((steps_axis[r] * (continued[r] + n_record)).sum()) for r in rows])
    deal = devices.balance(len(plan), work, n_dev=devices.count_for(len(plan)))
    out, y_end, ph_end, axis_idx, keep = run(deal, None, True, True)
    slot = {int(j): i for i, j in enumerate(deal) if j >= 0}  # chain -> its first slot

    def take(arrays, i):
        return {name: a[i] for name, a in arrays.items()}

    per_chain = [dict(out=take(out, slot[j]), y=y_end[slot[j]], phase=ph_end[slot[j]], axis=axis_idx[slot[j]],
                      keep=keep[slot[j]]) for j in range(len(plan))]
    final = [c.predecessor < 0 for c in plan]
    recomputed, passes = 0, 1
    movable = [j for j, c in enumerate(plan) if c.predecessor >= 0]
    while verify and not all(final):
        # seams first: a chain whose predecessor is final and agrees with it over the overlap is final too
        changed = True
        while changed:
            changed = False
            for j, c in enumerate(plan):
                if not final[j] and final[c.predecessor] and c.lead.size and \
                        _seam_agrees(model, per_chain[c.predecessor], per_chain[j], c.lead, n_record, lyapunov,
                                     attractor_tolerance):
                    final[j] = changed = True
        again = [j for j, c in enumerate(plan) if not final[j] and final[c.predecessor]]
        if not again:
            continue
        again = [int(j) for j in devices.agree(np.array(again))]
        # the chains to run again, from their final predecessors' end states, in one program of fixed shape
        # (every chain that has a predecessor has a slot, those not run cost nothing), dealt by their work
        n_dev = devices.count_for(len(movable))
        width = -(-len(movable) // n_dev)
        lists = [[] for _ in range(n_dev)]
        load = np.zeros(n_dev)
        for j in sorted(again, key=lambda j: -work[j]):
            d = int(np.argmin(np.where([len(b) < width for b in lists], load, np.inf)))
            lists[d].append(j)
            load[d] += work[j]
        order = [j for b in lists for j in b + [-1] * (width - len(b))]
        starts = []
        for j in order:
            if j < 0:
                starts.append(None)
                continue
            p = per_chain[plan[j].predecessor]
            last = int(np.nonzero(p["keep"])[0][-1])  # the predecessor's last point: the one before this core
            starts.append((p["y"][last], p["phase"][last], np.asarray(p["out"]["finite"][last], bool)))
        out, y_end, ph_end, axis_idx, keep = run(order, starts, False, False)
        for i, j in enumerate(order):
            if j >= 0:
                per_chain[j] = dict(out=take(out, i), y=y_end[i], phase=ph_end[i], axis=axis_idx[i], keep=keep[i])
                final[j] = True
        recomputed += len(again)
        passes += 1
    res = {}
    for j, c in enumerate(plan):
        pc = per_chain[j]
        sel = np.nonzero(pc["keep"])[0]
        iv, ir = indices(pc["axis"][sel])
        for name, a in pc["out"].items():
            if name not in res:
                res[name] = np.zeros((n_dirs, n_v, n_r) + a.shape[2:], dtype=a.dtype)
            res[name][c.direction, iv, ir] = a[sel]
    facts = dict(chain_pieces=len(plan) // n_dirs, seams_recomputed=recomputed, chain_passes=passes)
    return res, facts


def _seam_agrees(model, before: dict, after: dict, lead: np.ndarray, n_record, lyapunov, tolerance) -> bool:
    """Whether chain `after`'s lead points (axis indices `lead`) are on the attractor chain `before` has at them,
    in every lane: the same regime (`dataset.point_regimes`) and one attractor by the ensemble's quantile test
    (`classify.count_attractors` with `tolerance`); two diverged points agree."""
    pos_a = [int(np.nonzero((after["axis"] == a) & ~after["keep"])[0][0]) for a in lead]
    pos_b = [int(np.nonzero((before["axis"] == a) & before["keep"])[0][0]) for a in lead]
    pick = lambda d, pos: {k: v[pos] for k, v in d["out"].items()}  # noqa: E731  (points, lanes, ...)
    ra, rb = pick(after, pos_a), pick(before, pos_b)
    regime_a = point_regimes(model, ra, n_record, lyapunov)[0]
    regime_b = point_regimes(model, rb, n_record, lyapunov)[0]
    if np.any(regime_a != regime_b):
        return False
    ok_a, ok_b = np.asarray(ra["finite"], bool), np.asarray(rb["finite"], bool)
    for idx in np.ndindex(ok_a.shape):
        if not (ok_a[idx] or ok_b[idx]):
            continue
        runs = np.stack([ra["poincare"][idx], rb["poincare"][idx]])
        if classify.count_attractors(runs, np.array([ok_a[idx], ok_b[idx]]), tolerance)[0] != 1:
            return False
    return True
