"""Where a sweep runs: XLA devices on this host, and processes across hosts.

XLA's CPU backend runs one computation on about one core, so the host is split into one CPU
device per core (`configure`; `--devices N`, `JAXGEAR_DEVICES=N`), and a sweep deals its
independent units (batches of points, continuation chains) over the devices with `shard_map`
(`over_devices`). A GPU, when JAX finds one, is simply the device.

Beyond one host, JAX's own distributed runtime joins several processes (`initialize`, a thin
call of `jax.distributed.initialize`): `jax.devices()` then lists every process's devices, the
same `shard_map` spans all of them, each process computes the units on its own devices, and
`fetch` gathers the result onto every process (a barrier of the coordination service, then
`multihost_utils.process_allgather` over gloo on CPU). The sweep program holds no collective,
so a process that finishes early waits only at that barrier, whose timeout is a day, not
inside XLA, whose CPU collectives give up after seconds.

Units are dealt host-side (`balance`): equal counts per device, costs round-robin, so the
devices finish together and the layout, hence every number, depends only on the global device
count: two processes of one device each compute exactly what one process of two devices does.
"""

from __future__ import annotations

import itertools
import os

import jax
import numpy as np

from jaxgear.params import ParameterError

__all__ = ["configure", "initialize", "count", "count_for", "over_devices", "balance", "fetch", "agree", "is_leader"]

_BARRIER_TIMEOUT_MS = 24 * 3600 * 1000
_barriers = itertools.count()


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _backends_started() -> bool:
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def configure(n: int | None = None, *, strict: bool = True) -> int:
    """Split the host into n CPU devices (default: JAXGEAR_DEVICES, else one per core).

    Must run before JAX computes anything (the devices of a process are fixed then). An
    explicit `--xla_force_host_platform_device_count` in XLA_FLAGS wins over the default.
    With `strict`, asking for a count that can no longer be had is an error; without, the
    process keeps what it has. Returns the count asked for.
    """
    if not strict:
        try:
            return configure(n, strict=True)
        except ParameterError:
            return 0  # left for the strict call (the CLI's), which says what is wrong
    if n is not None and (not isinstance(n, (int, np.integer)) or n < 1):
        raise ParameterError(f"--devices {n} is not allowed: must be an integer >= 1")
    env = os.environ.get("JAXGEAR_DEVICES")
    if n is None and env is not None:
        try:
            n = int(env)
        except ValueError:
            raise ParameterError(f"JAXGEAR_DEVICES = {env!r} is not allowed: must be an integer >= 1") from None
        if n < 1:
            raise ParameterError(f"JAXGEAR_DEVICES = {env!r} is not allowed: must be an integer >= 1")
    if n is None and "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return 0
    n = _cores() if n is None else int(n)
    if _backends_started():
        have = len(jax.local_devices(backend="cpu"))
        if strict and have != n:
            raise ParameterError(f"--devices {n}: JAX has already started with {have} CPU devices; "
                                 "choose the count before any computation")
        return have
    jax.config.update("jax_num_cpu_devices", n)
    return n


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> None:
    """Join a distributed run (`jax.distributed.initialize`); on CPU, collectives over gloo.

    With no arguments JAX reads the cluster's environment (SLURM, Open MPI, Kubernetes, ...);
    otherwise give all three: the coordinator's host:port (process 0 listens there), the
    number of processes and this one's index. Must run before JAX computes anything.
    """
    given = [a is not None for a in (coordinator, num_processes, process_id)]
    if any(given) and not all(given):
        raise ParameterError("--coordinator, --num-processes and --process-id go together: give all three or none")
    if num_processes is not None and num_processes < 1:
        raise ParameterError(f"--num-processes {num_processes} is not allowed: must be >= 1")
    if process_id is not None and not 0 <= process_id < (num_processes or 1):
        raise ParameterError(f"--process-id {process_id} is not allowed: must be in 0..{num_processes - 1}")
    if _backends_started():
        raise ParameterError("a distributed run must be joined before JAX computes anything")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)


def count() -> int:
    """Devices a sweep is dealt over: every device of every process."""
    return len(jax.devices())


def count_for(n: int) -> int:
    """How many devices a leading axis of n units is split over.

    One process uses at most n of its devices; a distributed run always uses all of them (a
    process with no device in the program could not take part in it), padding the axis.
    """
    if jax.process_count() > 1:
        return count()
    return max(1, min(count(), n))


def over_devices(fn, shared, xs):
    """fn(shared, xs_block) over the leading axis of xs, split across devices with shard_map.

    The caller makes the leading axis a multiple of `count_for(n)` and balances it (`balance`):
    the program then holds no collective, so a device that finishes early never waits on
    another. Call inside jit; the result is a global array (`fetch` brings it to the host).
    """
    n = jax.tree_util.tree_leaves(xs)[0].shape[0]
    n_dev = count_for(n)
    if n_dev == 1:
        return fn(shared, xs)
    if n % n_dev:
        raise ValueError(f"{n} units do not split evenly over {n_dev} devices")
    mesh = jax.sharding.Mesh(np.array(jax.devices()[:n_dev]), ("d",))
    P = jax.sharding.PartitionSpec
    return jax.shard_map(fn, mesh=mesh, in_specs=(P(), P("d")), out_specs=P("d"), check_vma=False)(shared, xs)


def balance(n_units: int, cost: np.ndarray | None = None) -> np.ndarray:
    """Order (with padding, -1) of n_units for `over_devices`: equal counts per device, costs dealt round-robin.

    Returns indices into the units, length a multiple of the device count; device d gets a
    contiguous block of it.
    """
    n_dev = count_for(n_units)
    order = np.arange(n_units) if cost is None else np.argsort(-np.asarray(cost), kind="stable")
    pad = (-n_units) % n_dev
    order = np.concatenate([order, np.full(pad, -1)])
    return np.concatenate([order[d::n_dev] for d in range(n_dev)])


def host_inputs(tree):
    """Inputs of a program that spans processes must be host values (the same on every process)."""
    if jax.process_count() == 1:
        return tree
    return jax.tree_util.tree_map(lambda a: np.asarray(a) if isinstance(a, jax.Array) else a, tree)


def fetch(tree):
    """The results of an `over_devices` program as NumPy arrays, whole, on every process."""
    leaves = jax.tree_util.tree_leaves(tree)
    if all(getattr(a, "is_fully_addressable", True) for a in leaves):
        return jax.tree_util.tree_map(np.asarray, tree)
    from jax._src import distributed
    from jax.experimental import multihost_utils

    jax.block_until_ready(tree)
    distributed.global_state.client.wait_at_barrier(f"jaxgear_fetch_{next(_barriers)}", _BARRIER_TIMEOUT_MS)
    return jax.tree_util.tree_map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))


def agree(values):
    """Process 0's `values` (a NumPy array) on every process: decisions taken once, shared by all."""
    if jax.process_count() == 1:
        return np.asarray(values)
    from jax._src import distributed
    from jax.experimental import multihost_utils

    distributed.global_state.client.wait_at_barrier(f"jaxgear_agree_{next(_barriers)}", _BARRIER_TIMEOUT_MS)
    return np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(values)))


def is_leader() -> bool:
    """Process 0 writes the files of a distributed run; the others compute and keep quiet."""
    return jax.process_index() == 0
