"""Start-up: `jaxgear --version`, `--help` and a usage mistake answer without loading JAX; importing jaxgear
loads nothing heavy and still makes every JAX array float64 (docs/performance.md, start-up)."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("jax", "equinox", "diffrax", "xarray", "matplotlib", "scipy", "zarr", "jaxgear.models", "jaxgear.params")

# Each argv goes through the command line's own entry point in a fresh process; the process says how it exited
# and which heavy modules it had loaded by then.
_PROBE = """
import contextlib, io, json, sys
from jaxgear.cli import main
argv = json.loads(sys.argv[1])
err = io.StringIO()
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
    code = main(argv)
print(json.dumps({"code": code, "stderr": err.getvalue(), "loaded": [m for m in json.loads(sys.argv[2]) if m in sys.modules]}))
"""


def _answer(argv: list[str], tmp_path) -> dict:
    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv), json.dumps(HEAVY)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_version_help_and_usage_mistakes_answer_without_jax(tmp_path):
    cases = {
        ("--version",): 0,
        ("--help",): 0,
        ("simulate", "--help"): 0,
        ("map", "--help"): 0,
        ("simulate", "--rpmm", "3000", "--out", "a.nc"): 2,  # an unknown option
        ("simulate", "--rpm", "fast", "--out", "a.nc"): 2,  # not a number
        ("simulate", "--rpm", "3000", "--rpm", "4000", "--out", "a.nc"): 2,  # given twice
        ("--wait-timeout", "5", "simulate", "--out", "a.nc"): 2,  # a distributed option without a distributed run
        ("no-such-command",): 2,
    }
    for argv, code in cases.items():
        answer = _answer(list(argv), tmp_path)
        assert answer["code"] == code, (argv, answer)
        assert answer["loaded"] == [], (argv, answer["loaded"])
        if code == 2:
            assert answer["stderr"].count("\n") == 1 and answer["stderr"].startswith("error: "), answer["stderr"]
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_command_that_computes_places_its_work_first(tmp_path):
    # the placement (`--devices`) is made when the command starts: a wrong count is refused in one line, and a
    # command that passes its door computes on the devices asked for
    answer = _answer(["--devices", "0", "params", "--model", "gear_pair"], tmp_path)
    assert answer["code"] == 2 and "--devices 0 is not allowed" in answer["stderr"], answer
    probe = _PROBE.replace("print(json.dumps(", "import jax; print(json.dumps({'devices': len(jax.devices())} | ")
    done = subprocess.run([sys.executable, "-c", probe, json.dumps(["--devices", "3", "params", "--model", "gear_pair"]),
                           json.dumps(HEAVY)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    answer = json.loads(done.stdout)
    assert answer["code"] == 0 and answer["devices"] == 3, answer


def test_importing_jaxgear_loads_no_jax_and_every_array_is_float64():
    code = ("import sys, jaxgear; heavy = [m for m in %r if m in sys.modules]; "
            "import jax.numpy as jnp; print(heavy, jnp.ones(1).dtype, jnp.arange(3.0).dtype)" % (HEAVY,))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["[]", "float64", "float64"], done.stdout + done.stderr
    # JAX imported first: jaxgear switches its config
    code = "import jax, jaxgear, jax.numpy as jnp; print(jnp.ones(1).dtype, jaxgear.TwoSpeed.__name__)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["float64", "TwoSpeed"], done.stdout + done.stderr
    # in this process only: a child that does not import jaxgear keeps JAX's default, the environment untouched
    code = ("import os, subprocess, sys, jaxgear; child = 'import jax.numpy as j; print(j.ones(1).dtype)'; "
            "print(subprocess.run([sys.executable, '-c', child], capture_output=True, text=True).stdout.strip(), "
            "os.environ.get('JAX_ENABLE_X64'))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"})
    assert done.stdout.split() == ["float32", "None"], done.stdout + done.stderr


def test_the_front_door_names_load_on_first_use():
    code = ("import jaxgear; wrong = [n for n in jaxgear.__all__ if getattr(jaxgear, n).__name__ != n]; "
            "print(len(jaxgear.__all__), wrong, jaxgear.placement.configure.__module__, jaxgear.io.write_netcdf.__name__, "
            "jaxgear.studies.sweep.__name__, jaxgear.io.netcdf.__name__, jaxgear.placement.memory.__name__, "
            "[n for p in (jaxgear.io, jaxgear.placement) for n in p.__all__ if n not in dir(p)])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["20", "[]", "jaxgear.placement.devices", "write_netcdf", "jaxgear.studies.sweep",
                                   "jaxgear.io.netcdf", "jaxgear.placement.memory", "[]"], done.stdout + done.stderr
    done = subprocess.run([sys.executable, "-c", "import jaxgear; jaxgear.no_such_name"], capture_output=True,
                          text=True, timeout=120)
    assert "module 'jaxgear' has no attribute 'no_such_name'" in done.stderr
