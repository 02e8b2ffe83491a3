"""What a run will hold in memory, checked against what this machine has before anything is allocated."""

from __future__ import annotations

import os

from jaxgear.errors import ParameterError

__all__ = ["available_bytes", "check_fits", "check_work", "code_mappings", "release_compiled_code", "FRACTION",
           "MAX_STEPS", "MAPPINGS_FRACTION"]

# A run may plan to hold at most this share of the memory available when it starts (the rest is
# XLA's workspace, the interpreter, the figure, and the other programs of the machine).
FRACTION = 0.5


# Compiled programs are dropped once the process holds this share of the kernel's memory-mapping limit.
MAPPINGS_FRACTION = 0.75


def code_mappings() -> tuple[int, int]:
    """(memory mappings this process holds, the kernel's limit vm.max_map_count); (0, 1) where /proc does not say.

    XLA's CPU backend maps the code of every compiled program in pieces of its own (hundreds
    of mappings for one sweep program, thousands for a reverse-mode gradient), and a process
    that compiles many programs reaches the limit (65530 by default): the next compile then
    fails inside LLVM and aborts the interpreter, with no Python error.
    """
    try:
        with open("/proc/self/maps") as handle:
            n = sum(1 for _ in handle)
        with open("/proc/sys/vm/max_map_count") as handle:
            return n, int(handle.read())
    except (OSError, ValueError):
        return 0, 1


def release_compiled_code(fraction: float = MAPPINGS_FRACTION) -> bool:
    """Drop JAX's compiled programs (`jax.clear_caches`) if the mappings exceed `fraction` of the limit.

    Called before each device program is dispatched (`devices.map_blocks`), so a long session
    (a notebook, a search, a test suite) recompiles what it needs again instead of aborting.
    True if it dropped them.
    """
    n, limit = code_mappings()
    if n <= fraction * limit:
        return False
    import jax

    jax.clear_caches()
    return True


def available_bytes() -> int:
    """Memory available to a new allocation (MemAvailable of /proc/meminfo; else physical memory)."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 1 << 34


def _size(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1e3:.3g} kB"


def check_fits(nbytes: float, what: str, reduce: str) -> None:
    """Refuse in one line a run that would hold `nbytes` when that exceeds FRACTION of the available memory.

    `what` says what would be held ('the series of 1e8 periods x 32 samples'), `reduce` how
    to hold less ('fewer --periods or --samples-per-period').
    """
    limit = FRACTION * available_bytes()
    if nbytes > limit:
        raise ParameterError(f"{what} would hold {_size(nbytes)} in memory, more than this machine can give a run "
                             f"({_size(limit)}): {reduce}")


# Fixed steps a command may plan (every point's transient and record, all points): 1e11 steps run
# for a day or more at ~1 us a step; beyond that a count is a typo, or a job for a cluster in pieces.
MAX_STEPS = 10**11


def check_work(steps: float, what: str, reduce: str) -> None:
    """Refuse in one line a run of more than MAX_STEPS integration steps (counted before anything is compiled)."""
    if not steps <= MAX_STEPS:
        raise ParameterError(f"{what} would take {steps:.3g} integration steps (the limit is {MAX_STEPS:.0e}, a day or more of "
                             f"computing): {reduce}")
