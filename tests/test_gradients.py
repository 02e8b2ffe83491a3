"""Objectives, their gradients (reverse and forward mode), the chaos guard, the ensemble slope and the optimiser.

Short records keep the suite fast; the gradient is that of the computed objective, so central
finite differences of the same program must agree whatever the record length.
"""

import json
import math

import jax
import numpy as np
import pytest

from jaxgear import TwoSpeed
from jaxgear.cli import main
from jaxgear.params import ParameterError, Params
from jaxgear.studies import objectives
from jaxgear.studies.optimise import optimise, parse_bounds
from jaxgear.studies.sensitivity import sensitivity
from jaxgear.studies.simulation import simulate

RPM = 3000.0  # 2nd gear: periodic-34, MLE about -110 1/s
SHORT = dict(transient=120, periods=34)
FIVE = ("bearing_stiffness", "mesh_damping_ratio", "backlash", "mesh_stiffness_2", "motor_torque")


@pytest.fixture(scope="module")
def sim():
    return simulate(Params(), gear=2, rpm=RPM, transient=SHORT["transient"], periods=SHORT["periods"])


@pytest.mark.parametrize("name", ["rms_Xm2", "ppv_Xm0", "rms_ac_Xm2", "rms_acc_y_p0", "rms_acc_z", "rms_acc"])
def test_objective_is_what_simulate_reports(sim, name):
    band = objectives.make_band(TwoSpeed(Params(), 2), [RPM], **SHORT)
    v, ok, _ = objectives.band_values(TwoSpeed(Params(), 2), band, name)
    assert ok.all()
    assert v[0] == pytest.approx(sim.objective(name), rel=1e-12)


def test_objective_names_and_errors():
    names = TwoSpeed(gear=1).objective_names()
    assert "rms_Xm1" in names and "ppv_Xm0" in names and "rms_acc_y_g0" in names
    with pytest.raises(ParameterError, match="not available in gear 2"):
        TwoSpeed(gear=2).check_objective("rms_Xm1")
    with pytest.raises(ParameterError, match="cannot be differentiated"):
        sensitivity(rpm=RPM, parameters=["pinion_teeth_2"], **SHORT)
    with pytest.raises(ParameterError, match="method"):
        sensitivity(rpm=RPM, method="adjoint", **SHORT)


def _central_differences(params, band, name, names, rel):
    """Central differences of the objective for each parameter at relative steps `rel`, in one lanes call."""
    base = {n: float(getattr(params, n)) for n in names}
    lanes = {n: [] for n in names}
    for n in names:
        for r in rel:
            for sign in (1, -1):
                for m in names:
                    lanes[m].append(base[m] * (1 + sign * r) if m == n else base[m])
    v, ok, _ = objectives.band_values(TwoSpeed(params, 2), band, name, {n: np.array(a) for n, a in lanes.items()},
                                      mode="lanes")
    assert ok.all()
    v = v[0].reshape(len(names), len(rel), 2)
    return {n: (v[i, :, 0] - v[i, :, 1]) / (2 * np.array(rel) * base[n]) for i, n in enumerate(names)}


# Five parameters each objective depends on (an acceleration in permanent contact does not feel
# the backlash: its gradient is ~1e-9 of J/s and only round-off is left to compare).
ACC_FIVE = ("bearing_stiffness", "mesh_damping_ratio", "mesh_stiffness_2", "ste_amplitude", "bearing_damping")


@pytest.mark.parametrize("name, names", [("rms_Xm2", FIVE), ("ppv_Xm2", FIVE), ("rms_ac_Xm0", FIVE),
                                         ("rms_acc_y_p", ACC_FIVE), ("rms_acc", ACC_FIVE)])
@pytest.mark.slow
def test_gradient_matches_central_differences(name, names):
    p = Params()
    band = objectives.make_band(TwoSpeed(p, 2), [RPM], **SHORT)
    theta = {n: float(getattr(p, n)) for n in names}
    v, _, g = objectives.band_values(TwoSpeed(p, 2), band, name, theta, mode="reverse")
    fd = _central_differences(p, band, name, names, [1e-4, 1e-5])
    for n in names:
        assert abs(g[n][0] * theta[n] / v[0]) > 1e-5, (name, n)  # a sensitivity worth checking
        err = np.min(np.abs(fd[n] / g[n][0] - 1))
        assert err < 1e-4, (name, n, g[n][0], fd[n])


@pytest.mark.slow
def test_forward_equals_reverse():
    p = TwoSpeed(Params(), 2)
    band = objectives.make_band(p, [RPM, 3400.0], **SHORT)
    theta = {n: float(getattr(p.params, n)) for n in ("bearing_stiffness", "mesh_stiffness_2")}
    v_r, _, g_r = objectives.band_values(p, band, "rms_acc", theta, mode="reverse")
    v_f, _, g_f = objectives.band_values(p, band, "rms_acc", theta, mode="forward")
    np.testing.assert_allclose(v_r, v_f, rtol=1e-13)
    for n in theta:
        np.testing.assert_allclose(g_r[n], g_f[n], rtol=1e-9)


def _backward_temp_bytes(periods, checkpoint):
    from jaxgear import integrate

    model = TwoSpeed(Params(), 2, RPM)

    def J(backlash):
        m = model.with_values({"backlash": backlash})
        args = m.prepare(m.arrays())
        mom = integrate.moments(m.vector_field, args, m.initial_state(args), 0.0, m.period(args), 256, 0, periods,
                                observe=m.output_values, max_steps=256, max_periods=periods, checkpoint=checkpoint)
        return mom.mean_square[0]

    mem = jax.jit(jax.grad(J)).lower(4e-5).compile().memory_analysis()
    if mem is None:
        pytest.skip("this backend reports no memory analysis")
    return mem.temp_size_in_bytes


@pytest.mark.slow
def test_reverse_memory_does_not_grow_with_the_record():
    """Per-period checkpoints: the backward pass stores one carry per period, not every step's residuals."""
    short, long = _backward_temp_bytes(64, True), _backward_temp_bytes(512, True)
    assert long < 1.5 * short + 1e6, (short, long)
    # the same gradient without checkpoints keeps every step: the check can tell the difference
    assert _backward_temp_bytes(512, False) > 4 * long


@pytest.mark.slow
def test_sensitivity_table_and_log_sensitivity():
    res = sensitivity(rpm=RPM, parameters=list(FIVE), check=False, mode="reverse", **SHORT)
    assert res.trusted and res.method == "reverse"
    row = res.parameters["backlash"]
    assert row["log_sensitivity"] == pytest.approx(row["gradient"] * row["value"] / res.value, rel=1e-12)
    # the table is sorted by |d ln J / d ln p|
    order = [line.split()[0] for line in res.table().splitlines()[1:]]
    mags = [abs(res.parameters[n]["log_sensitivity"]) for n in order]
    assert mags == sorted(mags, reverse=True)
    # a parameter of the idle first gear has no effect in second gear
    other = sensitivity(rpm=RPM, parameters=["mesh_stiffness_1", "backlash"], check=False, **SHORT)
    assert other.method == "forward" and other.parameters["mesh_stiffness_1"]["gradient"] == 0.0


@pytest.mark.slow
def test_chaos_withholds_the_tangent_gradient():
    res = sensitivity(rpm=8000.0, parameters=["backlash"])  # chaotic in 2nd gear, MLE ~3400 1/s
    assert res.regimes == ["chaotic"] and res.mle[0] > 1000
    assert not res.trusted and res.parameters["backlash"]["gradient"] is None
    assert "chaotic at 8000 rpm" in res.warnings[0] and "ensemble" in res.warnings[0]


@pytest.mark.slow
def test_unchecked_chaotic_gradient_is_flagged_not_returned_as_a_number():
    """Without the check, the tangent through chaos blows up; the result says so instead of printing it."""
    res = sensitivity(rpm=8000.0, parameters=["backlash"], check=False, transient=1000, periods=68)
    g = res.parameters["backlash"]
    assert (not res.trusted and g["gradient"] is None) or abs(g["log_sensitivity"]) > 1e3


@pytest.mark.slow
def test_ensemble_slope_agrees_with_the_tangent_at_a_regular_point():
    names = ["backlash", "motor_torque"]
    tan = sensitivity(rpm=RPM, parameters=names, check=False, transient=430, periods=34)
    ens = sensitivity(rpm=RPM, parameters=names, method="ensemble", members=3, step=0.02, check=False,
                      transient=430, periods=34)
    assert ens.method == "ensemble"
    for n in names:
        a, b = tan.parameters[n]["gradient"], ens.parameters[n]
        assert b["gradient"] == pytest.approx(a, rel=2e-3, abs=3 * b["stderr"])
    assert ens.value == pytest.approx(tan.value, rel=1e-4)


@pytest.mark.slow
def test_optimise_reaches_the_grid_minimum_in_fewer_evaluations():
    p = Params()
    band = objectives.make_band(TwoSpeed(p, 2), [RPM], **SHORT)
    lo, hi = 1e7, 1e9
    grid = np.geomspace(lo, hi, 17)
    v, ok, _ = objectives.band_values(TwoSpeed(p, 2), band, "rms_acc_y_p", {"bearing_stiffness": grid}, mode="lanes")
    J_grid = v[0]
    res = optimise(p, gear=2, rpm=[RPM], objective="rms_acc_y_p", bounds={"bearing_stiffness": (lo, hi)},
                   starts=5, max_evaluations=16, check=False, **SHORT)
    assert res.final["objective"] <= J_grid.min() * (1 + 1e-6)
    assert res.evaluations < len(grid)
    assert res.initial["objective"] == pytest.approx(float(np.interp(np.log(3.5e7), np.log(grid), J_grid)), rel=0.05)
    assert len(res.history) == res.evaluations and res.history[0]["values"]["bearing_stiffness"] == pytest.approx(3.5e7)


def test_optimise_refuses_bad_bounds():
    with pytest.raises(ParameterError, match="bounds for bearing_stiffness are missing"):
        optimise(rpm=[RPM], bounds={}, **SHORT)
    with pytest.raises(ParameterError, match="0 < LO < HI"):
        parse_bounds("-1:5", "bearing_stiffness")
    with pytest.raises(ParameterError, match="not LO:HI"):
        parse_bounds("1e6", "bearing_stiffness")


@pytest.mark.slow
def test_cli_sensitivity_json_matches_simulate(tmp_path, capsys):
    out = tmp_path / "sens.json"
    code = main(["sensitivity", "--rpm", "3000", "--params", "backlash,bearing_stiffness", "--no-check",
                 "--transient-periods", "120", "--periods", "34", "--out", str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["objective"] == "rms_Xm2" and set(data["parameters"]) == {"backlash", "bearing_stiffness"}
    assert set(data["parameters"]["backlash"]) >= {"value", "gradient", "log_sensitivity"}
    capsys.readouterr()
    code = main(["simulate", "--rpm", "3000", "--transient-periods", "120", "--periods", "34",
                 "--objective", "rms_Xm2", "--out", str(tmp_path / "s.nc")])
    assert code == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if "rms_Xm2 =" in line][0]
    assert float(printed.split("=", 1)[1].split()[0]) == pytest.approx(data["value"], rel=1e-12)


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["sensitivity", "--rpm", "3000", "--objective", "rms_Xm9", "--out", str(tmp_path / "a.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "objective 'rms_Xm9'" in err[0]
    assert main(["optimise", "--rpm", "3000", "--bounds", "5:1", "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "0 < LO < HI" in err[0]
    assert main(["sensitivity", "--rpm", "3000", "--set", "bearing_stiffness=-1", "--out", str(tmp_path / "b.json")]) == 2
    assert "bearing_stiffness" in capsys.readouterr().err


def test_log_sensitivity_of_zero_parameter_is_zero_not_nan():
    res = sensitivity(rpm=RPM, parameters=["tvms_phase"], check=False, **SHORT)
    row = res.parameters["tvms_phase"]
    assert row["value"] == 0.0 and row["log_sensitivity"] == 0.0 and math.isfinite(row["gradient"])


@pytest.mark.slow
def test_objective_is_what_bifurcation_reports():
    from jaxgear.studies.sweep import bifurcation

    ds = bifurcation(Params(), gear=2, rpm=[RPM, 3400.0], sweep="independent", transient=SHORT["transient"],
                     periods=SHORT["periods"])
    band = objectives.make_band(TwoSpeed(Params(), 2), [RPM, 3400.0], **SHORT)
    for name in ("rms_Xm2", "ppv_Xm0"):
        v, ok, _ = objectives.band_values(TwoSpeed(Params(), 2), band, name)
        np.testing.assert_allclose(v, ds[name].values, rtol=1e-10)


@pytest.mark.slow
def test_cli_optimise_writes_history_and_figure(tmp_path, capsys):
    out = tmp_path / "opt.json"
    code = main(["optimise", "--rpm", "3000", "--bounds", "1e7:1e9", "--objective", "rms_acc_y_p", "--starts", "3",
                 "--max-evaluations", "8", "--transient-periods", "120", "--periods", "34", "--out", str(out),
                 "--plot", str(tmp_path / "opt.png")])
    assert code == 0 and (tmp_path / "opt.png").exists()
    data = json.loads(out.read_text())
    assert data["evaluations"] == len(data["history"]) <= 8
    assert data["final"]["objective"] <= data["initial"]["objective"]
    assert [h["phase"] for h in data["history"][:3]] == ["scout"] * 3
    assert "evaluations" in capsys.readouterr().out


@pytest.mark.slow
def test_optimise_in_chaos_never_follows_a_meaningless_gradient(tmp_path, capsys):
    """The new user's question at small settings: which bearing stiffness in 1e7..1e9 N/m minimises the RMS mesh
    deflection over 6000-10000 rpm in 2nd gear. The band is chaotic there: no tangent gradient through chaos may
    reach L-BFGS-B, every evaluation says its regimes, and the result is flagged (exit 3) and no worse than the
    best scout."""
    from jaxgear.studies.optimise import ABSURD

    out = tmp_path / "opt.json"
    code = main(["optimise", "--gear", "2", "--rpm", "6000:10000:3", "--bounds", "1e7:1e9", "--objective", "rms_Xm2",
                 "--starts", "3", "--max-evaluations", "6", "--members", "3", "--transient-periods", "60",
                 "--periods", "34", "--out", str(out), "--plot", str(tmp_path / "opt.png")])
    printed = capsys.readouterr()
    assert (tmp_path / "opt.png").exists()
    data = json.loads(out.read_text())
    history = data["history"]
    assert [h["phase"] for h in history[:3]] == ["scout"] * 3 and len(history) == data["evaluations"] <= 6
    assert all(sum(h["regimes"].values()) == 3 and h["chaotic"] == h["regimes"].get("chaotic", 0) for h in history)
    searched = [h for h in history if h["phase"] == "search"]
    assert searched and any(h["chaotic"] for h in searched)
    for h in searched:
        assert h["gradient_source"] == ("ensemble" if h["chaotic"] else "tangent")
        g = h["gradient"]["bearing_stiffness"]
        assert math.isfinite(g) and abs(g * h["values"]["bearing_stiffness"] / h["objective"]) <= ABSURD
    best_scout = min(h["objective"] for h in history if h["phase"] == "scout")
    assert data["final"]["objective"] <= best_scout
    assert not data["trusted"] and code == 3
    assert "ensemble slope" in printed.err and "[ensemble]" in printed.out and "per N/m" in printed.out
