"""Batch layout of independent points: which points share a batch, and which device runs it.

Points of a sweep differ in their loop bounds (steps per period, transient periods). A batch
(lane-major, or a vmapped vector field) runs in lockstep to its longest bounds, each lane
holding once its own are done, so every point takes exactly its own steps and its numbers do
not depend on its batch; what a batch costs is its width times its longest bounds, so its
members should be alike. Wider batches cost less per point on XLA's CPU backend (`LANE_COST`,
`VMAP_COST`, measured with benchmarks/batch_width.py), up to a point. `layout` chooses the
width and the members (equal steps per period together; in the lane engine also ragged batches
of what is left over), `plan` pads the batches and deals them longest-first over the devices
(`devices.balance`), so the devices finish together.
"""
from __future__ import annotations

import equinox as eqx
import numpy as np

from jaxgear.placement import devices

__all__ = ["LANE_COST", "VMAP_COST", "WIDE_LANES", "MERGED_CHAIN_LANES", "lane_cost", "layout", "layout_cost", "makespan",
           "plan", "Batches", "Chain", "axis_pieces", "chains", "chain_makespan", "chain_plan"]

# Cost per point of a batch relative to one point alone, on XLA's CPU backend, for the
# transmission (benchmarks/batch_width.py, one core): in the lane-major layout (`integrate.lanes`,
# models with a lane form) and as a vmapped vector field (the rest), where below 16 lanes a batch
# is slower than its points alone.
LANE_COST = {1: 1.0, 16: 0.29, 32: 0.21, 64: 0.18, 128: 0.17, 256: 0.25}
VMAP_COST = {1: 1.0, 16: 0.59, 32: 0.41, 64: 0.36, 128: 0.33, 256: 0.31}
WIDE_LANES = 16  # the narrowest batch run as one; from here on it is "wide"
# Chains are stepped side by side from this many lanes on: below it the lane engine's batch step costs more than
# the chains' single-lane steps one after another (2 lanes: 3.2-4.9 us per lane-step against 1.7 alone; 8: 0.9-1.2)
MERGED_CHAIN_LANES = 8


def lane_cost(width: int, costs: dict = LANE_COST) -> float:
    """Cost per point in a batch of `width` lanes, relative to one point alone (`costs`: the engine's table;
    between its widths, interpolated in log2 of the width; beyond the widest, the widest's)."""
    if width in costs:
        return costs[width]
    widths = sorted(costs)
    return float(np.interp(np.log2(max(width, 1)), np.log2(widths), [costs[w] for w in widths]))


def _unit(B, members, head, tail, costs):
    """Cost of one batch of width B: its lanes run in lockstep to the longest transient and the longest record."""
    return B * lane_cost(B, costs) * (head[members].max() + tail[members].max())


def _pooled(pool, B, head, tail, costs, tries: int = 64):
    """Ways to run the leftover points `pool` (longest first): (ragged batches, singles) with the first
    k alone and the rest cut into batches of B, a last, partial batch kept only where it costs
    less than its points alone; for every k (at most `tries` of them, evenly spread)."""
    out = []
    for k in np.unique(np.linspace(0, pool.size, min(tries, pool.size + 1)).astype(int)):
        wide = [pool[s : s + B] for s in range(k, pool.size, B)]
        alone = pool[:k]
        if wide and wide[-1].size < B and _unit(B, wide[-1], head, tail, costs) >= (head + tail)[wide[-1]].sum():
            alone = np.concatenate([alone, wide.pop()])
        out.append((wide, [alone[s : s + 1] for s in range(alone.size)]))
    return out


def layout(order, steps, head, tail, batch_size, n_dev, costs: dict = LANE_COST, ragged: bool = False):
    """Batches: (B, wide batches of B lanes, single points), the quickest of those tried.

    `steps`: each point's steps per period; `head`, `tail`: its steps in its transient and in its
    record. For each width B (powers of two from WIDE_LANES up to `batch_size`) a group of equal step counts
    fills wide batches, a remainder of at least half a batch is padded into one more; with
    `ragged` (an engine that runs each lane to its own counts), the points left over are cut
    into ragged batches (longest first, `_pooled`) where that costs less than running them
    alone, and the rest run one point at a time. Also tried: the same with wide batches
    dissolved into single points until they split evenly over the devices. The layout whose
    devices finish first (`makespan`, with the engine's `costs`) wins; ties go to the least total work.
    """
    cost = head + tail
    groups = [order[steps[order] == n] for n in np.unique(steps[order])[::-1]]
    singles = [g[s : s + 1] for g in groups for s in range(g.size)]
    best_key, best = (makespan(1, [], singles, head, tail, costs, n_dev), float(cost.sum())), (1, [], singles)
    B = WIDE_LANES
    while B <= batch_size:
        wide, single = [], []
        for group in groups:
            cut = group.size - group.size % B if group.size % B < B // 2 else group.size
            wide += [group[s : s + B] for s in range(0, cut, B)]
            single += [group[s : s + 1] for s in range(cut, group.size)]
        ways = [(wide, single)]
        if ragged and len(single) > 1:
            pool = np.concatenate(single)
            pool = pool[np.lexsort((-head[pool], -steps[pool]))]  # longest first: neighbours waste least
            ways = [(wide + pooled, alone) for pooled, alone in _pooled(pool, B, head, tail, costs)]
        candidates = []
        for wide, single in ways:
            wide, single = list(wide), list(single)
            candidates.append((list(wide), list(single)))
            while len(wide) % n_dev:
                smallest = wide.pop(min(range(len(wide)), key=lambda i: wide[i].size))
                single += [smallest[s : s + 1] for s in range(smallest.size)]
                candidates.append((list(wide), list(single)))
        for w, sg in candidates:
            key = (makespan(B, w, sg, head, tail, costs, n_dev), layout_cost(B, w, sg, head, tail, costs))
            if key < best_key:
                best_key, best = key, (B, w, sg)
        B *= 2
    return best


def makespan(B, wide, single, head, tail, costs: dict, n_dev: int) -> float:
    """Estimated time until the last device is done: the batches dealt as `plan` deals them (padding left out)."""
    load = np.zeros(n_dev)
    if wide:
        unit = np.array([_unit(B, w, head, tail, costs) for w in wide])
        _, load = devices.balance(len(unit), unit, load, n_dev=n_dev)
    if single:
        _, load = devices.balance(len(single), np.array([head[s[0]] + tail[s[0]] for s in single], dtype=float),
                                  load, n_dev=n_dev)
    return float(load.max())


def layout_cost(B, wide, single, head, tail, costs: dict = LANE_COST):
    """Estimated cost of a layout, in units of one point's steps run alone."""
    return sum(_unit(B, w, head, tail, costs) for w in wide) + sum(head[s[0]] + tail[s[0]] for s in single)


class Batches(eqx.Module):
    """One width's batches, in device order (host arrays)."""

    members: np.ndarray  # (batches, width) point indices, -1 for padding
    filled: np.ndarray  # the same with padding replaced by a real point (of the batch, else the cheapest)
    steps: np.ndarray  # (batches, width) steps per period of each lane (0 in a padding batch)
    transient: np.ndarray  # (batches, width) transient periods of each lane (0 in a padding batch)


def plan(steps, transient, n_record, batch_size, n_dev, costs: dict = LANE_COST, ragged: bool = False):
    """Lay out independent points (loop bounds `steps`, `transient`) into batches dealt over `n_dev` devices.

    Returns (n_dev, [Batches]): one `Batches` per width used (wide, then single points), each
    already in device order (device d takes the d-th contiguous block). Every lane keeps its
    own point's bounds (the engine runs a batch to its longest and holds the lanes that are
    done), so a point's numbers do not depend on the layout; without `ragged` only equal steps
    per period share a batch. A device with fewer batches of a width than another is padded
    with batches that set up the cheapest point and take no step (0 steps per period), discarded.
    Wide batches run on every device at once: the programs hold no batched LAPACK call
    (`integrate.linalg`), which is what deadlocked XLA's CPU pool when two devices of one
    process ran them together.
    """
    order = np.lexsort((-transient, -steps))  # by steps per period, then transient: similar batches
    head, tail = steps * transient, steps * n_record
    B, wide, single = layout(order, steps, head, tail, int(batch_size), n_dev, costs, ragged)
    out = []
    load = np.zeros(n_dev)
    for width, members in ((B, wide), (1, single)):
        if not members:
            continue
        batches = np.stack([np.concatenate([m, np.full(width - m.size, -1)]) for m in members])  # -1: padding
        real = np.where(batches < 0, batches.max(axis=1, keepdims=True), batches)
        b_cost = np.array([_unit(width, r, head, tail, costs) for r in real])
        deal, load = devices.balance(len(batches), b_cost, load, n_dev=n_dev)
        pad = deal < 0
        batches = np.where(pad[:, None], -1, batches[np.maximum(deal, 0)])
        real = np.where(pad[:, None], order[-1], real[np.maximum(deal, 0)])
        # a padding batch sets up the cheapest point of the sweep and takes no step (discarded)
        b_steps = np.where(pad[:, None], 0, steps[real])
        b_trans = np.where(pad[:, None], 0, transient[real])
        fill = batches.max(axis=1, keepdims=True)
        fill = np.where(fill < 0, order[-1], fill)
        out.append(Batches(batches, np.where(batches < 0, fill, batches), b_steps, b_trans))
    return n_dev, out


# --- continuation chains cut into pieces -----------------------------------------------------------------


class Chain(eqx.Module):
    """One chain of a continuation: a piece of the sweep axis in one direction (host arrays of axis indices).

    `lead` are the points it starts early (from the initial state), compared at the seam with the same
    points of its predecessor (the chain of the neighbouring piece that the sequential chain runs
    first) and then discarded; `core` are the points it contributes, in the order run."""

    direction: int
    piece: int
    lead: np.ndarray
    core: np.ndarray
    predecessor: int  # index of the chain before it in its direction, -1 for a direction's first


def axis_pieces(work: np.ndarray, k: int) -> list[tuple[int, int]]:
    """The sweep axis cut into k contiguous pieces [a, b) of about equal work (`work`: each point's cost), each
    of at least one point: a low-speed piece (many steps per period) holds fewer points than a high-speed one."""
    n = work.size
    k = int(max(1, min(k, n)))
    edges = np.searchsorted(np.cumsum(work) / work.sum(), np.arange(1, k) / k, side="left") + 1
    edges = np.concatenate([[0], edges, [n]])
    for i in range(1, k + 1):  # at least one point each, cuts kept in order
        edges[i] = min(max(edges[i], edges[i - 1] + 1), n - (k - i))
    return [(int(edges[i]), int(edges[i + 1])) for i in range(k)]


def chains(pieces: list[tuple[int, int]], directions: tuple[str, ...], overlap: int) -> list[Chain]:
    """The chains of pieces in each of `directions` ('forward': up the axis, 'backward': down it; `direction`
    of a chain is its index in `directions`): a piece's chain starts `overlap` points early, inside its
    predecessor's core (at most all of it)."""
    out = []
    k = len(pieces)
    for d, way in enumerate(directions):
        if way not in ("forward", "backward"):
            raise ValueError(f"direction {way!r}: forward or backward")
        base = len(out)
        for c, (a, b) in enumerate(pieces):
            if way == "forward":
                ov = min(overlap, pieces[c - 1][1] - pieces[c - 1][0]) if c else 0
                lead, core, pred = np.arange(a - ov, a), np.arange(a, b), (base + c - 1 if c else -1)
            else:
                ov = min(overlap, pieces[c + 1][1] - pieces[c + 1][0]) if c < k - 1 else 0
                lead, core = np.arange(b + ov - 1, b - 1, -1), np.arange(b - 1, a - 1, -1)
                pred = base + c + 1 if c < k - 1 else -1
            out.append(Chain(d, c, lead.astype(int), core.astype(int), pred))
    return out


def chain_makespan(plan: list[Chain], work: np.ndarray, fresh: np.ndarray, n_lanes: int, n_dev: int,
                   lane_engine: bool, costs: dict = LANE_COST) -> float:
    """Estimated time until the last device is done with the first pass of `plan`, in units of one point's
    steps alone. A device's chains are dealt as `run_chains` deals them (by their work, `devices.balance`);
    in the lane engine, from `MERGED_CHAIN_LANES` lanes on, they run side by side, every position waiting
    for its slowest chain; otherwise one after another. `work`: a point's cost continued; `fresh`: from the
    initial state (a chain's first point). `n_dev`: the devices there are (a plan uses at most one per chain)."""
    rows = [np.concatenate([c.lead, c.core]) for c in plan]
    per_point = [np.concatenate([fresh[r[:1]], work[r[1:]]]) for r in rows]
    n_dev = max(1, min(n_dev, len(rows)))
    order = devices.balance(len(rows), np.array([p.sum() for p in per_point]), n_dev=n_dev)
    L = max(r.size for r in rows)
    span = 0.0
    for block in np.array_split(order, n_dev):
        mine = [per_point[i] for i in block if i >= 0]
        width = len(mine) * n_lanes
        if lane_engine and len(mine) > 1 and width >= MERGED_CHAIN_LANES:
            table = np.zeros((len(mine), L))
            for j, p in enumerate(mine):
                table[j, : p.size] = p
            t = table.max(axis=0).sum() * width * lane_cost(width, costs)
        else:
            t = sum(p.sum() for p in mine) * n_lanes * (lane_cost(n_lanes, costs) if lane_engine else 1.0)
        span = max(span, t)
    return span


# a parallel first pass must be estimated this much quicker than one chain per direction to be chosen: its
# seams may send chunks back for a recompute and that program is one more compile
PARALLEL_MARGIN = 0.7
PIECE_COUNTS = (2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)


def chain_plan(work: np.ndarray, fresh: np.ndarray, directions: tuple[str, ...], n_lanes: int, overlap: int,
               n_dev: int, lane_engine: bool, pieces: int | None = None, parallel: bool | None = None,
               costs: dict = LANE_COST) -> list[Chain]:
    """The chains of a continuation: `pieces` of the axis per direction when given; else the count of
    `PIECE_COUNTS` (pieces of at least 2 points) whose first pass `chain_makespan` estimates quickest, taken
    over one chain per direction where it is at least 1/`PARALLEL_MARGIN` quicker (`parallel` None), always
    (True), never (False). Without an overlap (`overlap` < 1) no seam could be checked: one chain per
    direction unless `pieces` says otherwise."""
    if pieces is not None or parallel is False or overlap < 1:
        return chains(axis_pieces(work, 1 if pieces is None else pieces), directions, overlap)
    one = chains(axis_pieces(work, 1), directions, overlap)
    t_one = chain_makespan(one, work, fresh, n_lanes, n_dev, lane_engine, costs)
    best, t_best = None, np.inf
    for k in PIECE_COUNTS:
        if 2 * k > work.size:
            break
        plan = chains(axis_pieces(work, k), directions, overlap)
        t = chain_makespan(plan, work, fresh, n_lanes, n_dev, lane_engine, costs)
        if t < t_best:
            best, t_best = plan, t
    if best is None or (parallel is None and t_best > PARALLEL_MARGIN * t_one):
        return one
    return best
