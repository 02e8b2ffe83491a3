"""A drivetrain described in a file is a Model: the paper's description against the hand-written model, dotted
parameter names, and every command on a user's own two-stage helical gearbox (examples/gearboxes)."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

from jaxgear import simulate
from jaxgear.cli import main
from jaxgear.drivetrain.model import load, model_class
from jaxgear.models import TwoSpeed
from jaxgear.models.twospeed import COORDINATES
from jaxgear.params import ParameterError

OWN = Path(__file__).resolve().parents[1] / "examples" / "gearboxes" / "two_stage_helical.toml"
LIGHT = ["--set", "motor_torque=5"]  # light load: the meshes leave contact above ~5000 rpm
QUICK = ["--transient-periods", "60", "--periods", "24"]


def _described_index(model, gear):
    """TwoSpeed coordinate -> its place in the described state (the slaved sleeve angle has none)."""
    names = {"theta_m": "motor.theta", "theta_h": "hub.theta", "theta_v": "vehicle.theta"}
    for body, key in ((f"pinion_{gear}", "p"), (f"gear_{gear}", "g"), ("pinion_0", "p0"), ("gear_0", "g0")):
        names[f"theta_{key}"] = f"{body}.theta"
        for a in "xyz":
            names[f"{a}_{key}"] = f"{body}.{a}"
    coords = list(model.coordinates)
    return {c: coords.index(names[c]) for c in COORDINATES if c in names}


@pytest.mark.parametrize("gear", [1, 2])
def test_the_described_transmission_is_the_hand_written_model_at_random_states(gear):
    d, t = load("twospeed", gear=gear, rpm=4246.0), TwoSpeed(gear=gear, rpm=4246.0)
    ad, at = d.arrays(), t.arrays()
    where = _described_index(d, gear)
    rows = np.array([COORDINATES.index(c) for c in where])
    cols = np.array(list(where.values()))
    n, N = len(d.coordinates), len(COORDINATES)
    rng = np.random.default_rng(gear)
    y0 = np.asarray(t.initial_state(at))
    for k in range(4):
        yt = y0 + rng.normal(size=2 * N) * np.concatenate([np.full(N, 3e-5), np.full(N, 3e-2)])
        yt[1], yt[N + 1] = yt[4], yt[N + 4]  # the sleeve turns with its pinion
        yd = np.zeros(2 * n)
        yd[cols], yd[n + cols] = yt[rows], yt[N + rows]
        tk = 1e-4 * k
        ft, fd = np.asarray(t.vector_field(tk, yt, at)), np.asarray(d.vector_field(tk, yd, ad))
        assert np.abs(fd[n + cols] - ft[N + rows]).max() <= 1e-13 * np.abs(ft[N:]).max()
        Xt, _ = t.observe(tk, yt, at)
        Xd, _ = d.observe(tk, yd, ad)
        np.testing.assert_allclose(np.asarray(Xd), np.asarray(Xt), rtol=1e-12)
    yd0 = np.asarray(d.initial_state(ad))
    np.testing.assert_allclose(yd0[cols], y0[rows], rtol=1e-9, atol=1e-18)
    # the same defaults: steps, transient, record
    assert int(d.default_steps()) == int(t.default_steps())
    assert int(d.default_transient()) == int(t.default_transient())
    assert d.default_record() == t.default_record()


def test_a_simulation_of_the_described_transmission_is_the_hand_written_one():
    d, t = load("twospeed", gear=2, rpm=4246.0), TwoSpeed(gear=2, rpm=4246.0)
    rd, rt = simulate(d, transient=120, periods=34), simulate(t, transient=120, periods=34)
    assert int(rd.status) == int(rt.status) == 0
    Xd, Xt = np.asarray(rd.X), np.asarray(rt.X)
    np.testing.assert_allclose(Xd, Xt, rtol=0, atol=1e-9)
    ppv = lambda X: X.max(0) - X.min(0)  # noqa: E731
    np.testing.assert_allclose(ppv(Xd), ppv(Xt), rtol=1e-8)


def test_every_number_has_a_dotted_name_that_sets_it_and_differentiates():
    m = load(OWN, rpm=1500.0, **{"mesh.stage_1.backlash": "30um", "support.bearing_pinion_1.stiffness_y": "700 N/um"})
    assert float(getattr(m.params, "mesh.stage_1.backlash")) == pytest.approx(30e-6, rel=1e-15)
    a = m.arrays()
    assert float(a.train.backlash[0]) == pytest.approx(30e-6, rel=1e-15)
    assert float(a.support_stiffness[0, 1, 1]) == pytest.approx(7e8)
    assert float(a.support_stiffness[0, 2, 2]) == pytest.approx(3e8)  # the file's axial value, untouched
    with pytest.raises(ParameterError, match="did you mean 'mesh.stage_1.backlash'"):
        load(OWN, **{"mesh.stage_1.backlsh": 3e-5})
    with pytest.raises(ParameterError, match=r"mesh.stage_2.stiffness = -1.0 N/m is not allowed"):
        load(OWN, **{"mesh.stage_2.stiffness": -1.0})
    # a disc's mass follows its inertia; d(static X)/d(bearing stiffness) is the finite difference
    name = "support.bearing_pinion_1.stiffness_y"

    def static_X(k):
        mk = m.with_values({name: k})
        args = mk.arrays()
        return mk.observe(0.0, mk.initial_state(args), args)[0][0]

    k0 = 7e8
    g = float(jax.grad(static_X)(jnp.asarray(k0)))
    fd = (float(static_X(k0 * (1 + 1e-6))) - float(static_X(k0 * (1 - 1e-6)))) / (2e-6 * k0)
    assert g == pytest.approx(fd, rel=1e-5) and g != 0.0
    heavier = load(OWN, **{"body.pinion_1.inertia": 2 * 2.84e-4}).arrays().train.mass
    lay = list(m.coordinates)
    assert float(heavier[lay.index("pinion_1.x")]) == pytest.approx(2 * float(a.train.mass[lay.index("pinion_1.x")]))
    assert "body.pinion_1.mass" not in m.params.to_dict()  # a disc's mass is no parameter of its own


def test_a_description_of_one_engagement_or_none_refuses_a_gear_it_has_not():
    with pytest.raises(ParameterError, match="has no \\[\\[engagement\\]\\]"):
        load(OWN, gear=1)
    with pytest.raises(ParameterError, match=r"gear = 3 does not exist: twospeed engages 1 \(gear_1\), 2 \(gear_2\)"):
        load("twospeed", gear=3)
    assert model_class(OWN) is model_class(str(OWN))  # one class per description text: one compile per program
    assert load("twospeed", gear=1).differentiable_parameters().count("mesh.stage_2.stiffness") == 0


@pytest.mark.slow
def test_every_command_runs_on_a_users_own_two_stage_gearbox(tmp_path):
    """The issue's user: a TOML file for a two-stage helical reducer, no Python, every command (quick settings)."""
    m = ["--model", str(OWN)]
    assert main(["describe", *m, "--rpm", "1500", "--rpm-range", "200:6000", "--out", str(tmp_path / "d.json"),
                 "--plot", str(tmp_path / "topology.png"), "--campbell", str(tmp_path / "campbell.png")]) == 0
    d = json.loads((tmp_path / "d.json").read_text())
    f = d["natural_frequencies_hz"]
    assert f == sorted(f) and len(f) == d["n_dof"] - 1 == 17
    assert d["mesh_frequencies_hz"] == pytest.approx([23 * 1500 / 60, 23 * 1500 / 60 * 19 / 74], rel=1e-12)
    assert all(200 <= r["rpm"] <= 6000 for r in d["resonance_speeds"])
    assert (tmp_path / "topology.png").stat().st_size > 10_000 and (tmp_path / "campbell.png").exists()

    assert main(["simulate", *m, *LIGHT, "--rpm", "1500", *QUICK, "--out", str(tmp_path / "s.nc")]) == 0
    s = xr.open_dataset(tmp_path / "s.nc")
    assert {"ppv_X_stage_1", "rms_X_stage_2"} <= set(s.data_vars) or "X" in s
    assert main(["bifurcation", *m, *LIGHT, "--rpm", "2000:6000:3", *QUICK, "--out", str(tmp_path / "b.nc")]) == 0
    b = xr.open_dataset(tmp_path / "b.nc")
    assert b.sizes["rpm"] == 3 and (b["status"].values == "ok").all()
    assert main(["lyapunov", *m, *LIGHT, "--rpm", "2000:6000:2", *QUICK, "--out", str(tmp_path / "l.nc")]) == 0
    assert np.isfinite(xr.open_dataset(tmp_path / "l.nc")["mle"].values).all()
    assert main(["map", *m, *LIGHT, "--rpm", "2000:6000:2", "--param", "coupling.output_shaft.stiffness", "--values",
                 "2e4:8e4:2", *QUICK, "--out", str(tmp_path / "map.nc")]) == 0
    mp = xr.open_dataset(tmp_path / "map.nc")
    assert mp["mle"].shape == (2, 2) and "coupling.output_shaft.stiffness" in mp.coords
    assert main(["continuation", *m, *LIGHT, "--param", "rpm", "--values", "2000:2300:3", "--period", "74",
                 "--max-points", "3", "--out", str(tmp_path / "c.nc")]) == 0
    assert main(["sensitivity", *m, *LIGHT, "--rpm", "2000", "--objective", "rms_ac_X_stage_1", "--params",
                 "mesh.stage_1.backlash,support.bearing_wheel_2.stiffness_z", *QUICK,
                 "--out", str(tmp_path / "g.json")]) == 0
    g = json.loads((tmp_path / "g.json").read_text())
    assert "mesh.stage_1.backlash" in json.dumps(g)
    assert main(["optimise", *m, *LIGHT, "--rpm", "2000:3000:2", "--param", "support.bearing_pinion_1.stiffness_y",
                 "--bounds", "2e8:2e9", "--objective", "rms_ac_X_stage_1", "--starts", "2", "--max-evaluations",
                 "3", "--no-check", *QUICK, "--out", str(tmp_path / "o.json")]) == 0


def test_a_mistake_in_a_described_models_options_is_one_line(tmp_path, capsys):
    m = ["--model", str(OWN)]
    assert main(["simulate", *m, "--rpm", "1500", "--set", "mesh.stage_1.backlash=-3um", "--out",
                 str(tmp_path / "s.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mesh.stage_1.backlash" in err[0] and "half backlash" in err[0]
    assert main(["simulate", "--model", str(tmp_path / "none.toml"), "--rpm", "1500", "--out",
                 str(tmp_path / "s.nc")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["describe", "--model", "gear_pair"]) == 2
    assert "drivetrain description" in capsys.readouterr().err
    assert main(["describe", *m, "--rpm-range", "5:1"]) == 2
    assert not (tmp_path / "s.nc").exists()


@pytest.mark.parametrize("source, values, swept", [
    ("twospeed", {"gear": 2}, ("rpm", "support.bearing_pinion_2.stiffness", "coupling.tyre.stiffness")),
    (OWN, {"mesh.stage_1.tvms_harmonics": [[0.02, -0.01]], "mesh.stage_2.ste_harmonics": [[3e-6, 1e-6], [1e-6, 0.0]],
           "mesh.stage_1.ste_phase": 0.4, "mesh.stage_2.tvms_phase": -0.3, "deadzone": "smooth"},
     ("rpm", "support.bearing_wheel_1.stiffness_y", "mesh.stage_2.backlash", "coupling.output_shaft.damping")),
    ("planetary", {}, ("rpm", "support.pin_2.stiffness_y", "coupling.ring_mount.stiffness")),
])
def test_the_described_lane_form_is_the_point_vector_field(source, values, swept):
    from jaxgear.integrate import lanes

    model = load(source, rpm=3000.0, **values)
    assert model.lane_dependence("support.bearing_pinion_1.stiffness" if source == "twospeed" else "rpm") == "forcing"
    rng = np.random.default_rng(1)
    base = np.array([float(model.value(n)) for n in swept])
    points = jnp.asarray(base * rng.uniform(0.5, 2.0, (8, len(swept))))

    def one(v):
        m = model.with_values(dict(zip(swept, v)))
        return m.prepare(m.arrays())

    args = jax.vmap(one)(points)
    coefficients = tuple(n for n in swept if model.lane_dependence(n) == "affine")
    assert len(coefficients) == 2
    batch = lanes.pack(jax.vmap(lambda a: model.lane_form(a, coefficients))(args), coefficients)
    y = jax.vmap(model.initial_state)(args)
    y = y + jnp.asarray(rng.normal(size=y.shape)) * jnp.abs(y).max(axis=1, keepdims=True) * 0.3
    t = jnp.asarray(rng.uniform(0.0, 0.2, 8))
    want = jax.vmap(model.vector_field)(t, y, args)
    got = lanes.field(t, y.T, batch).T
    assert float(jnp.max(jnp.abs(got - want) / jnp.abs(want).max(axis=1, keepdims=True))) < 1e-13
    for got_o, want_o in zip(lanes.observe(t, y.T, batch), jax.vmap(model.observe)(t, y, args)):
        assert float(jnp.max(jnp.abs(got_o.T - want_o) / (1.0 + jnp.abs(want_o)))) < 1e-12


def test_the_described_lane_dependence_declarations_hold_for_every_parameter():
    """'forcing': A, B, P unchanged; 'affine': A moves by delta theta A_theta, B and P unchanged."""
    model = load(OWN, rpm=2000.0)
    kinds = {}
    for name in ["rpm"] + model.differentiable_parameters():
        kind = kinds[name] = model.lane_dependence(name)
        if kind == "general":
            continue
        v1 = float(model.value(name))
        v2 = v1 * 1.37 if v1 != 0 else 0.3
        forms = []
        for v in (v1, v2):
            m = model.with_values({name: v})
            forms.append(model.lane_form(m.arrays(), (name,) if kind == "affine" else ()))
        a, b = forms
        np.testing.assert_array_equal(a.injection, b.injection, err_msg=name)
        np.testing.assert_array_equal(a.projection, b.projection, err_msg=name)
        if kind == "forcing":
            np.testing.assert_array_equal(a.linear, b.linear, err_msg=name)
        else:
            (t1, A1), (t2, A2) = a.coefficients[name], b.coefficients[name]
            np.testing.assert_array_equal(A1, A2, err_msg=name)
            np.testing.assert_allclose(b.linear - a.linear, (t2 - t1) * A1, rtol=0,
                                       atol=1e-12 * float(jnp.abs(a.linear).max()), err_msg=name)
    assert kinds["coupling.output_shaft.stiffness"] == kinds["support.bearing_wheel_2.stiffness_z"] == "affine"
    assert kinds["mesh.stage_2.stiffness"] == kinds["motor_torque"] == "forcing"
    assert kinds["body.wheel_1.inertia"] == kinds["mesh.stage_1.helix_angle"] == "general"


@pytest.mark.parametrize("name, rpm", [("spur_pair", 3000.0), ("three_stage", 1500.0), ("planetary", 3000.0)])
def test_the_shipped_gearboxes_run(name, rpm):
    """Each shipped example simulates at its defaults (quick settings): finite, on the loaded flank, as described."""
    m = load(name, rpm=rpm)
    res = simulate(m, transient=60, periods=20)
    assert int(res.status) == 0
    X = np.asarray(res.X)
    assert np.isfinite(X).all() and X.shape[1] == len(m.observables) == len(m.structure().meshes)
    assert (X.mean(axis=0) * np.asarray(m.arrays().train.flank) > 1.0).all()  # teeth pressed on the loaded flank


def test_a_motor_torque_curve_a_road_load_a_module_and_a_damping_value(tmp_path):
    """The other ways a description gives its sources and meshes, each against its closed form."""
    import math

    from jaxgear.drivetrain.description import base_radii

    text = OWN.read_text()
    # the example's base radii were worked out by hand from m_n 2.5 mm, 23/74 teeth, 20 deg, 14 deg
    r_p, r_g = base_radii(2.5e-3, (23, 74), math.radians(20), math.radians(14))
    assert (r_p, r_g) == pytest.approx((27.74e-3, 89.26e-3), abs=6e-6)
    curve = tmp_path / "curve.toml"
    curve.write_text(text.replace('radii = ["27.74 mm", "89.26 mm"]', 'module = "2.5 mm"')
                     .replace('damping_ratio = 0.06\nbacklash = "50 um"', 'damping = "900 N s/m"\nbacklash = "50 um"')
                     .replace('motor_torque = "60 N m"', 'motor_torque = [[500, 80], [3000, 60], [6000, 30]]'))
    m = load(curve, rpm=1750.0)
    a = m.arrays().train
    assert float(a.motor_torque) == pytest.approx(70.0, rel=1e-14)  # halfway between 80 and 60 N m
    assert float(a.mesh_damping[1]) == 900.0 and "mesh.stage_2.damping" in m.params.to_dict()
    assert float(getattr(m.params, "mesh.stage_1.pinion_radius")) == pytest.approx(r_p, rel=1e-14)
    assert m.lane_dependence("motor_torque_curve") == "forcing"
    with pytest.raises(ParameterError, match="the motor's torque curve \\(motor_torque_curve\\) covers 500 to 6000"):
        load(curve, rpm=7000.0)

    road = tmp_path / "road.toml"
    road.write_text(text.replace('motor_torque = "60 N m"\n', '') + '\n[road_load]\nmass = "1500 kg"\n'
                    'wheel_radius = "0.3 m"\nrolling_resistance = 0.012\ndrag_area = "0.7 m^2"\ngrade = "2deg"\n')
    r = load(road, rpm=3000.0)
    ratio = (23 / 74) * (19 / 53)
    v = 3000 * 2 * math.pi / 60 * ratio * 0.3
    force = 1500 * 9.80665 * (0.012 * math.cos(math.radians(2)) + math.sin(math.radians(2))) + 0.5 * 1.2 * 0.7 * v**2
    T = float(r.arrays().train.motor_torque)
    assert T == pytest.approx(force * 0.3 * ratio, rel=1e-3)  # rho through the radii: the teeth's ratio to 0.1 %
    dT = float(jax.grad(lambda mass: r.with_values({"road_load.mass": mass}).arrays().train.motor_torque)(1500.0))
    at = lambda mass: float(r.with_values({"road_load.mass": mass}).arrays().train.motor_torque)  # noqa: E731
    assert dT == pytest.approx((at(1600.0) - at(1400.0)) / 200.0, rel=1e-9)  # T is affine in the mass
    a = r.arrays().train
    assert abs(float(a.rho @ a.external_force)) < 1e-12 * T  # the road is balanced by the motor: no rigid acceleration
