"""Hostile input in Python: the same validation as the command line, one-line `ParameterError`s, nothing misread."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.models import as_model
from jaxgear.models.synchronized import Schedule
from jaxgear.studies.accelerations import shaft_accelerations

CASES = [
    ("params-none", lambda: jg.Params(bearing_stiffness=None), "bearing_stiffness = None is not a number"),
    ("params-fraction-teeth", lambda: jg.Params(pinion_teeth_2=86.7), "pinion_teeth_2 = 86.7 is not allowed"),
    ("params-string", lambda: jg.Params(backlash="1e-5"), "backlash = '1e-5' is not a number"),
    ("params-bool", lambda: jg.Params(backlash=True), "backlash = True is not a number"),
    ("params-list", lambda: jg.Params(bearing_stiffness=[1e7]), "is not a number"),
    ("params-nan", lambda: jg.Params(backlash=float("nan")), "backlash = nan m is not allowed"),
    ("params-inf", lambda: jg.Params(bearing_stiffness=float("inf")), "is not allowed"),
    ("params-array-negative", lambda: jg.Params(bearing_stiffness=np.array([1e7, -1.0])), "array[2] N/m is not allowed"),
    ("params-harmonics-width", lambda: jg.Params(tvms_harmonics=[[0.1, 0.1, 0.1]]), "has shape (1, 3)"),
    ("params-choice", lambda: jg.Params(deadzone="soft"), "deadzone = 'soft' is not allowed"),
    ("params-bool-choice", lambda: jg.Params(gate_damping="yes"), "gate_damping = 'yes' is not allowed"),
    ("params-teeth-bool", lambda: jg.Params(pinion_teeth_2=True), "pinion_teeth_2 = True is not allowed"),
    ("pair-stiffness", lambda: jg.GearPairParams(stiffness_variation=np.array([[0.7], [0.5]])), "must be < 1"),
    ("from-dict-list", lambda: jg.Params.from_dict({"backlash": [4e-5]}), "backlash = [4e-05] is not a number"),
    ("from-dict-type", lambda: jg.Params.from_dict([("backlash", 4e-5)]), "must be a table"),
    ("model-gear", lambda: jg.TwoSpeed(gear=3), "gear = 3 does not exist"),
    ("model-rpm", lambda: jg.TwoSpeed(rpm=-1.0), "rpm = -1.0 is not allowed"),
    ("model-params", lambda: jg.TwoSpeed(params=jg.GearPairParams()), "takes Params, got GearPairParams"),
    ("pair-model-params", lambda: jg.GearPair(params=jg.Params()), "takes GearPairParams"),
    ("simulate-no-rpm", lambda: jg.simulate(gear=2), "rpm is required"),
    ("simulate-rpm-word", lambda: jg.simulate(rpm="fast"), "rpm = 'fast' is not allowed"),
    ("simulate-transient-fraction", lambda: jg.simulate(rpm=3000.0, transient=2.5), "transient = 2.5 is not allowed"),
    ("simulate-periods-fraction", lambda: jg.simulate(rpm=3000.0, periods=2.5), "periods = 2.5 is not allowed"),
    ("simulate-steps-bool", lambda: jg.simulate(rpm=3000.0, steps=True), "steps = True is not allowed"),
    ("simulate-samples-zero", lambda: jg.simulate(rpm=3000.0, samples_per_period=0), "samples_per_period = 0"),
    ("simulate-y0-shape", lambda: jg.simulate(rpm=3000.0, y0=np.zeros(3), periods=5), "y0 must be a finite state of shape (40,)"),
    ("simulate-y0-nan", lambda: jg.simulate(rpm=3000.0, y0=np.full(40, np.nan), periods=5), "y0 must be a finite state"),
    ("simulate-rtol", lambda: jg.simulate(rpm=3000.0, solver="dopri5", adaptive=True, rtol=-1.0), "rtol = -1.0"),
    ("simulate-atol-nan", lambda: jg.simulate(rpm=3000.0, solver="dopri5", adaptive=True, atol=float("nan")), "atol = nan"),
    ("simulate-max-steps", lambda: jg.simulate(rpm=3000.0, solver="dopri5", adaptive=True, max_steps=0), "max_steps = 0"),
    ("simulate-t0", lambda: jg.simulate(rpm=3000.0, t0=float("nan")), "t0 = nan is not allowed"),
    ("simulate-huge", lambda: jg.simulate(rpm=3000.0, periods=10**8), "would hold"),
    ("simulate-endless", lambda: jg.simulate(rpm=3000.0, transient=10**11), "integration steps"),
    ("simulate-pair-rpm", lambda: jg.simulate(jg.GearPair(), rpm=3000.0), "has no input speed"),
    ("simulate-wrong-type", lambda: jg.simulate(5), "expected a jaxgear Model or parameters"),
    ("bif-empty", lambda: jg.bifurcation(rpm=np.array([])), "non-empty 1-D list"),
    ("bif-2d", lambda: jg.bifurcation(rpm=np.full((2, 2), 3000.0)), "non-empty 1-D list"),
    ("bif-repeats", lambda: jg.bifurcation(rpm=[3000.0, 3000.0]), "rpm values repeat"),
    ("bif-words", lambda: jg.bifurcation(rpm=["fast"]), "must be numbers"),
    ("bif-periods-fraction", lambda: jg.bifurcation(rpm=[3000.0], periods=2.5), "periods = 2.5 is not allowed"),
    ("bif-members", lambda: jg.bifurcation(rpm=[3000.0], sweep="ensemble", members=0), "members = 0 is not allowed"),
    ("bif-seed", lambda: jg.bifurcation(rpm=[3000.0], seed=1.5), "seed = 1.5 is not allowed"),
    ("bif-values-2d", lambda: jg.bifurcation(rpm=[3000.0], param="tvms_ratio", values=np.full((2, 2), 5.0)),
     "must be one value or a non-empty 1-D list"),
    ("bif-unknown-model", lambda: jg.bifurcation("nothing", rpm=[3000.0]), "model = 'nothing' does not exist"),
    ("model-mismatch", lambda: as_model(jg.GearPairParams(), model="twospeed"), "takes Params, got GearPairParams"),
    ("model-name-mismatch", lambda: as_model(jg.GearPair(), model="twospeed"), "does not match the GearPair given"),
    ("bif-huge", lambda: jg.bifurcation(rpm=np.linspace(1000, 2000, 1000), periods=10**7), "would hold"),
    ("lyapunov-empty", lambda: jg.lyapunov(rpm=[]), "non-empty 1-D list"),
    ("sens-repeated", lambda: jg.sensitivity(rpm=3000.0, parameters=["backlash", "backlash"]), "given more than once"),
    ("sens-members", lambda: jg.sensitivity(rpm=3000.0, method="ensemble", members=2.5), "members = 2.5"),
    ("sens-empty-parameters", lambda: jg.sensitivity(rpm=3000.0, parameters=[]), "give at least one parameter"),
    ("opt-starts", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e7, 1e9)}, starts=0), "starts = 0"),
    ("opt-repeated", lambda: jg.optimise(rpm=3000.0, parameters=("backlash", "backlash"),
                                         bounds={"backlash": (1e-5, 1e-4)}), "given more than once"),
    ("opt-bounds", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e9, 1e7)}), "0 < LO < HI"),
    ("opt-tolerance", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e7, 1e9)}, tolerance=-1),
     "tolerance = -1"),
    ("shift-same", lambda: jg.shift(gear_from=1, gear_to=1), "two different gears"),
    ("shift-schedule", lambda: Schedule(engage=-1.0), "must be a finite time >= 0"),
    ("shift-schedule-type", lambda: Schedule(end="soon"), "schedule end = 'soon' is not allowed"),
    ("acc-repeated", lambda: shaft_accelerations(gears=(1, 1), rpm=[1000.0]), "gear values repeat"),
    ("acc-speeds", lambda: shaft_accelerations(gears=(1,), rpm=[1000.0, 1000.0]), "rpm values repeat"),
    ("model-rpm-text", lambda: jg.TwoSpeed(rpm="3000"), "rpm = '3000' is not allowed"),
    ("simulate-rpm-list", lambda: jg.simulate(rpm=[3000.0, 4000.0]), "a model runs at one speed"),
    ("simulate-rpm-2d", lambda: jg.simulate(rpm=np.array([[3000.0, 4000.0]])), "a model runs at one speed"),
    ("simulate-rpm-empty", lambda: jg.simulate(rpm=np.array([])), "a model runs at one speed"),
    ("simulate-array-params", lambda: jg.simulate(jg.Params(bearing_stiffness=np.array([1e7, 1e8])), rpm=3000.0),
     "bearing_stiffness has 2 values"),
    ("shift-rpm-text", lambda: jg.shift(rpm="3000"), "rpm = '3000' is not allowed"),
    ("acc-rpm-text", lambda: shaft_accelerations(gears=(2,), rpm="1000"), "rpm = '1000' is not allowed"),
    ("bif-values-text", lambda: jg.bifurcation(rpm=[3000.0], param="backlash", values="1e-5"), "must be numbers"),
    ("bif-tolerance", lambda: jg.bifurcation(rpm=[3000.0], sweep="ensemble", attractor_tolerance=-1.0),
     "attractor_tolerance = -1.0 is not allowed"),
    ("opt-extra-bounds", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e7, 1e9), "backlash": (1e-5, 1e-4)}),
     "bounds are given for backlash, which is not tuned"),
    ("opt-box-outside", lambda: jg.optimise(rpm=3000.0, parameters="tvms_ratio", bounds={"tvms_ratio": (0.5, 5.0)}),
     "tvms_ratio = array[2] - is not allowed"),
    # issue 28, classes 5-7 in Python: the user's own value named, an ensemble step in range, units of its kind
    ("bifurcation-tiny-speed", lambda: jg.bifurcation(rpm=[1e-300]), "rpm = 1e-300 is not allowed: at 1e-300 rev/min"),
    ("simulate-tiny-speed", lambda: jg.simulate(rpm=1e-300), "rpm = 1e-300 is not allowed"),
    ("lyapunov-slow-speed", lambda: jg.lyapunov(rpm=[3000.0, 1e-3]), "rpm = 0.001 is not allowed"),
    ("opt-step", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e7, 1e9)}, step=2.0), "step = 2.0"),
    ("opt-members", lambda: jg.optimise(rpm=3000.0, bounds={"bearing_stiffness": (1e7, 1e9)}, members=1),
     "members = 1"),
    ("unit-of-another-kind", lambda: jg.Params.from_dict({"bearing_stiffness": "3 mm"}), "'mm' is not a unit of N/m"),
]


@pytest.mark.parametrize("call, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_python_mistakes_are_one_line_parameter_errors(call, message):
    with pytest.raises(jg.ParameterError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)


def test_arrays_of_values_still_vmap_in_python():
    """Strictness does not take away the arrays sweeps and vmaps need."""
    p = jg.Params(bearing_stiffness=np.array([1e7, 1e8]))
    assert p.bearing_stiffness.shape == (2,)
    assert jg.Params(tvms_harmonics=[[0.02, 0.01]]).tvms_harmonics.shape == (1, 2)  # rows as nested lists


def _own_model_class():
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "own_model.py"
    spec = importlib.util.spec_from_file_location("own_model_for_hostile", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module.Ueda


def test_a_model_object_of_ones_own_is_checked_at_the_door_of_every_tool():
    """Class 3 in Python: a Model instance that breaks the contract is refused in one line naming the method, by
    any tool, before any work."""
    import jax.numpy as jnp

    Ueda = _own_model_class()

    class WrongShape(Ueda):
        def vector_field(self, t, y, p):
            return jnp.zeros(3)

    class NoPeriod(Ueda):
        def period(self, p):
            return jnp.asarray(-1.0)

    for model, said in ((WrongShape(), "vector_field() returns shape (3,)"), (NoPeriod(), "period() returns")):
        for tool in (jg.simulate, jg.bifurcation, jg.lyapunov):
            with pytest.raises(jg.ParameterError) as err:
                tool(model)
            assert said in str(err.value) and "\n" not in str(err.value)


def test_a_config_nested_without_limit_is_refused_by_from_toml_in_one_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("[parameters]\nbacklash = " + "[" * 100000 + "]" * 100000 + "\n")
    with pytest.raises(jg.ParameterError, match="brackets nested 100000 deep, more than the 8") as err:
        jg.Params.from_toml(deep)
    assert "\n" not in str(err.value)
