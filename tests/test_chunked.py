"""Long maps in chunks: a run killed with SIGKILL and resumed equals an uninterrupted one exactly."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from jaxgear.cli import main

ARGS = ["map", "--gear", "2", "--rpm", "3000:9000:4", "--param", "bearing_stiffness", "--values", "1e6:1e9:6:log",
        "--periods", "34", "--transient-periods", "60", "--chunk", "1"]


def _recorded(store):
    """How many chunks the store's own metadata records as finished (0 before it exists)."""
    try:
        return len(json.loads((store / ".zattrs").read_text())["jaxgear_store"]["chunks"])
    except (OSError, ValueError, KeyError):
        return 0


def _load(path):
    with xr.open_dataset(path) as ds:
        return ds.load()


@pytest.mark.slow
def test_killed_and_resumed_map_equals_an_uninterrupted_one(tmp_path, capsys):
    killed = tmp_path / "killed.nc"
    store = tmp_path / "killed.nc.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "jaxgear.cli", *ARGS, "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
    deadline = time.time() + 240
    while _recorded(store) < 2:  # two chunks stored, the third in flight
        assert proc.poll() is None and time.time() < deadline, "the chunked run ended or stalled"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not killed.exists() and store.exists()
    # without --resume the interrupted store is not silently overwritten
    assert main([*ARGS, "--out", str(killed)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*ARGS, "--out", str(killed), "--resume"]) == 0
    assert "already stored" in capsys.readouterr().err  # the one-line summary without a terminal
    assert not store.exists()
    whole = tmp_path / "whole.nc"
    assert main([*ARGS, "--out", str(whole)]) == 0
    a, b = _load(killed), _load(whole)
    assert a.sizes["bearing_stiffness"] == 6 and a.attrs["n_points"] == 24
    for name in ("mle", "ppv_Xm2", "rms_Xm0", "Xm2"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert list(a["regime"].values.ravel()) == list(b["regime"].values.ravel())


def test_a_store_with_other_settings_is_refused(tmp_path, capsys):
    import zarr

    out = tmp_path / "m.nc"
    store = tmp_path / "m.nc.zarr"
    zarr.open_group(str(store), mode="w", zarr_format=2).attrs["jaxgear_store"] = {"key": "something else"}
    assert main([*ARGS, "--out", str(out), "--resume"]) == 2
    assert "other settings" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_ctrl_c_says_where_the_finished_chunks_are(tmp_path):
    out = tmp_path / "m.nc"
    store = tmp_path / "m.nc.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "jaxgear.cli", *ARGS, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    deadline = time.time() + 240
    while _recorded(store) < 1:
        assert proc.poll() is None and time.time() < deadline, "the chunked run ended or stalled"
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130 and err.count("\n") == 1, err
    assert f"the finished chunks stay in {store}: --resume continues the map" in err
    assert _recorded(store) >= 1 and not out.exists()
