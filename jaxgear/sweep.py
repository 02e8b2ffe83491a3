"""Bifurcation sweeps: thousands of operating points in one compiled computation.

`bifurcation(...)` integrates every point of a (parameter x speed) grid with the
fixed-step engine of `jaxgear.integrate` (the same computation as `simulate`),
discards transients and keeps, per point, the Poincare samples of the
dimensionless mesh displacements (X, Xdot once per mesh period) and PPV/RMS over
every step of the record. Memory grows with the samples kept, never with the
steps taken.

Sweep modes:

* `independent`: every point from the static equilibrium, all in parallel
  (batches of points sharing their step counts, vmapped, in a `lax.map`, sharded over devices).
* `forward` / `backward` / `both`: numerical continuation along the sweep axis
  (speed, or the parameter when one speed is given): each point starts from the
  final state of its neighbour, with the mesh phase kept continuous
  (t0' = t_end w_old / w_new), so jumps and hysteresis appear. A chain is a
  `lax.scan`; chains (directions, the other axis, chunks of the sweep axis) are
  vmapped. `chunks` splits the axis into pieces that run side by side, each
  starting `overlap` points early from the static equilibrium; the overlap is
  discarded. A point that diverges restarts its successor from equilibrium.
* `ensemble`: `members` runs per point from randomly perturbed equilibria
  (mesh displacements within +-2 half-backlashes, rates within +-1), clustered
  into distinct attractors by their Poincare sets (`classify.count_attractors`).

Transients default to MODEL.md Sec. 5: max(0.1 s, 300 T) from equilibrium and
max(20 ms, 200 T) per continuation step.
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from jaxgear import classify, devices, integrate
from jaxgear.models import ModelSpec, get_model, twospeed
from jaxgear.params import ParameterError

SWEEPS = ("independent", "forward", "backward", "both", "ensemble")
STATUS_LABELS = ("ok", "diverged")


class PointResult(eqx.Module):
    poincare: jax.Array  # (P, k)
    poincare_rate: jax.Array  # (P, k)
    maximum: jax.Array  # (k,)
    minimum: jax.Array
    mean: jax.Array
    mean_square: jax.Array
    finite: jax.Array
    log_stretch: jax.Array  # (P,) per-period log growth of the tangent ((0,) without Lyapunov)
    period: jax.Array  # stroboscopic period (s, or tau for dimensionless models)


def _point(spec: ModelSpec, gear, param, n_record, samples, params, x, y_start, phase_start, fresh, steps,
           n_transient, key=None, lyapunov=False):
    """One operating point: assemble, (re)start, transient, record. Pure; vmapped and scanned.

    `steps` and `n_transient` must not be batched under `vmap`: a loop whose trip count differs
    between lanes runs in lockstep with a select on every carry, 3-5x slower on XLA's CPU backend.
    """
    p = params if param is None else eqx.tree_at(lambda q: getattr(q, param), params, x["value"])
    args = spec.assemble(p, gear, x["rpm"])
    y_eq = spec.initial_state(args)
    if key is not None:
        y_eq = spec.perturb(args, y_eq, key)
    rate = spec.forcing_rate(args)
    y0 = jnp.where(fresh, y_eq, y_start)
    t0 = jnp.where(fresh, 0.0, phase_start / rate)
    T = spec.period(args)
    h = T / steps
    y = integrate.advance(spec.vector_field, args, y0, t0, h, n_transient * steps)
    tangent = dict(tangent=spec.tangent_start(args), project=lambda v: spec.tangent_project(v, args),
                   norm=lambda v: spec.tangent_norm(v, args)) if lyapunov else {}
    rec = integrate.record(spec.vector_field, spec.observe, args, y, t0 + n_transient * T, T, steps,
                           n_record, samples, bound=spec.bound, **tangent)
    logs = rec.log_stretch if lyapunov else jnp.zeros(0)
    out = PointResult(rec.poincare, rec.poincare_rate, rec.maximum, rec.minimum, rec.mean, rec.mean_square,
                      rec.finite, logs, T)
    return out, rec.final_state, rec.final_time * rate, rec.finite


@eqx.filter_jit
def _independent(spec_name, gear, param, n_record, samples, lyapunov, params, parts):
    """One device's share. parts: one (xs, steps, transient, keys) per batch width, xs leaves
    (batches, B); steps, transient (batches,): lax.map over the batches, vmap within one batch
    (whose members share their loop bounds)."""
    spec = get_model(spec_name)

    def batch(prm, item):
        x, n, tr, key = item

        def one(x1, k1):
            zero = jnp.zeros_like(spec.initial_state(spec.assemble(prm, gear, x1["rpm"])))
            k1 = None if k1 is None else jax.random.wrap_key_data(k1)
            return _point(spec, gear, param, n_record, samples, prm, x1, zero, 0.0, True, n, tr, k1, lyapunov)[0]

        return jax.vmap(one)(x, key)

    def block(prm, items):
        return jax.lax.map(lambda item: batch(prm, item), items)

    return tuple(block(params, part) for part in parts)


@eqx.filter_jit
def _continuation(spec_name, gear, param, n_record, samples, lyapunov, params, xs, steps, transient):
    """One device's chains of continuation: xs leaves (chains, L, lanes); steps, transient (chains, L).

    The chains run one after another (each chain has its own loop bounds); a chain is a
    lax.scan along the sweep axis, with the lanes of one position (the other axis: same speed,
    hence the same steps and transient) vmapped.
    """
    spec = get_model(spec_name)

    def chain(prm, item):
        xc, nc, tc = item
        first = jax.tree_util.tree_map(lambda a: a[0], xc)
        y_like = jax.vmap(lambda x1: spec.initial_state(spec.assemble(prm, gear, x1["rpm"])))(first)

        def step(carry, pos):
            y_prev, phase_prev, ok_prev, is_first = carry
            x, n, tr = pos
            fresh = is_first | ~ok_prev

            def one(x1, y1, ph1, fr1):
                return _point(spec, gear, param, n_record, samples, prm, x1, y1, ph1, fr1, n, tr,
                              lyapunov=lyapunov)

            out, y_end, phase_end, ok = jax.vmap(one)(x, y_prev, phase_prev, fresh)
            return (y_end, phase_end, ok, jnp.array(False)), out

        lanes = y_like.shape[0]
        init = (jnp.zeros_like(y_like), jnp.zeros(lanes), jnp.ones(lanes, bool), jnp.array(True))
        return jax.lax.scan(step, init, (xc, nc, tc))[1]

    def block(prm, items):
        return jax.lax.map(lambda item: chain(prm, item), items)

    return block(params, (xs, steps, transient))


@dataclasses.dataclass
class _Grid:
    rpm: np.ndarray  # (n_r,)
    values: np.ndarray | None  # (n_v,) or None
    steps: np.ndarray  # (n_v, n_r)
    transient_fresh: np.ndarray
    transient_continued: np.ndarray

    @property
    def shape(self):
        return self.steps.shape

    def leaves(self, iv, ir):
        """Per-point inputs of the engine for index arrays iv, ir (any equal shapes)."""
        value = self.values[iv] if self.values is not None else np.zeros(np.shape(iv))
        return dict(
            rpm=jnp.asarray(self.rpm[ir], dtype=jnp.float64),
            value=jnp.asarray(value, dtype=jnp.float64),
            steps=jnp.asarray(self.steps[iv, ir]),
            transient_fresh=jnp.asarray(self.transient_fresh[iv, ir]),
            transient_continued=jnp.asarray(self.transient_continued[iv, ir]),
        )


def bifurcation(
    params=None,
    *,
    model: str = "twospeed",
    gear: int = 2,
    rpm=None,
    param: str | None = None,
    values=None,
    sweep: str = "independent",
    transient: int | None = None,
    periods: int | None = None,
    steps: int | None = None,
    chunks: int | None = None,
    overlap: int = 8,
    members: int = 8,
    seed: int = 0,
    batch_size: int = 128,
    attractor_tolerance: float = 0.1,
    lyapunov: bool = False,
) -> xr.Dataset:
    """Bifurcation data over speeds `rpm` (twospeed) and/or values of parameter `param`.

    Returns an xarray Dataset with dims `rpm` (twospeed), `param` (if given), `direction`
    (for `both`), `member` (ensemble) and `sample` (Poincare index), holding the Poincare
    samples of each observable (`Xm2`, `Xm0`, or `X` for the gear pair) and their rates,
    `ppv_*`, `rms_*`, `mean_*`, `regime`, `period`, `status` and, for `ensemble`,
    `n_attractors`. Failed points are NaN with status 'diverged'; the rest are untouched.

    With `lyapunov`, the maximal Lyapunov exponent is propagated alongside (`jax.linearize` of
    each step, renormalised every period, rigid mode projected out, scaled norm of MODEL.md
    Sec. 5) over the record: `mle` (1/s; 1/tau for dimensionless models), `mle_per_period`, and
    `regime` becomes 'chaotic' where the exponent says so.
    """
    spec = get_model(model)
    params = spec.params_cls() if params is None else params
    if not isinstance(params, spec.params_cls):
        raise ParameterError(f"model {model!r} takes {spec.params_cls.__name__}, got {type(params).__name__}")
    if sweep not in SWEEPS:
        raise ParameterError(f"sweep = {sweep!r} is not a sweep mode: choose one of {', '.join(SWEEPS)}")
    if spec.has_speed:
        gear = twospeed.check_gear(gear)
        if rpm is None:
            raise ParameterError("rpm is required for the twospeed model (input speeds, rev/min)")
        rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
        twospeed.check_speed(rpm)
    else:
        if rpm is not None:
            raise ParameterError(f"model {model!r} has no input speed: sweep a parameter with param/values instead")
        rpm = np.array([1.0])
        if param is None:
            raise ParameterError(f"model {model!r} needs a parameter axis (e.g. param='frequency', values=...)")
    if (param is None) != (values is None):
        raise ParameterError("param and values go together: name the parameter and give its values")
    if param is not None:
        values = np.atleast_1d(np.asarray(values, dtype=float))
        _check_sweepable(spec, param)
        params.replace(**{param: values})  # validates every value, one-line error naming the field
    n_r, n_v = len(rpm), (len(values) if values is not None else 1)
    if steps is not None and steps < 1:
        raise ParameterError(f"steps = {steps} is not allowed: must be >= 1 step per period")
    samples_per_period = 1  # sweeps keep Poincare samples and per-step extrema/moments, no series

    grid = _make_grid(spec, params, gear, rpm, values, param, transient, steps, samples_per_period)
    n_record = spec.record_periods(params, gear) if periods is None else int(periods)
    if n_record < 3:
        raise ParameterError(f"periods = {n_record} is not allowed: must be >= 3 mesh periods")
    params_arr = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), params)
    started = time.perf_counter()

    if sweep in ("independent", "ensemble"):
        K = members if sweep == "ensemble" else 1
        if K < 1:
            raise ParameterError(f"members = {members} is not allowed: must be >= 1")
        res = _run_independent(spec, params_arr, gear, param, grid, n_record, samples_per_period, K, seed,
                               batch_size, lyapunov)
        if sweep == "independent":
            res = {k: a[:, :, :, 0] for k, a in res.items()}
        directions = None
    else:
        directions = ("forward", "backward") if sweep == "both" else (sweep,)
        along_rpm = n_r > 1 or n_v == 1
        res = _run_chains(spec, params_arr, gear, param, grid, n_record, samples_per_period, directions, along_rpm,
                          chunks, overlap, lyapunov)
    elapsed = time.perf_counter() - started
    names = spec.observables(gear)
    return _dataset(spec, params, gear, rpm, param, values, res, names, sweep, directions, n_record,
                    samples_per_period, grid, elapsed, attractor_tolerance, lyapunov)


def _check_sweepable(spec, param):
    fields = {f.name: f for f in dataclasses.fields(spec.params_cls)}
    if param not in fields:
        import difflib

        hint = difflib.get_close_matches(param, list(fields), n=1)
        extra = f" (did you mean '{hint[0]}'?)" if hint else ""
        raise ParameterError(f"unknown parameter '{param}'{extra}; `jaxgear params` lists them all")
    if fields[param].metadata["kind"] in ("static", "harmonics"):
        raise ParameterError(f"{param} is a discrete or array parameter and cannot be a sweep axis")


def _make_grid(spec, params, gear, rpm, values, param, transient, steps, samples):
    n_v = len(values) if values is not None else 1
    shape = (n_v, len(rpm))
    if steps is None:
        s = spec.steps_per_period(params, gear, rpm)
    else:
        s = np.full(len(rpm), int(steps))
    if transient is None:
        tf, tc = spec.transient_periods(params, gear, rpm, False), spec.transient_periods(params, gear, rpm, True)
    else:
        if transient < 0:
            raise ParameterError(f"transient = {transient} is not allowed: must be >= 0 periods")
        tf = tc = np.full(len(rpm), int(transient))
    b = lambda a: np.broadcast_to(np.asarray(a, dtype=np.int64), shape).copy()  # noqa: E731
    return _Grid(rpm=rpm, values=values, steps=b(s), transient_fresh=b(tf), transient_continued=b(tc))


# Cost per point of a vmapped batch relative to one point alone, on XLA's CPU backend (this RHS,
# measured with benchmarks/batch_width.py): below 16 lanes a batch is slower than its points alone.
LANE_COST = {1: 1.0, 16: 0.59, 32: 0.41, 64: 0.36, 128: 0.33, 256: 0.31}
WIDE_LANES = 16  # the narrowest batch worth vmapping; from here on it is "wide" (devices.wide_batches_safe)


def _lane_cost(width: int) -> float:
    return LANE_COST.get(width, LANE_COST[max(LANE_COST)])


def _layout(order, steps, cost, batch_size, n_dev):
    """Batches of equal step counts: (B, wide batches of B lanes, single points), cheapest of the B tried.

    For each width B (powers of two from WIDE_LANES up to `batch_size`) a group of equal step counts fills
    wide batches, a remainder of at least half a batch is padded into one more, and the rest run
    one point at a time; wide batches are then dissolved into single points until they split
    evenly over the devices. The width with the least estimated cost (LANE_COST) wins.
    """
    groups = [order[steps[order] == n] for n in np.unique(steps[order])[::-1]]
    best = (float(cost.sum()), 1, [], [g[s : s + 1] for g in groups for s in range(g.size)])
    B = WIDE_LANES
    while B <= batch_size:
        wide, single = [], []
        for group in groups:
            cut = group.size - group.size % B if group.size % B < B // 2 else group.size
            wide += [group[s : s + B] for s in range(0, cut, B)]
            single += [group[s : s + 1] for s in range(cut, group.size)]
        while len(wide) % n_dev:  # a batch of padding alone on a device costs more than its lanes singly
            smallest = wide.pop(min(range(len(wide)), key=lambda i: wide[i].size))
            single += [smallest[s : s + 1] for s in range(smallest.size)]
        total = _layout_cost(B, wide, single, cost)
        if total < best[0]:
            best = (total, B, wide, single)
        B *= 2
    return best[1:]


def _layout_cost(B, wide, single, cost):
    """Estimated cost of a layout, in units of one point's steps run alone."""
    return sum(B * _lane_cost(B) * cost[w].max() for w in wide) + sum(cost[s[0]] for s in single)


def _run_independent(spec, params, gear, param, grid, n_record, samples, K, seed, batch_size, lyapunov):
    """Group points by steps per period into batches of equal loop bounds; one compiled program.

    Batches are wide (`_layout`) or one point; each width is dealt over the devices by cost.
    """
    n_v, n_r = grid.shape
    iv, ir = np.meshgrid(np.arange(n_v), np.arange(n_r), indexing="ij")
    iv, ir = np.repeat(iv.ravel(), K), np.repeat(ir.ravel(), K)
    member = np.tile(np.arange(K), n_v * n_r)
    steps, transient = grid.steps[iv, ir], grid.transient_fresh[iv, ir]
    order = np.lexsort((-transient, -steps))  # by steps per period, then transient: similar batches
    cost = steps * (transient + n_record)
    n_dev = devices.count_for(order.size)
    if devices.wide_batches_safe(n_dev):
        B, wide, single = _layout(order, steps, cost, int(batch_size), n_dev)
    else:
        # XLA's CPU runtime deadlocks (every thread idle, no error) when two devices of one
        # process run wide vmapped batches at once: either all devices with one point at a
        # time, or one device with wide batches, whichever the cost model says is cheaper.
        B, wide, single = _layout(order, steps, cost, int(batch_size), 1)
        if _layout_cost(B, wide, single, cost) >= cost.sum() / n_dev:
            B, wide, single = 1, [], [order[s : s + 1] for s in range(order.size)]
        else:
            n_dev = 1
    parts, layouts = [], []
    load = np.zeros(n_dev)
    for width, members in ((B, wide), (1, single)):
        if not members:
            continue
        batches = np.stack([np.concatenate([m, np.full(width - m.size, -1)]) for m in members])  # -1: padding
        real = np.where(batches < 0, batches.max(axis=1, keepdims=True), batches)
        b_steps, b_trans = steps[real[:, 0]], transient[real].max(axis=1)  # the longest transient, for all
        b_cost = width * _lane_cost(width) * b_steps * (b_trans + n_record)
        deal, load = devices.balance(len(batches), b_cost, load, n_dev=n_dev)
        pad = deal < 0
        batches = np.where(pad[:, None], -1, batches[np.maximum(deal, 0)])
        # a padding batch computes the cheapest point of the sweep with no transient, discarded
        b_steps = np.where(pad, steps.min(), b_steps[np.maximum(deal, 0)])
        b_trans = np.where(pad, 0, b_trans[np.maximum(deal, 0)])
        fill = batches.max(axis=1, keepdims=True)
        fill = np.where(fill < 0, order[-1], fill)
        safe = np.where(batches < 0, fill, batches)
        keys = None
        if K > 1:
            # one key per point (not per slot), so the random starts do not depend on the layout
            point_id = jnp.asarray(safe.ravel())
            keys = jax.random.key_data(jax.vmap(lambda i: jax.random.fold_in(jax.random.key(seed), i))(point_id))
            keys = keys.reshape(safe.shape + keys.shape[1:])  # raw key data: a host value, the same on every process
        parts.append((grid.leaves(iv[safe], ir[safe]), jnp.asarray(b_steps), jnp.asarray(b_trans), keys))
        layouts.append(batches)
    statics = (spec.name, gear, param, n_record, samples, lyapunov)
    outs = devices.map_blocks(lambda prm, ps: _independent(*statics, prm, ps), params, tuple(parts), n_dev=n_dev)
    res = {}
    for batches, out in zip(layouts, outs):
        valid = batches >= 0
        p = batches[valid]
        for name, a in _as_dict(out).items():
            if name not in res:
                res[name] = np.zeros((1, n_v, n_r, K) + a.shape[2:], dtype=a.dtype)
            res[name][0, iv[p], ir[p], member[p]] = a[valid]
    return res


def _run_chains(spec, params, gear, param, grid, n_record, samples, directions, along_rpm, chunks, overlap,
                lyapunov):
    n_v, n_r = grid.shape
    n_axis, n_lanes = (n_r, n_v) if along_rpm else (n_v, n_r)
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
    if n_lanes >= WIDE_LANES and not devices.wide_batches_safe(n_dev):
        n_dev = 1  # a chain's lanes are a vmapped batch: wide ones on two devices at once deadlock XLA CPU
    deal = devices.balance(len(rows), n_dev=n_dev)  # chains of equal length: equal counts balance the work
    rows = [rows[i] if i >= 0 else rows[0] for i in deal]
    keeps = [keeps[i] if i >= 0 else np.zeros_like(keeps[0]) for i in deal]
    dirs = [dirs[i] if i >= 0 else dirs[0] for i in deal]
    axis_idx = np.stack([np.concatenate([r, np.full(L - r.size, r[-1])]) for r in rows])  # (chains, L)
    keep = np.stack([np.concatenate([k, np.zeros(L - k.size, bool)]) for k in keeps])
    lane = np.arange(n_lanes)
    if along_rpm:
        iv = np.broadcast_to(lane[None, None, :], axis_idx.shape + (n_lanes,))
        ir = np.broadcast_to(axis_idx[..., None], iv.shape)
    else:
        ir = np.broadcast_to(lane[None, None, :], axis_idx.shape + (n_lanes,))
        iv = np.broadcast_to(axis_idx[..., None], ir.shape)
    xs = grid.leaves(iv, ir)
    # lanes share the speed: steps and transients per position (fresh at a chain's start)
    steps = grid.steps[iv[..., 0], ir[..., 0]]
    transient = grid.transient_continued[iv[..., 0], ir[..., 0]].copy()
    transient[:, 0] = grid.transient_fresh[iv[:, 0, 0], ir[:, 0, 0]]
    statics = (spec.name, gear, param, n_record, samples, lyapunov)
    out = _as_dict(devices.map_blocks(lambda prm, u: _continuation(*statics, prm, *u), params,
                                      (xs, jnp.asarray(steps), jnp.asarray(transient)), n_dev=n_dev))
    res = {}
    sel = np.nonzero(keep)
    d_idx = np.asarray(dirs)[sel[0]]
    for name, a in out.items():
        dst = np.zeros((len(directions), n_v, n_r) + a.shape[3:], dtype=a.dtype)
        dst[d_idx[:, None], iv[sel], ir[sel]] = a[sel]
        res[name] = dst
    return res


def _as_dict(res: PointResult) -> dict[str, np.ndarray]:
    return {f.name: np.asarray(getattr(res, f.name)) for f in dataclasses.fields(res)}


def _dataset(spec, params, gear, rpm, param, values, res: dict, names, sweep, directions, n_record, samples,
             grid, elapsed, attractor_tolerance, lyapunov):
    """res: arrays of shape (direction, n_values, n_rpm, [member], ...)."""
    ok = np.asarray(res["finite"], dtype=bool)
    lead_dims, coords = [], {}
    if directions is not None and sweep == "both":
        lead_dims.append("direction")
        coords["direction"] = ("direction", np.array(directions))
    if param is not None:
        lead_dims.append(param)
        coords[param] = (param, values, {"units": spec.params_cls.__dataclass_fields__[param].metadata["unit"]})
    if spec.has_speed:
        lead_dims.append("rpm")
        coords["rpm"] = ("rpm", rpm, {"units": "rev/min", "long_name": "input (pinion) speed"})

    drop = {0: sweep != "both", 1: param is None, 2: not spec.has_speed}

    def shape(a):
        """(direction, n_values, n_rpm, ...) -> the dataset's leading dims (length-1 axes of no meaning dropped)."""
        return a[tuple(0 if drop[ax] else slice(None) for ax in range(3))]

    ensemble = sweep == "ensemble"
    member_dims = ["member"] if ensemble else []
    data = {}
    for j, name in enumerate(names):
        P = np.where(ok[..., None], res["poincare"][..., j], np.nan)
        Pd = np.where(ok[..., None], res["poincare_rate"][..., j], np.nan)
        mx, mn = res["maximum"][..., j], res["minimum"][..., j]
        mean, ms = res["mean"][..., j], res["mean_square"][..., j]
        mask = lambda a: np.where(ok, a, np.nan)  # noqa: E731
        dims = lead_dims + member_dims
        data[name] = (dims + ["sample"], shape(P), {"units": "1", "long_name": f"{name} at the Poincare section"})
        data[name + "_dot"] = (dims + ["sample"], shape(Pd), {"units": "1", "long_name": f"{name}_dot at the Poincare section"})
        data["ppv_" + name] = (dims, shape(mask(mx - mn)), {"units": "1", "long_name": f"peak-to-peak {name}"})
        data["rms_" + name] = (dims, shape(mask(np.sqrt(ms))), {"units": "1", "long_name": f"RMS of {name} (mean included)"})
        data["mean_" + name] = (dims, shape(mask(mean)), {"units": "1", "long_name": f"mean of {name}"})
    # regimes from the Poincare samples of all observables
    Y = np.asarray(res["poincare"])
    flat_Y = Y.reshape((-1,) + Y.shape[-2:])
    flat_ok = ok.reshape(-1)
    labels = [classify.classify(y, bool(g)) for y, g in zip(flat_Y, flat_ok)]
    regime = np.array([classify.regime_label(*lab) for lab in labels], dtype=object).reshape(ok.shape)
    period = np.array([lab[1] for lab in labels]).reshape(ok.shape)
    if lyapunov:
        per_period = np.where(ok, res["log_stretch"].sum(axis=-1) / n_record, np.nan)
        mle = per_period / res["period"]
        chaotic = np.asarray(spec.chaos_threshold(np.nan_to_num(mle), np.nan_to_num(per_period))) & ok
        regime = np.where(chaotic, "chaotic", regime)
        unit = "1/s" if spec.has_speed else "1/tau"
        dims_l = lead_dims + member_dims
        data["mle"] = (dims_l, shape(mle), {"units": unit, "long_name": "maximal Lyapunov exponent over the record"})
        data["mle_per_period"] = (dims_l, shape(per_period), {"units": "1", "long_name": "mle x forcing period"})
    status = np.where(ok, "ok", "diverged").astype(object)
    dims = lead_dims + member_dims
    data["regime"] = (dims, shape(regime).astype(str),
                      {"long_name": "periodic-n | quasi-periodic | irregular | chaotic (with mle) | failed"})
    data["period"] = (dims, shape(period), {"long_name": "period of the Poincare sequence in forcing periods (0: none)"})
    data["status"] = (dims, shape(status).astype(str), {"long_name": "ok | diverged"})
    if ensemble:
        K = ok.shape[-1]
        flat_runs = Y.reshape((-1, K) + Y.shape[-2:])
        flat_okK = ok.reshape(-1, K)
        counts, members = zip(*[classify.count_attractors(r, g, attractor_tolerance) for r, g in zip(flat_runs, flat_okK)])
        counts = np.array(counts).reshape(ok.shape[:-1])
        data["n_attractors"] = (lead_dims, shape(counts), {"long_name": "distinct attractors among the members"})
        data["attractor"] = (dims, shape(np.array(members).reshape(ok.shape)), {"long_name": "attractor label of each member (-1 failed)"})
    attrs = dict(model=spec.name, sweep=sweep, record_periods=n_record, lyapunov=int(lyapunov),
                 elapsed_s=elapsed, n_points=int(ok.size), n_failed=int((~ok).sum()),
                 steps_per_period_min=int(grid.steps.min()), steps_per_period_max=int(grid.steps.max()))
    if spec.has_speed:
        attrs["gear"] = gear
    if param is not None:
        attrs["param"] = param
    for key, value in params.to_dict().items():
        attrs[f"param_{key}"] = str(value) if isinstance(value, (list, bool)) else value
    return xr.Dataset(data, coords=coords, attrs=attrs)


def exponent_derivative(params=None, *, model: str = "twospeed", gear: int = 2, rpm: float | None = None,
                        param: str, transient: int | None = None, periods: int | None = None,
                        steps: int | None = None):
    """The maximal Lyapunov exponent of one point and its derivative d mle / d param.

    Forward-mode differentiation (`jax.jvp`) through the whole computation: the transient, the
    state steps and the linearised tangent steps with their renormalisations. Meaningful where
    the exponent depends smoothly on the parameter (regular windows); in chaotic windows the
    finite-time exponent is a rough function of the parameter and its derivative says little.
    Returns (mle, d mle / d param) in the units of `mle` per unit of the parameter.
    """
    spec = get_model(model)
    params = spec.params_cls() if params is None else params
    _check_sweepable(spec, param)
    if spec.has_speed:
        gear = twospeed.check_gear(gear)
        twospeed.check_speed(rpm)
        rpm_arr = np.array([float(rpm)])
    else:
        rpm_arr = np.array([1.0])
    value = float(getattr(params, param))
    grid = _make_grid(spec, params, gear, rpm_arr, np.array([value]), param, transient, steps, 1)
    n_record = spec.record_periods(params, gear) if periods is None else int(periods)
    x = jax.tree_util.tree_map(lambda a: a[0], grid.leaves(np.array([0]), np.array([0])))
    params_arr = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), params)
    return _exponent_jvp(spec.name, gear, param, n_record, params_arr, x)


@eqx.filter_jit
def _exponent_jvp(spec_name, gear, param, n_record, params, x):
    spec = get_model(spec_name)

    def mle(value):
        xv = dict(x, value=value)
        zero = jnp.zeros_like(spec.initial_state(spec.assemble(params, gear, xv["rpm"])))
        out = _point(spec, gear, param, n_record, 1, params, xv, zero, 0.0, True, x["steps"], x["transient_fresh"],
                     lyapunov=True)[0]
        return jnp.sum(out.log_stretch) / (n_record * out.period)

    return jax.jvp(mle, (x["value"],), (jnp.ones_like(x["value"]),))
