"""The Kahraman-Singh gear pair through simulate and sensitivity, against its closed forms; shared mesh pieces."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jaxgear import GearPair, simulate
from jaxgear.cli import main
from jaxgear.io import simulation_dataset
from jaxgear.models import gear_pair, twospeed
from jaxgear.models.gear_pair import GearPairParams, non_impact_amplitude
from jaxgear.params import Params
from jaxgear.physics import mesh
from jaxgear.studies import objectives
from jaxgear.studies.sensitivity import sensitivity
from jaxgear.studies.sweep import bifurcation


def simulate_pair(p):
    return simulation_dataset(simulate(GearPair(p)))

LINEAR = GearPairParams(damping_ratio=0.05, mean_force=0.5, force_amplitude=0.1, frequency=0.5)  # never separates


def test_simulation_is_the_closed_form_non_impact_response():
    ds = simulate_pair(LINEAR)
    A = non_impact_amplitude(LINEAR)
    X = ds["X"].values
    assert X.min() > 1.0  # in contact throughout
    assert np.mean(X) == pytest.approx(1.0 + LINEAR.mean_force, rel=1e-6)  # mean 1 + F_m
    # amplitude F_a / sqrt((1-W^2)^2 + (2 zeta W)^2); PPV from each step's Hermite extrema (the 128 step
    # points alone would miss the crest by up to 1 - cos(pi/128) = 3e-4; measured 3.5e-7, the finite
    # record's decaying transient); the RMS of a sinusoid on a uniform grid is exact
    assert float(ds["ppv_X"]) / 2 == pytest.approx(A, rel=1e-5)
    assert float(ds["rms_ac_X"]) == pytest.approx(A / np.sqrt(2), rel=1e-4)


def test_simulation_equals_the_sweep_engine():
    ds = simulate_pair(LINEAR)
    sw = bifurcation(GearPair(LINEAR), param="frequency", values=[0.5], sweep="independent", settle=False)
    assert float(sw["ppv_X"].values[0]) == pytest.approx(float(ds["ppv_X"]), rel=1e-12)
    model = GearPair(LINEAR)
    (J,), (ok,), _ = objectives.band_values(model, objectives.make_band(model), "ppv_X")
    assert ok and J == pytest.approx(float(ds["ppv_X"]), rel=1e-12)


@pytest.mark.slow
def test_sensitivities_are_the_closed_form_derivatives():
    """d ln A / d ln p of A = F_a / sqrt(D), D = (1 - W^2)^2 + (2 zeta W)^2, for rms_ac_X = A / sqrt 2."""
    res = sensitivity(GearPair(LINEAR), objective="rms_ac_X", mode="reverse")
    assert res.trusted and res.regimes == ["periodic-1"]
    z, W = LINEAR.damping_ratio, LINEAR.frequency
    D = (1 - W**2) ** 2 + (2 * z * W) ** 2
    expected = dict(force_amplitude=1.0, damping_ratio=-((2 * z * W) ** 2) / D,
                    frequency=-W / (2 * D) * (-4 * W * (1 - W**2) + 8 * z**2 * W), mean_force=0.0)
    for name, value in expected.items():
        assert res.parameters[name]["log_sensitivity"] == pytest.approx(value, abs=1e-5), name
    fwd = sensitivity(GearPair(LINEAR), objective="rms_ac_X", parameters=["frequency"], mode="forward")
    assert fwd.parameters["frequency"]["gradient"] == pytest.approx(res.parameters["frequency"]["gradient"], rel=1e-9)


def test_jump_between_branches_is_found_both_ways():
    """Softening backlash: the forward sweep stays on the non-impact branch past resonance, the backward one on the
    impacting branch, so the two disagree in a band below 1 and agree (non-impact) far from it."""
    p = GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02)
    W = np.linspace(0.6, 1.2, 25)
    ds = bifurcation(GearPair(p), param="frequency", values=W, sweep="both")
    fwd, bwd = ds["ppv_X"].isel(direction=0).values, ds["ppv_X"].isel(direction=1).values
    differ = np.abs(fwd - bwd) > 0.05
    assert differ.any() and not differ[0] and not differ[-1]
    lin = 2 * non_impact_amplitude(p, W)
    far = (W < 0.7) | (W > 1.15)
    np.testing.assert_allclose(fwd[far], lin[far], rtol=2e-2)


@settings(max_examples=50)
@given(st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(0.5, 1.5))
def test_one_and_twenty_dof_models_share_the_mesh_force(X, V, k_rel):
    """The same dead zone, stiffness and damping laws: F_20 / (k0 s) = k/k0 f(X) + 2 zeta X' with X' = xdot/(s w_n)."""
    p = Params(gate_damping=False)
    m = twospeed.assemble(p, 2, 3000.0)
    s, k0, c = m.backlash, m.mesh_stiffness[0], m.mesh_damping[0]
    w_n = m.omega_c  # sqrt(k0 / m_e): c = 2 zeta sqrt(k0 m_e) = 2 zeta k0 / w_n
    F20 = mesh.mesh_force(X * s, V * s * w_n, k_rel * k0, c, s)
    pair = gear_pair.assemble(GearPairParams(damping_ratio=float(p.mesh_damping_ratio)))
    F1 = mesh.mesh_force(X, V, k_rel, 2.0 * pair.damping_ratio, 1.0)
    assert float(F20 / (k0 * s)) == pytest.approx(float(F1), rel=1e-10, abs=1e-12)
    # and the pair's vector field uses exactly that force
    y = np.array([X, V])
    acc = gear_pair.vector_field(0.0, y, gear_pair.assemble(GearPairParams(force_amplitude=0.0,
                                                                           damping_ratio=float(p.mesh_damping_ratio))))
    assert float(acc[1]) == pytest.approx(0.1 - float(mesh.mesh_force(X, V, 1.0, 2 * float(p.mesh_damping_ratio), 1.0)),
                                          abs=1e-12)


def test_cli_pair_simulate_and_sensitivity(tmp_path, capsys):
    assert main(["simulate", "--model", "gear_pair", "--set", "frequency=0.5", "--set", "mean_force=0.5",
                 "--objective", "rms_ac_X", "--out", str(tmp_path / "p.nc"), "--plot", str(tmp_path / "p.png")]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if "rms_ac_X =" in line][0]
    assert main(["sensitivity", "--model", "gear_pair", "--objective", "rms_ac_X", "--set", "frequency=0.5",
                 "--set", "mean_force=0.5", "--out", str(tmp_path / "s.json")]) == 0
    import json

    data = json.loads((tmp_path / "s.json").read_text())
    assert data["value"] == pytest.approx(float(printed.split("=", 1)[1].split()[0]), rel=1e-12)
    assert main(["sensitivity", "--model", "gear_pair", "--objective", "rms_Xm2x", "--out", str(tmp_path / "b.json")]) == 2
    assert "not available for gear_pair" in capsys.readouterr().err


def test_ensemble_slope_of_the_pair_agrees_with_its_tangent():
    """The ensemble method runs on any model: at the pair's linear point it is the tangent slope."""
    tan = sensitivity(GearPair(LINEAR), objective="rms_X", parameters=["mean_force"], check=False)
    ens = sensitivity(GearPair(LINEAR), objective="rms_X", parameters=["mean_force"], method="ensemble", members=3,
                      step=0.02, check=False)
    a, b = tan.parameters["mean_force"]["gradient"], ens.parameters["mean_force"]
    assert ens.method == "ensemble" and b["gradient"] == pytest.approx(a, rel=2e-3, abs=3 * b["stderr"])


def test_cli_pair_lyapunov_map_and_optimise(tmp_path, capsys):
    """--model gear_pair in every command that takes a model (simulate, bifurcation, sensitivity above)."""
    import xarray as xr

    quick = ["--transient-periods", "100", "--periods", "64"]
    assert main(["lyapunov", "--model", "gear_pair", "--param", "frequency", "--values", "0.6:1.3:3", *quick,
                 "--out", str(tmp_path / "l.nc")]) == 0
    with xr.open_dataset(tmp_path / "l.nc") as ds:
        assert ds["mle"].dims == ("frequency",) and ds["mle"].attrs["units"] == "1/tau"
        assert float(ds["mle"][0]) < 0  # the linear branch at W = 0.6 decays at -zeta
    assert main(["map", "--model", "gear_pair", "--param", "frequency", "--values", "0.6:1.3:4", "--chunk", "2",
                 *quick, "--out", str(tmp_path / "m.nc"), "--plot", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").exists()
    out = tmp_path / "o.json"
    assert main(["optimise", "--model", "gear_pair", "--set", "frequency=0.5", "--set", "mean_force=0.5",
                 "--param", "damping_ratio", "--bounds", "0.02:0.2", "--objective", "rms_ac_X", "--max-evaluations",
                 "4", *quick, "--out", str(out)]) == 0
    import json

    data = json.loads(out.read_text())
    assert data["model"] == "gear_pair" and data["final"]["objective"] <= data["initial"]["objective"]
    assert main(["bifurcation", "--model", "gear_pair", "--rpm", "3000", "--param", "frequency", "--values", "1",
                 "--out", str(tmp_path / "x.nc")]) == 2
    assert "has no input speed" in capsys.readouterr().err
