import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear import Params, ParameterError
from jaxgear.params import FIELD_INFO, field_info


def test_defaults_are_the_papers_tables():
    p = Params()
    assert p.bearing_stiffness == 3.5e7 and p.bearing_damping == 500.0
    assert p.ste_amplitude == 20e-6 and p.backlash == 40e-6 and p.tvms_ratio == 10.0
    assert p.mesh_damping_ratio == 0.07 and p.motor_torque == 250.0
    assert p.load_torque_model == "balanced"
    assert math.isclose(p.helix_angle_0, math.radians(16.65))


def test_every_field_has_unit_and_doc():
    for name, info in FIELD_INFO.items():
        assert info["unit"] and info["doc"], name
        assert name == name.lower() and " " not in name


def test_is_a_pytree_of_float_leaves_that_vmaps():
    p = Params()
    leaves = jax.tree_util.tree_leaves(p)
    assert len(leaves) > 50
    batch = p.replace(bearing_stiffness=np.array([1e6, 3.5e7, 8e9]))
    axes = jax.tree_util.tree_map(lambda _: None, p)
    axes = eqx.tree_at(lambda q: q.bearing_stiffness, axes, 0, is_leaf=lambda x: x is None)
    out = jax.vmap(lambda q: q.bearing_stiffness * 2.0, in_axes=(axes,))(batch)
    np.testing.assert_allclose(out, [2e6, 7e7, 1.6e10])


@pytest.mark.parametrize(
    "field, value, fragment",
    [
        ("bearing_stiffness", -1.0, "bearing_stiffness = -1.0 N/m is not allowed: must be > 0"),
        ("motor_inertia", 0.0, "motor_inertia = 0.0 kg m^2 is not allowed: must be > 0"),
        ("backlash", 0.0, "backlash = 0.0 m is not allowed: must be > 0"),
        ("mesh_stiffness_2", float("nan"), "mesh_stiffness_2 = nan N/m is not allowed"),
        ("tvms_ratio", 0.5, "tvms_ratio = 0.5 - is not allowed: must be > 1"),
        ("bearing_damping", -3.0, "bearing_damping = -3.0 N s/m is not allowed: must be >= 0"),
        ("helix_angle_1", 2.0, "helix_angle_1 = 2.0 rad is not allowed: must be in [0, pi/2) rad"),
        ("deadzone", "soft", "deadzone = 'soft' is not allowed: must be one of 'exact', 'smooth'"),
        ("gear_teeth_2", 0, "gear_teeth_2 = 0 is not allowed: must be an integer >= 1"),
    ],
)
def test_bad_values_give_one_line_errors(field, value, fragment):
    with pytest.raises(ParameterError) as err:
        Params(**{field: value})
    msg = str(err.value)
    assert fragment in msg and "\n" not in msg


def test_infinite_tvms_ratio_means_constant_stiffness():
    assert Params(tvms_ratio=math.inf).tvms_ratio == math.inf


def test_tvms_that_reaches_zero_is_refused():
    with pytest.raises(ParameterError, match="can reach zero"):
        Params(tvms_ratio=2.0, tvms_harmonics=np.array([[0.6, 0.0]]))


def test_arrays_are_checked_elementwise():
    with pytest.raises(ParameterError, match="bearing_stiffness = array\\[2\\] N/m"):
        Params(bearing_stiffness=np.array([1e7, -1.0]))


def test_unknown_key_suggests_the_right_name():
    with pytest.raises(ParameterError, match="unknown parameter 'bearing_stifness' \\(did you mean 'bearing_stiffness'\\?\\)"):
        Params.from_dict({"bearing_stifness": 1e7})


def test_from_dict_parses_strings_and_degrees():
    p = Params.from_dict({"bearing_stiffness": "1e8", "helix_angle_2": "20deg", "deadzone": "smooth", "gate_damping": "true"})
    assert p.bearing_stiffness == 1e8 and math.isclose(p.helix_angle_2, math.radians(20))
    assert p.deadzone == "smooth" and p.gate_damping is True
    with pytest.raises(ParameterError, match="ste_amplitude = 'abc' is not a number \\(m\\)"):
        Params.from_dict({"ste_amplitude": "abc"})


def test_giving_a_load_torque_selects_it():
    p = Params.from_dict({"load_torque": 300.0})
    assert p.load_torque_model == "given" and p.load_torque == 300.0


def test_toml_round_trip(tmp_path):
    p = Params(bearing_stiffness=1.25e8, ste_amplitude=1.2e-4, tvms_harmonics=np.array([[0.02, 0.01]]), deadzone="smooth")
    path = tmp_path / "p.toml"
    p.to_toml(path)
    q = Params.from_toml(path)
    for f in dataclasses.fields(Params):
        np.testing.assert_array_equal(np.asarray(getattr(q, f.name)), np.asarray(getattr(p, f.name)), err_msg=f.name)


def test_bad_toml_files(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        Params.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("bearing_stiffness = = 3\n")
    with pytest.raises(ParameterError, match="is not valid TOML"):
        Params.from_toml(bad)
    neg = tmp_path / "neg.toml"
    neg.write_text("[parameters]\nbacklash = -1e-6\n")
    with pytest.raises(ParameterError, match="backlash = -1e-06 m is not allowed"):
        Params.from_toml(neg)


def test_validation_is_skipped_for_tracers_only():
    # Construction inside jit must work (no concrete values to check) ...
    f = jax.jit(lambda k: Params(bearing_stiffness=k).bearing_stiffness)
    assert float(f(jnp.asarray(2e7))) == 2e7


@pytest.mark.parametrize("name, text, si", [
    ("backlash", "40um", 40e-6), ("backlash", "40 µm", 40e-6), ("backlash", "0.04mm", 40e-6),
    ("bearing_stiffness", "350kN/mm", 3.5e8), ("bearing_stiffness", "350 N/um", 3.5e8),
    ("bearing_stiffness", "3.5e8 N/m", 3.5e8), ("helix_angle_2", "20deg", 20 * math.pi / 180),
    ("motor_torque", "0.15 kN m", 150.0), ("backlash", "4e-5", 4e-5)])
def test_a_value_with_a_unit_of_its_kind_is_converted_exactly(name, text, si):
    assert float(getattr(Params.from_dict({name: text}), name)) == pytest.approx(si, rel=1e-15)


@pytest.mark.parametrize("name, text, said", [
    ("backlash", "40 ft", "'ft' is not a unit"), ("backlash", "3 N", "'N' is not a unit of m"),
    ("bearing_stiffness", "3um", "'um' is not a unit of N/m"), ("tvms_ratio", "5 mm", "not a unit of a pure number"),
    ("helix_angle_2", "20 m/s/s", "more than one '/'")])
def test_a_unit_of_another_kind_is_refused_in_one_line_naming_the_field(name, text, said):
    with pytest.raises(ParameterError) as err:
        Params.from_dict({name: text})
    message = str(err.value)
    assert message.startswith(f"{name} = {text!r}") and said in message and "\n" not in message


def test_the_half_backlash_is_called_so_in_its_messages_and_its_description():
    with pytest.raises(ParameterError, match=r"backlash = -1e-06 m is not allowed.*\[backlash is the half backlash\]"):
        Params(backlash=-1e-6)
    assert field_info(Params)["backlash"]["doc"].startswith("half backlash")
