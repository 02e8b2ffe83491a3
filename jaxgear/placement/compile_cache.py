"""JAX's persistent compilation cache, kept per CPU in the user's cache folder: each compile paid once.

A compiled XLA program is written to disk and read back by the next process that compiles the
same program, so that a second `jaxgear` run (or `make validate`'s next study) skips the
compile. Where it lives and when it is used:

* **Folder.** ``$JAXGEAR_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/jaxgear/xla`` (default
  ``~/.cache/jaxgear/xla``), and inside it one folder per CPU key (`cpu_key`).
* **One CPU's entries only.** The key hashes the processor (model name, vendor, family, model and
  its instruction-set flags, e.g. ``avx512f``), the machine type and the versions of jax and
  jaxlib. XLA compiles CPU code for the host's features, so a cache made on one CPU is never read
  on another (another key, another folder), and a new jax starts a new folder.
* **Read back, or not used.** XLA's CPU loader rejects every entry on some AVX-512 hosts
  (jax-ml/jax#38445): there a read is a miss followed by the compile, and writing would only cost.
  The first use of a folder compiles a small probe twice and keeps the cache only if the second
  compile was a read; the answer is remembered in the folder (``probe.json``).
* **Bounded.** At most ``MAX_BYTES`` (2 GB) per folder: when a process starts to use it, the
  least recently used entries are deleted down to 80 % of that (`trim`); programs that compile in under ``MIN_COMPILE_S``
  are not written (cheaper to compile again than to read).
* **Damage costs a compile.** An entry that cannot be read (a truncated or garbled file) is a
  miss: JAX compiles the program again (``jax_raise_persistent_cache_errors`` stays off, its
  warning is silenced). JAX does not replace an entry that exists, so a damaged one costs that
  compile at every run until it is trimmed or the folder is deleted.
* **Off.** ``jaxgear --no-cache`` or ``JAXGEAR_CACHE=0`` (also ``off``, ``no``, ``false``,
  ``disable``), even where JAX's own ``JAX_COMPILATION_CACHE_DIR`` names a folder; otherwise a
  folder chosen that way is used as it is (the test suite's per-run cache).

The cache changes no number: a read program is the same executable as the compiled one.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import warnings
from pathlib import Path

__all__ = ["MAX_BYTES", "MIN_COMPILE_S", "cpu_identity", "cpu_key", "default_dir", "disabled", "enable",
           "reads_back", "active_dir", "trim", "disable"]

MAX_BYTES = 2 * 10**9
MIN_COMPILE_S = 0.3
_PROBE = "probe.json"


def cpu_identity() -> dict:
    """What XLA's CPU code depends on: the processor's description and instruction-set flags, the versions."""
    import jax
    import jaxlib

    fields = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("vendor_id", "cpu family", "model", "model name", "flags", "Features", "CPU implementer",
                       "CPU part") and key not in fields:
                fields[key] = " ".join(sorted(value.split())) if key in ("flags", "Features") else value.strip()
    except OSError:  # not Linux: the platform's own description
        fields["processor"] = platform.processor()
    fields.update(machine=platform.machine(), jax=jax.__version__, jaxlib=jaxlib.__version__)
    return fields


def cpu_key(identity: dict | None = None) -> str:
    """16 hex digits of the SHA-256 of `cpu_identity` (the name of this CPU's cache folder)."""
    text = json.dumps(cpu_identity() if identity is None else identity, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def default_dir(identity: dict | None = None) -> Path:
    """This CPU's cache folder (see the module's docstring)."""
    base = os.environ.get("JAXGEAR_CACHE_DIR")
    if base:
        root = Path(base)
    else:
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "jaxgear" / "xla"
    return root / cpu_key(identity)


def disabled() -> bool:
    return os.environ.get("JAXGEAR_CACHE", "1").strip().lower() in ("0", "off", "no", "n", "false", "disable",
                                                                    "disabled", "none")


def disable() -> None:
    """No persistent compilation cache in this process, whatever JAX's environment chose."""
    if active_dir() is not None:
        _use(None)


def active_dir() -> str | None:
    """The folder JAX caches compiled programs in now (None: no persistent cache)."""
    import jax

    return jax.config.jax_compilation_cache_dir


def trim(folder: Path, max_bytes: int = MAX_BYTES) -> int:
    """Delete the least recently used entries until the folder holds at most 80 % of `max_bytes`; the bytes left.

    Done when a process starts to use the cache (JAX's own bound needs the `filelock` package,
    which jaxgear does not depend on); an entry deleted under another process's feet is a miss.
    """
    entries = []
    for path in Path(folder).glob("*-cache"):
        try:
            st = path.stat()
        except OSError:
            continue
        entries.append((max(st.st_atime, st.st_mtime), st.st_size, path))
    total = sum(size for _, size, _ in entries)
    if total <= max_bytes:
        return total
    for _, size, path in sorted(entries):
        if total <= 0.8 * max_bytes:
            break
        for victim in (path, path.with_name(path.name[: -len("-cache")] + "-atime")):
            try:
                victim.unlink()
            except OSError:
                pass
        total -= size
    return total


def _hits() -> list:
    import jax.monitoring

    hits = []
    jax.monitoring.register_event_listener(
        lambda event, **kw: hits.append(1) if event == "/jax/compilation_cache/cache_hits" else None)
    return hits


def reads_back() -> bool:
    """Compile a small program twice with the in-memory caches dropped between: True if the second was a read."""
    import jax
    import jax.numpy as jnp

    def _jaxgear_cache_probe(x):
        for _ in range(40):
            x = jnp.sin(x) @ x
        return x

    hits = _hits()
    minimum = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    try:
        for _ in range(2):
            jax.jit(_jaxgear_cache_probe)(jnp.ones((9, 9))).block_until_ready()
            jax.clear_caches()
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", minimum)
    return bool(hits)


def _use(directory: str | None) -> None:
    import jax
    from jax._src import compilation_cache

    jax.config.update("jax_compilation_cache_dir", directory)
    compilation_cache.reset_cache()  # JAX opens its cache once, at the first compile: open it anew here


def enable(directory: str | Path | None = None) -> str | None:
    """Use the persistent compilation cache in `directory` (default: this CPU's, `default_dir`), if it reads back.

    Returns the folder in use, or None (switched off by ``JAXGEAR_CACHE=0``, or the host does not
    read its entries back). A folder chosen through ``JAX_COMPILATION_CACHE_DIR`` is kept as it is.
    """
    import jax

    if disabled():
        disable()
        return None
    if active_dir() is not None and directory is None:
        return active_dir()
    folder = Path(directory) if directory is not None else default_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / _PROBE
        known = json.loads(probe.read_text()).get("reads_back") if probe.is_file() else None
    except (OSError, ValueError, AttributeError):  # an unwritable home, a damaged probe file: ask again, or go without
        known = None
        if not os.access(folder, os.W_OK):
            return None
    if known is False:
        return None
    trim(folder)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    warnings.filterwarnings("ignore", message=r".*(persistent compilation cache|compilation cache).*")
    _use(str(folder))
    if known is None:
        ok = reads_back()
        try:
            (folder / _PROBE).write_text(json.dumps({"reads_back": ok, "cpu": cpu_identity().get("model name")}))
        except OSError:
            pass
        if not ok:
            _use(None)
            return None
    return str(folder)
