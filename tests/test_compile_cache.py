"""The persistent compilation cache of the command line: a second run reads what the first compiled, another CPU
has another folder, a damaged entry costs only a compile, `--no-cache` and JAXGEAR_CACHE=0 compile anew, the folder
stays bounded."""

import os
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from jaxgear.placement import compile_cache

# the command run in a fresh process, counting the programs it read from the cache
DRIVER = """
import sys
import jax.monitoring
hits = []
jax.monitoring.register_event_listener(
    lambda event, **kw: hits.append(1) if event == "/jax/compilation_cache/cache_hits" else None)
from jaxgear.cli import main
code = main(sys.argv[1:])
print("HITS", len(hits), "CODE", code)
"""
SIMULATE = ["simulate", "--model", "gear_pair", "--set", "frequency=0.85", "--transient-periods", "16", "--periods",
            "16", "--overwrite"]


def _command(args, cache, tmp_path, **more):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE") and k != "JAXGEAR_CACHE"}
    env.update(JAXGEAR_CACHE_DIR=str(cache), JAX_PLATFORMS="cpu", **more)
    done = subprocess.run([sys.executable, "-c", DRIVER, *args], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    words = done.stdout.split()
    hits, code = int(words[words.index("HITS") + 1]), int(words[words.index("CODE") + 1])
    assert code == 0, done.stderr
    return hits, done.stderr


def _entries(cache):
    return sorted(p for p in cache.rglob("*-cache"))


@pytest.mark.slow
def test_a_second_run_reads_what_the_first_compiled_and_damage_costs_only_a_compile(tmp_path):
    cache = tmp_path / "cache"
    _command([*SIMULATE, "--out", "a.nc"], cache, tmp_path)
    (folder,) = [p for p in cache.iterdir() if p.is_dir()]
    assert folder.name == compile_cache.cpu_key()  # this CPU's folder
    made = _entries(cache)
    assert made, "the first run wrote no compiled program"
    hits, _ = _command([*SIMULATE, "--out", "b.nc"], cache, tmp_path)
    assert hits >= 1
    with xr.open_dataset(tmp_path / "a.nc") as a, xr.open_dataset(tmp_path / "b.nc") as b:
        np.testing.assert_array_equal(a["X"].values, b["X"].values)  # a read program is the same program
    for entry in made:  # garbled on disk: each read fails, the program is compiled again
        entry.write_bytes(b"not an executable" * 8)
    hits, err = _command([*SIMULATE, "--out", "c.nc"], cache, tmp_path)
    assert hits == 0 and "Traceback" not in err and "Warning" not in err, err
    with xr.open_dataset(tmp_path / "a.nc") as a, xr.open_dataset(tmp_path / "c.nc") as c:
        np.testing.assert_array_equal(a["X"].values, c["X"].values)
    before = {p: p.stat().st_mtime_ns for p in _entries(cache)}
    hits, _ = _command(["--no-cache", *SIMULATE, "--out", "d.nc"], cache, tmp_path)
    assert hits == 0 and {p: p.stat().st_mtime_ns for p in _entries(cache)} == before  # nothing read or written
    # JAXGEAR_CACHE=0 likewise, even where JAX's own variable names a folder
    hits, _ = _command([*SIMULATE, "--out", "e.nc"], cache, tmp_path, JAXGEAR_CACHE="off",
                       JAX_COMPILATION_CACHE_DIR=str(folder))
    assert hits == 0 and {p: p.stat().st_mtime_ns for p in _entries(cache)} == before


def test_another_cpu_or_jax_has_another_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXGEAR_CACHE_DIR", str(tmp_path))
    here = compile_cache.cpu_identity()
    assert here["jax"] and "machine" in here
    flags = here.get("flags", "")
    other = dict(here, flags=flags.replace("avx512f", "") if "avx512f" in flags else flags + " avx512f")
    newer = dict(here, jax=here["jax"] + ".1")
    folders = {compile_cache.default_dir(i) for i in (here, other, newer)}
    assert len(folders) == 3 and all(f.parent == tmp_path for f in folders)
    assert compile_cache.default_dir(dict(here)) == compile_cache.default_dir(here)


def test_the_switch_and_the_bound(monkeypatch, tmp_path):
    for value in ("0", "off", " OFF ", "no", "false", "disable"):
        monkeypatch.setenv("JAXGEAR_CACHE", value)
        assert compile_cache.disabled(), value
    for value in ("1", "on", "yes", ""):
        monkeypatch.setenv("JAXGEAR_CACHE", value)
        assert not compile_cache.disabled(), value
    for i, age in enumerate([300, 200, 100, 0]):  # four entries of 1 kB, the first the least recently used
        entry = tmp_path / f"k{i}-cache"
        entry.write_bytes(b"x" * 1000)
        (tmp_path / f"k{i}-atime").write_bytes(b"t")
        os.utime(entry, (1e9 - age, 1e9 - age))
    assert compile_cache.trim(tmp_path, max_bytes=4000) == 4000  # within the bound: nothing deleted
    assert compile_cache.trim(tmp_path, max_bytes=3000) == 2000  # down to 80 %: the two oldest go
    assert sorted(p.name for p in tmp_path.glob("*-cache")) == ["k2-cache", "k3-cache"]
    assert not (tmp_path / "k0-atime").exists()


@pytest.fixture(autouse=True)
def _no_user_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))  # nothing here may write to the user's own cache
