"""Placement: sharded equals unsharded, and two processes (jax.distributed on localhost) equal one.

Each run is its own `jaxgear` process, so that the device count and the distributed runtime
are chosen before JAX starts, exactly as a user's command line does.
"""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

SWEEP = ["bifurcation", "--gear", "2", "--rpm", "2000:3500:6", "--sweep", "both", "--lyapunov",
         "--transient-periods", "30", "--periods", "20"]
INDEPENDENT = ["bifurcation", "--gear", "2", "--rpm", "2000:9000:40", "--lyapunov",
               "--transient-periods", "30", "--periods", "20"]
MAP = ["map", "--gear", "2", "--rpm", "2000:3500:3", "--param", "bearing_stiffness", "--values", "1e7:1e9:4:log",
       "--transient-periods", "30", "--periods", "20", "--chunk", "2"]
SENSITIVITY = ["sensitivity", "--gear", "2", "--rpm", "2000:3000:4", "--params", "bearing_stiffness,mesh_damping_ratio",
               "--transient-periods", "30", "--periods", "20"]
FIELDS = ("Xm2", "Xm2_dot", "Xm0", "ppv_Xm2", "rms_Xm0", "mle")


def _jaxgear(*args):
    cmd = [sys.executable, "-m", "jaxgear.cli", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, JAX_PLATFORMS="cpu"))


def _finish(proc, timeout=300):
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-2000:]
    return out


def _load(path):
    if str(path).endswith(".json"):
        return json.loads(open(path).read())
    with xr.open_dataset(path) as ds:
        return ds.load()


def _free_port():
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _distributed(args, out, n=2):
    port = _free_port()
    procs = [_jaxgear("--devices", "1", "--coordinator", f"localhost:{port}", "--num-processes", str(n),
                      "--process-id", str(i), *args, "--out", str(out)) for i in range(n)]
    outs = [_finish(p) for p in procs]
    assert "wrote" in outs[0] and "wrote" not in outs[1]  # process 0 reports and writes, the others compute
    return _load(out)


def _single(args, out, devices):
    _finish(_jaxgear("--devices", str(devices), *args, "--out", str(out)))
    return _load(out)


def _equal(two, one):
    assert two.attrs["n_points"] == one.attrs["n_points"] > 0
    for name in FIELDS:
        np.testing.assert_array_equal(two[name].values, one[name].values, err_msg=name)
    assert (two["regime"].values == one["regime"].values).all()


def _close_where_regular(two, one):
    regular = np.asarray(one["mle"].values < 0) & np.asarray(two["mle"].values < 0)
    assert regular.sum() >= 6
    for name in FIELDS:
        a, b = two[name].values, one[name].values
        mask = regular if a.ndim == regular.ndim else regular[..., None]
        mask = np.broadcast_to(mask, a.shape)
        scale = max(1.0, float(np.nanmax(np.abs(b[mask]))))
        assert np.nanmax(np.abs(a[mask] - b[mask])) <= 1e-12 * scale, name


@pytest.mark.parametrize("args", [SWEEP, INDEPENDENT], ids=["continuation", "independent"])
@pytest.mark.slow
def test_two_processes_equal_one_process_and_sharded_equals_unsharded(tmp_path, args):
    """2 processes x 1 device compute exactly what 1 process x 2 devices does (the same layout); 1 device
    against 2 (other batch layouts): the same numbers to 1e-12 where the motion is regular. One run of
    2 devices serves both comparisons."""
    on_two_devices = _single(args, tmp_path / "two_devices.nc", 2)
    _equal(_distributed(args, tmp_path / "two_processes.nc"), on_two_devices)
    _close_where_regular(on_two_devices, _single(args, tmp_path / "one_device.nc", 1))


@pytest.mark.slow
def test_two_processes_equal_one_process_on_a_chunked_map(tmp_path):
    """The same for `jaxgear map`, chunk by chunk through its store."""
    _equal(_distributed(MAP, tmp_path / "two.nc"), _single(MAP, tmp_path / "one.nc", 2))


@pytest.mark.slow
def test_placement_mistakes_are_one_line_errors():
    for args, word in ((["--devices", "0", "params"], "--devices"),
                       (["--coordinator", "localhost:1", "params"], "go together"),
                       (["--coordinator", "localhost:1", "--num-processes", "2", "--process-id", "5", "params"],
                        "--process-id")):
        proc = subprocess.run([sys.executable, "-m", "jaxgear.cli", *args], capture_output=True, text=True)
        assert proc.returncode == 2 and word in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.slow
def test_gradient_band_across_two_processes_equals_one_process(tmp_path):
    two = _distributed(SENSITIVITY, tmp_path / "two.json")
    one = _single(SENSITIVITY, tmp_path / "one.json", 2)
    assert set(two["parameters"]) == {"bearing_stiffness", "mesh_damping_ratio"}
    assert two["value"] == one["value"] and two["parameters"] == one["parameters"]


WIDE = """
import jax, numpy as np, jaxgear
from jaxgear import bifurcation
jaxgear.placement.configure()
assert len(jax.devices()) == 2
s = np.geomspace(1e6, 1e9, 32)
a = bifurcation(gear=2, rpm=np.linspace(6000, 15000, 16), param="bearing_stiffness", values=s, transient=20, periods=10)
b = bifurcation(gear=2, rpm=np.linspace(6000, 9000, 8), param="bearing_stiffness", values=s, sweep="both",
                transient=20, periods=10)
print(a.attrs["n_points"], b.attrs["n_points"])
"""


@pytest.mark.slow
def test_wide_batches_on_two_devices_finish():
    """A 2-D map over bearing stiffness in 32-lane batches, independent and as continuation lanes, on 2 devices.

    With the static equilibrium solved by LAPACK (batched over the swept stiffness), both sweeps
    deadlocked XLA's CPU runtime every time (all threads idle, no error); `integrate.linalg`
    removed the LAPACK batch. A hang here fails on the timeout instead of stalling CI.
    """
    done = subprocess.run([sys.executable, "-c", WIDE], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, JAXGEAR_DEVICES="2", JAX_PLATFORMS="cpu"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["512", "512"]
