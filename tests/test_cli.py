"""The command line: a short simulation end to end, and one-line errors for user mistakes."""

import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from jaxgear.cli import main

SHORT = ["--transient-periods", "20", "--periods", "34", "--steps", "256"]


@pytest.mark.slow
def test_simulate_writes_dataset_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "run.nc", tmp_path / "run.png"
    code = main(["simulate", "--gear", "2", "--rpm", "4246", *SHORT, "--set", "bearing_stiffness=5e7",
                 "--out", str(out), "--plot", str(fig)])
    assert code == 0
    ds = xr.open_dataset(out)
    for name in ("ppv_Xm2", "rms_Xm2", "ppv_Xm0", "rms_Xm0", "Xm2", "Xm0", "poincare_Xm2", "spectrum_Xm2", "q"):
        assert name in ds, name
    assert ds.sizes["period"] == 34 and ds.sizes["time"] == 34 * 32
    assert ds.attrs["param_bearing_stiffness"] == 5e7 and ds.attrs["gear"] == 2 and ds.attrs["status"] == "ok"
    X = ds["Xm2"].values
    # PPV and RMS are taken over every step; the series holds 32 samples per period of them
    assert X.max() - X.min() <= float(ds["ppv_Xm2"]) <= 1.01 * (X.max() - X.min())
    np.testing.assert_allclose(float(ds["rms_Xm2"]), np.sqrt(np.mean(X**2)), rtol=1e-3)
    np.testing.assert_array_equal(ds["poincare_Xm2"].values, X[::32])
    assert fig.stat().st_size > 10_000
    assert "Xm2: PPV" in capsys.readouterr().out


def test_first_gear_names_its_mesh_xm1(tmp_path):
    out = tmp_path / "g1.nc"
    assert main(["simulate", "--gear", "1", "--rpm", "10000", *SHORT[:4], "--steps", "128", "--out", str(out)]) == 0
    ds = xr.open_dataset(out)
    assert "ppv_Xm1" in ds and "ppv_Xm2" not in ds


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--gear", "3", "--rpm", "4000", "--out", "x.nc"], "gear = 3 does not exist: must be 1 or 2"),
        (["simulate", "--rpm", "-4000", "--out", "x.nc"], "rpm = -4000.0 is not allowed"),
        (["simulate", "--rpm", "nan", "--out", "x.nc"], "rpm = nan is not allowed"),
        (["simulate", "--rpm", "4000", "--set", "backlash=-1e-6", "--out", "x.nc"], "backlash = -1e-06 m is not allowed: must be > 0"),
        (["simulate", "--rpm", "4000", "--set", "tvms_ratio", "--out", "x.nc"], "is not of the form name=value"),
        (["simulate", "--rpm", "4000", "--set", "bering_stiffness=1", "--out", "x.nc"], "did you mean 'bearing_stiffness'"),
        (["simulate", "--rpm", "4000", "--config", "missing.toml", "--out", "x.nc"], "config file 'missing.toml' not found"),
        (["simulate", "--rpm", "fast", "--out", "x.nc"], "Invalid value for '--rpm'"),
        (["simulate", "--rpm", "4000"], "Missing option '--out'"),
        (["simulate", "--rpm", "4000", "--solver", "euler9", "--out", "x.nc"], "solver = 'euler9' is not available"),
        (["simulate", "--rpm", "4000", "--steps", "100", "--out", "x.nc"], "must be a positive multiple of samples_per_period"),
        (["simulate", "--rpm", "4000", "--out", "x.nc", "--plot", "x.bmp"], "unknown image type"),
        (["params", "--set", "motor_inertia=0"], "motor_inertia = 0.0 kg m^2 is not allowed"),
        (["bifurcation", "--rpm", "3000:3600:3", "--settle", "maybe", "--out", "x.nc"], "--settle maybe is not allowed"),
        (["bifurcation", "--rpm", "3000:3600:3", "--chain", "sequential", "--out", "x.nc"],
         "--chain is for continuation sweeps"),
        (["bifurcation", "--rpm", "3000:3600:3", "--sweep", "both", "--chunks", "2", "--overlap", "0", "--out", "x.nc"],
         "--overlap 0 leaves the seams of a chunked continuation unchecked"),
    ],
)
def test_user_mistakes_give_one_line(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_config_file(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[parameters]\nste_amplitude = 'lots'\n")
    assert main(["params", "--config", str(cfg)]) == 2
    assert "ste_amplitude = 'lots' is not a number (m)" in capsys.readouterr().err


def test_params_lists_every_field_with_units(capsys, tmp_path):
    assert main(["params", "--toml", str(tmp_path / "p.toml")]) == 0
    text = capsys.readouterr().out
    assert "bearing_stiffness" in text and "N/m" in text and "3.5e+07" in text
    assert (tmp_path / "p.toml").exists()


@pytest.mark.slow
def test_diverged_run_is_kept_and_flagged(tmp_path):
    out = tmp_path / "div.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "jaxgear.cli", "simulate", "--rpm", "3000", "--steps", "32", "--periods", "10",
         "--transient-periods", "10", "--out", str(out)], capture_output=True, text=True,
    )
    assert proc.returncode == 3
    assert proc.stderr.count("\n") == 1 and "diverged" in proc.stderr
    ds = xr.open_dataset(out)
    assert ds.attrs["status"] == "diverged" and int(ds["status"]) == 1 and np.isnan(float(ds["ppv_Xm2"]))


@pytest.mark.slow
def test_bifurcation_command_writes_dataset_and_figure(tmp_path, capsys):
    out, fig = tmp_path / "bif.nc", tmp_path / "bif.png"
    code = main(["bifurcation", "--gear", "2", "--rpm", "3000:3600:3", "--sweep", "both", "--transient-periods", "40",
                 "--periods", "34", "--out", str(out), "--plot", str(fig)])
    assert code == 0
    ds = xr.open_dataset(out)
    assert ds["Xm2"].dims == ("direction", "rpm", "sample") and ds.sizes["sample"] == 34
    assert list(ds["direction"].values) == ["forward", "backward"]
    for name in ("ppv_Xm2", "rms_Xm2", "ppv_Xm0", "rms_Xm0", "regime", "status"):
        assert name in ds
    assert fig.stat().st_size > 10_000
    assert "6 points (both)" in capsys.readouterr().out


def test_bifurcation_over_a_parameter_and_the_gear_pair(tmp_path):
    out = tmp_path / "tvms.nc"
    assert main(["bifurcation", "--rpm", "11100", "--param", "tvms_ratio", "--values", "5:20:3", "--transient-periods",
                 "30", "--periods", "34", "--out", str(out)]) == 0
    ds = xr.open_dataset(out)
    assert ds["ppv_Xm2"].dims == ("tvms_ratio", "rpm")
    np.testing.assert_allclose(ds["tvms_ratio"].values, [5.0, 12.5, 20.0])
    gp = tmp_path / "gp.nc"
    assert main(["bifurcation", "--model", "gear_pair", "--param", "frequency", "--values", "0.5:1.5:5", "--sweep",
                 "forward", "--set", "damping_ratio=0.1", "--out", str(gp)]) == 0
    ds = xr.open_dataset(gp)
    assert ds["ppv_X"].dims == ("frequency",) and ds.attrs["param_damping_ratio"] == 0.1


def test_failed_points_are_written_and_exit_3(tmp_path, capsys):
    """Issue 14: a batch with diverged points writes its result and exits 3 (it exited 0 unless --strict)."""
    args = ["bifurcation", "--rpm", "3000:12000:2", "--steps", "48", "--transient-periods", "20", "--periods", "10",
            "--out", str(tmp_path / "f.nc")]
    assert main(args) == 3
    assert "1 of 2 points diverged" in capsys.readouterr().err and (tmp_path / "f.nc").exists()
    assert main(args + ["--strict", "--overwrite"]) == 3


@pytest.mark.parametrize(
    "args, message",
    [
        (["bifurcation", "--rpm", "1000:2000", "--out", "x.nc"], "is not a value or a range A:B:N"),
        (["bifurcation", "--rpm", "1000:2000:0", "--out", "x.nc"], "is not a value or a range"),
        (["bifurcation", "--rpm", "3000", "--param", "tvms_ratio", "--values", "-1:5:3:log", "--out", "x.nc"],
         "log-spaced axis needs positive end points"),
        (["bifurcation", "--rpm", "3000", "--sweep", "up", "--out", "x.nc"], "is not a sweep mode"),
        (["bifurcation", "--model", "gearpair", "--param", "frequency", "--values", "1", "--out", "x.nc"],
         "model = 'gearpair' does not exist"),
        (["bifurcation", "--model", "gear_pair", "--rpm", "3000", "--out", "x.nc"], "has no input speed"),
        (["bifurcation", "--rpm", "3000", "--param", "backlash", "--values", "0:1e-4:3", "--out", "x.nc"],
         "backlash = array[3] m is not allowed: must be > 0"),
    ],
)
def test_bifurcation_mistakes_give_one_line(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.slow
def test_lyapunov_and_map_commands(tmp_path):
    out, fig = tmp_path / "mle.nc", tmp_path / "mle.png"
    assert main(["lyapunov", "--gear", "2", "--rpm", "3000:8000:2", "--transient-periods", "100", "--periods", "100",
                 "--out", str(out), "--plot", str(fig)]) == 0
    ds = xr.open_dataset(out)
    assert ds["mle"].dims == ("rpm",) and ds["mle"].attrs["units"] == "1/s"
    assert ds["mle"].values[0] < 0 < ds["mle"].values[1]
    np.testing.assert_allclose(ds["mle_per_period"].values, ds["mle"].values * 60 / (86 * ds["rpm"].values))
    assert fig.exists()
    out, fig = tmp_path / "map.nc", tmp_path / "map.png"
    assert main(["map", "--rpm", "3000:8000:2", "--param", "bearing_stiffness", "--values", "1e7:1e8:2:log",
                 "--transient-periods", "60", "--periods", "60", "--out", str(out), "--plot", str(fig)]) == 0
    ds = xr.open_dataset(out)
    assert ds["mle"].dims == ("bearing_stiffness", "rpm")
    assert fig.stat().st_size > 10_000


def test_chaotic_fraction_of_a_band():
    from jaxgear.analysis.chaos import chaotic_fraction

    regime = np.array([["periodic-34", "chaotic", "chaotic", "periodic-34"], ["chaotic"] * 4])
    ds = xr.Dataset({"regime": (("k", "rpm"), regime)}, coords={"rpm": [1000.0, 2000.0, 3000.0, 4000.0], "k": [1.0, 2.0]},
                    attrs={"param": "k"})
    frac = chaotic_fraction(ds, (1500.0, 4000.0))
    np.testing.assert_allclose(frac["chaotic_fraction"].values, [2 / 3, 1.0])
    np.testing.assert_array_equal(frac["first_chaotic_rpm"].values, [2000.0, 2000.0])
    np.testing.assert_array_equal(frac["last_chaotic_rpm"].values, [3000.0, 4000.0])
