"""The suite's set-up: float64 and one device per core as users have them, JAX's compilation cache for the
run where this host can read it back, and where the time went (compile against the rest) at the end."""

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import pytest

import jaxgear  # (switches on float64 before any test builds an array)
from jaxgear.placement import memory

# one XLA device per core, as the command line has: sweeps in the tests run sharded, as users' do
jaxgear.placement.configure()

# benchmarks/reference.py (the scipy DOP853 reference) is shared with the step study.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

# These machines are shared and noisy: a property test is judged on its results, never on time
# (the first call of a jitted function also pays its compile).
from hypothesis import settings  # noqa: E402

settings.register_profile("jaxgear", deadline=None)
settings.load_profile("jaxgear")

import jax  # noqa: E402
import jax.monitoring  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# --- JAX's persistent compilation cache, for this run only --------------------------------------------
# The suite compiles the same programs many times: in the `jaxgear` commands it starts as subprocesses
# (each a new process), and in this one after `jax.clear_caches` or from jit wrappers made anew. A cache
# directory of this run's own lets each later compile of the same program be a read. XLA's CPU loader
# rejects every entry on some AVX-512 hosts (jax-ml/jax#38445): there a read is a miss followed by the
# compile, so the cache is used only where a probe at the start reads an entry back.
_CACHE = {"dir": None, "hits": 0, "saved_s": 0.0, "compile_s": 0.0, "requests": 0}
_MIN_COMPILE_S = 0.3  # programs that compile faster are cheaper to compile again than to write and read


def _on_event(event, **kwargs):
    if event == "/jax/compilation_cache/cache_hits":
        _CACHE["hits"] += 1
    elif event == "/jax/compilation_cache/compile_requests_use_cache":
        _CACHE["requests"] += 1


def _on_duration(event, duration, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        _CACHE["compile_s"] += duration
    elif event == "/jax/compilation_cache/compile_time_saved_sec":
        _CACHE["saved_s"] += duration


jax.monitoring.register_event_listener(_on_event)
jax.monitoring.register_event_duration_secs_listener(_on_duration)


def _cache_reads_back(directory: str) -> bool:
    """Write one program into the cache, drop it from memory, compile it again: True if that was a hit."""
    import jax.numpy as jnp

    def _jaxgear_cache_probe(x):
        for _ in range(40):
            x = jnp.sin(x) @ x
        return x

    hits = _CACHE["hits"]
    for _ in range(2):
        jax.jit(_jaxgear_cache_probe)(jnp.ones((9, 9))).block_until_ready()
        jax.clear_caches()
    return _CACHE["hits"] > hits


def _start_cache() -> None:
    if os.environ.get("JAXGEAR_TEST_CACHE", "1") == "0":
        return
    directory = tempfile.mkdtemp(prefix="jaxgear-tests-xla-cache-")
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    if not _cache_reads_back(directory):
        from jax._src import compilation_cache

        jax.config.update("jax_compilation_cache_dir", None)
        compilation_cache.reset_cache()  # JAX opens the cache once: without this it would go on writing
        shutil.rmtree(directory, ignore_errors=True)
        return
    jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_S)
    _CACHE.update(dir=directory, hits=0, saved_s=0.0, compile_s=0.0, requests=0)
    # the jaxgear commands the tests start inherit it (JAX reads these at start-up)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = directory
    os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = str(_MIN_COMPILE_S)


_start_cache()


@pytest.fixture(autouse=True)
def _code_mappings_stay_below_the_kernel_limit():
    """The suite compiles thousands of programs in one process; past vm.max_map_count the next
    compile aborts the interpreter (it did, in CI, in test_gradients: XLA maps each program's code
    in pieces). Sweeps drop JAX's caches themselves when near the limit (placement.memory); the
    tests that compile without a sweep are covered here."""
    yield
    memory.release_compiled_code()


# --- where the time went ----------------------------------------------------------------------------------
_TIMES: dict[str, tuple[float, float]] = {}  # nodeid -> (wall s of setup + call + teardown, XLA compile s)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    started, compiled = time.perf_counter(), _CACHE["compile_s"]
    yield
    _TIMES[item.nodeid] = (time.perf_counter() - started, _CACHE["compile_s"] - compiled)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """The 15 slowest tests with their share of XLA compiling (this process's; a test's subprocesses
    compile in their own), the whole suite's, and what the compilation cache gave; also written to
    results/test-timings.json for comparing runs."""
    if not _TIMES:
        return
    write = terminalreporter.write_line
    total = sum(t for t, _ in _TIMES.values())
    compiled = sum(c for _, c in _TIMES.values())
    write("")
    write(f"15 slowest tests (wall s incl. fixtures set up for them | XLA compile s in this process); "
          f"all {len(_TIMES)}: {total:.0f} s, of it {compiled:.0f} s compiling")
    for nodeid, (t, c) in sorted(_TIMES.items(), key=lambda kv: -kv[1][0])[:15]:
        write(f"{t:8.1f} s {c:7.1f} s  {nodeid}")
    if _CACHE["dir"]:
        write(f"compilation cache ({_CACHE['dir']}): {_CACHE['hits']} hits of {_CACHE['requests']} compiles in this "
              f"process, {_CACHE['saved_s']:.0f} s of compiling saved (the jaxgear subprocesses used it too)")
    else:
        write("compilation cache: off (this host does not read its entries back, or JAXGEAR_TEST_CACHE=0)")
    out = ROOT / "results" / "test-timings.json"
    try:
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps({"tests": {k: {"wall_s": t, "compile_s": c} for k, (t, c) in _TIMES.items()},
                                   "cache": {k: v for k, v in _CACHE.items()}}, indent=1) + "\n")
    except OSError:
        pass


def pytest_unconfigure(config):
    if _CACHE["dir"]:
        shutil.rmtree(_CACHE["dir"], ignore_errors=True)
