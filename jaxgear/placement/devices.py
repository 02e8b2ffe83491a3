"""Where a sweep runs: XLA devices on this host, and processes across hosts.

XLA's CPU backend runs one computation on about one core, so the host is split into one CPU
device per core (`configure`; `--devices N`, `JAXGEAR_DEVICES=N`), and a sweep deals its
independent units (batches of points, continuation chains) over the devices (`map_blocks`:
one call of the jitted program per device, concurrently). A GPU, when JAX finds one, is
simply the device.

Beyond one host, JAX's own distributed runtime joins several processes (`initialize`, a thin
call of `jax.distributed.initialize`): `jax.devices()` then lists every process's devices,
each process computes the units dealt to its own devices, and `map_blocks` gathers the
results onto every process (a barrier, `multihost_utils.sync_global_devices`, then
`multihost_utils.process_allgather`, both over gloo on CPU). The sweep program holds no
collective, so a process that finishes early waits only at that barrier; `initialize` sets
XLA's CPU collective timeout to a day (`WAIT_SECONDS`), since a long map's processes may finish
hours apart (measured: a 330 s wait passes; with a 15 s timeout set, the wait fails at 15 s on
both processes instead of hanging).

Units are dealt host-side (`balance`): longest first onto the least loaded device, so the
devices finish together and the layout, hence every number, depends only on the costs and the
global device count: two processes of one device each compute exactly what one process of two
devices does.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from jaxgear.errors import ParameterError, WaitError
from jaxgear.placement import memory

__all__ = ["configure", "initialize", "count", "count_for", "map_blocks", "balance", "agree", "is_leader"]

# How long a process waits at a barrier for the others (s): a process that finishes its share early
# waits there for the slowest, which on a long map can be hours.
WAIT_SECONDS = 24 * 3600
_barriers = itertools.count()


def _barrier(kind: str) -> None:
    """Wait for every process (`multihost_utils.sync_global_devices`, a collective over gloo on CPU).

    XLA's CPU collectives give up after `--xla_cpu_collective_timeout_seconds`, which
    `initialize` sets to `WAIT_SECONDS` unless XLA_FLAGS already chose it; then a one-line error.
    """
    from jax.experimental import multihost_utils

    try:
        multihost_utils.sync_global_devices(f"jaxgear_{kind}_{next(_barriers)}")
    except Exception as err:  # XLA raises its runtime error type; the gloo message says why
        raise WaitError(f"process {jax.process_index()} of {jax.process_count()}: the other processes did not reach "
                        f"the {kind} within {WAIT_SECONDS} s (--wait-timeout): {str(err).splitlines()[0][:120]}") from None


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def configure(n: int | None = None, *, strict: bool = True) -> int:
    """Split the host into n CPU devices (default: JAXGEAR_DEVICES, else one per core).

    Must run before JAX computes anything (the devices of a process are fixed then). An
    explicit `--xla_force_host_platform_device_count` in XLA_FLAGS wins over the default.
    With `strict`, asking for a count that can no longer be had is an error; without, the
    process keeps what it has. Returns the count set (the count JAX already had, if it had
    started; 0 when left to XLA_FLAGS or, without `strict`, to a later strict call).
    """
    if not strict:
        try:
            return configure(n, strict=True)
        except ParameterError:
            return 0  # left for the strict call (the CLI's), which says what is wrong
    most = max(8 * _cores(), 8)  # more devices than this only divides the cores further (and takes XLA minutes)
    if n is not None and (not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 1 <= n <= most):
        raise ParameterError(f"--devices {n} is not allowed: must be an integer in 1..{most} (this host has "
                             f"{_cores()} cores)")
    env = os.environ.get("JAXGEAR_DEVICES")
    if n is None and env is not None:
        try:
            n = int(env)
        except ValueError:
            raise ParameterError(f"JAXGEAR_DEVICES = {env!r} is not allowed: must be an integer >= 1") from None
        if not 1 <= n <= most:
            raise ParameterError(f"JAXGEAR_DEVICES = {env!r} is not allowed: must be an integer in 1..{most}")
    if n is None and "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return 0
    n = _cores() if n is None else int(n)
    try:
        jax.config.update("jax_num_cpu_devices", n)  # refused once JAX has started with another count
    except RuntimeError:
        have = len(jax.local_devices(backend="cpu"))
        if strict and have != n:
            raise ParameterError(f"--devices {n}: JAX has already started with {have} CPU devices; "
                                 "choose the count before any computation") from None
        return have
    return n


def _check_coordinator(coordinator: str) -> None:
    host, sep, port = coordinator.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ParameterError(f"--coordinator {coordinator!r} is not HOST:PORT (a host name or address, and a port "
                             "1-65535)")


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, *, timeout: float | None = None, say=None) -> None:
    """Join a distributed run (`jax.distributed.initialize`); on CPU, collectives over gloo.

    With no arguments JAX reads the cluster's environment (SLURM, Open MPI, Kubernetes, ...);
    otherwise give all three: the coordinator's host:port (process 0 listens there), the
    number of processes and this one's index. Must run before JAX computes anything.

    `timeout` (s) bounds every wait for the other processes: to join (default 300 s) and at
    each gather (default `WAIT_SECONDS`, a day). A process says who it waits for (`say`,
    default stderr); when the others do not come it gives up with one line and exit code 2
    (to join; JAX itself would abort with a C++ stack dump) or an error (at a gather).
    """
    global WAIT_SECONDS
    given = [a is not None for a in (coordinator, num_processes, process_id)]
    if any(given) and not all(given):
        raise ParameterError("--coordinator, --num-processes and --process-id go together: give all three or none")
    if coordinator is not None:
        _check_coordinator(coordinator)
    if num_processes is not None and num_processes < 1:
        raise ParameterError(f"--num-processes {num_processes} is not allowed: must be >= 1")
    if process_id is not None and not 0 <= process_id < (num_processes or 1):
        raise ParameterError(f"--process-id {process_id} is not allowed: must be in 0..{num_processes - 1}")
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise ParameterError(f"--wait-timeout {timeout!r} is not allowed: must be a number of seconds > 0")
    join = 300.0 if timeout is None else float(timeout)
    if timeout is not None:
        WAIT_SECONDS = int(math.ceil(timeout))
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    flags = os.environ.get("XLA_FLAGS", "")
    for flag in ("xla_cpu_collective_timeout_seconds", "xla_cpu_collective_call_terminate_timeout_seconds"):
        if flag not in flags:  # read when the backend starts, i.e. after this call
            flags = f"{flags} --{flag}={WAIT_SECONDS}".strip()
    os.environ["XLA_FLAGS"] = flags
    who = f"process {process_id} of {num_processes}" if process_id is not None else "this process"
    where = f" at {coordinator}" if coordinator else ""
    if coordinator is not None:  # from a cluster's environment JAX may refuse at once: then the error is the one line
        say(f"{who}: joining the distributed run{where}, waiting up to {join:g} s for the others")

    def give_up():  # JAX's own deadline aborts the interpreter; say it in one line and leave cleanly first
        say(f"error: {who}: the other processes did not join within {join:g} s{where} (--wait-timeout)")
        os._exit(2)

    watchdog = threading.Timer(join, give_up)
    watchdog.daemon = True
    watchdog.start()
    try:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                                   process_id=process_id, initialization_timeout=int(math.ceil(join)) + 60)
    except RuntimeError as err:
        if "before any JAX" in str(err) or "initialise the XLA backend" in str(err):
            raise ParameterError("a distributed run must be joined before JAX computes anything") from None
        raise
    except ValueError as err:  # no cluster environment to read the run from
        raise ParameterError(f"--distributed found no cluster environment to join ({str(err).strip()}): give "
                             "--coordinator HOST:PORT, --num-processes and --process-id") from None
    finally:
        watchdog.cancel()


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


def map_blocks(fn, shared, xs, *, n_dev: int | None = None):
    """fn(shared, xs_block) on each device's contiguous block of the leading axis of xs; NumPy results, whole.

    `fn` is jitted and pure; every leaf of xs has a leading axis that is a multiple of n_dev
    (default `count_for` of the shortest) and the caller has balanced it (`balance`), so no
    device waits on another. Each device's block is put on that device and fn is called once
    per device, each from its own thread, so the devices run (and compile) concurrently: on
    XLA's CPU backend this scaled better than one shard_map program (docs/performance.md).
    In a distributed run every device of every process takes a block (devices ordered by
    process), each process computes its own, and the blocks are gathered onto every process
    (a barrier, then `multihost_utils.process_allgather`); the
    per-device program is the same as in one process, so the numbers are too, bit for bit.
    """
    memory.release_compiled_code()  # before the compile: a process near the mapping limit aborts in LLVM
    leaves = jax.tree_util.tree_leaves(xs)
    multi = jax.process_count() > 1
    n_dev = count() if multi else (n_dev or count_for(min(a.shape[0] for a in leaves)))
    if n_dev == 1:
        return jax.tree_util.tree_map(np.asarray, fn(shared, xs))
    for a in leaves:
        if a.shape[0] % n_dev:
            raise ValueError(f"{a.shape[0]} units do not split evenly over {n_dev} devices")
    order = sorted(jax.devices(), key=lambda d: (d.process_index, d.id))[:n_dev]
    mine = [d for d in range(n_dev) if order[d].process_index == jax.process_index()]

    def run(d):
        block = jax.tree_util.tree_map(lambda a: a[d * (a.shape[0] // n_dev): (d + 1) * (a.shape[0] // n_dev)], xs)
        out = fn(jax.device_put(shared, order[d]), jax.device_put(block, order[d]))
        return jax.tree_util.tree_map(np.asarray, out)

    with ThreadPoolExecutor(len(mine)) as pool:
        outs = list(pool.map(run, mine))
    local = jax.tree_util.tree_map(lambda *a: np.concatenate(a, axis=0), *outs)
    if not multi:
        return local
    from jax.experimental import multihost_utils

    _barrier("gather")
    return jax.tree_util.tree_map(np.asarray, multihost_utils.process_allgather(local, tiled=True))


def balance(n_units: int, cost: np.ndarray | None = None, load: np.ndarray | None = None,
            n_dev: int | None = None):
    """Order (with padding, -1) of n_units for `map_blocks`, so that the devices finish together.

    Longest job first onto the least loaded device (LPT, within 4/3 of the best makespan), then
    each device's list padded with -1 to the longest list: device d gets the d-th contiguous
    block of the returned indices. `load` (per device, from units dealt before in the same
    program) is taken into account; with it, returns (order, new load). Ties go to the lower
    device, so the layout depends only on the costs and the device count (`n_dev`, default
    `count_for(n_units)`).
    """
    n_dev = n_dev or count_for(n_units)
    cost = np.ones(n_units) if cost is None else np.asarray(cost, dtype=float)
    work = np.zeros(n_dev) if load is None else np.array(load, dtype=float)[:n_dev]
    lists = [[] for _ in range(n_dev)]
    for i in np.argsort(-cost, kind="stable"):
        d = int(np.argmin(work))
        lists[d].append(int(i))
        work[d] += cost[i]
    width = max(len(b) for b in lists)
    order = np.concatenate([np.array(b + [-1] * (width - len(b)), dtype=int) for b in lists])
    return order if load is None else (order, work)


def agree(values):
    """Process 0's `values` (a NumPy array) on every process: decisions taken once, shared by all."""
    if jax.process_count() == 1:
        return np.asarray(values)
    from jax.experimental import multihost_utils

    _barrier("agree")
    return np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(values)))


def is_leader() -> bool:
    """Process 0 writes the files of a distributed run; the others compute and keep quiet."""
    return jax.process_index() == 0
