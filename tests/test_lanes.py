"""The lane-major engine against the point vector field, to rounding; its dependence declarations against the assembly."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.integrate import lanes
from jaxgear.models import twospeed as ts
from jaxgear.studies.sweep import modes

L = 16
# every kind of forcing the lane form shifts or adds: offsets, harmonics, a smooth gated dead zone
RICH = jg.Params(tvms_phase=0.7, ste_phase=-1.1, tvms_harmonics=np.array([[0.02, -0.01], [0.005, 0.003]]),
                 ste_harmonics=np.array([[3e-6, 1e-6]]), deadzone="smooth", deadzone_width=0.05, gate_damping=True)
# the other readings of the paper (docs/validation.md, the interpretation study)
READINGS = jg.Params(ste_rate_damping=False, ste_meshes="gear-ratio", mesh_frequency_model="eq3_literal",
                     ste_harmonics=np.array([[3e-6, 1e-6]]))


def _batch(model, names, values):
    def one(v):
        m = model.with_values(dict(zip(names, v)))
        return m.prepare(m.arrays())

    return jax.vmap(one)(values)


@pytest.mark.parametrize("params, swept, L", [
    (jg.Params(), ("rpm", "bearing_stiffness"), L),
    (RICH, ("rpm", "tyre_stiffness", "bearing_damping"), L),
    (jg.Params(), ("rpm", "ste_amplitude", "mesh_stiffness_2"), L),
    (READINGS, ("rpm", "ste_amplitude"), L),
    (RICH, ("rpm", "bearing_stiffness"), 1),  # one lane: the injection as a sum of B's columns (lanes._inject)
])
@pytest.mark.slow
def test_lane_field_and_observables_equal_the_point_ones(params, swept, L):
    model = jg.TwoSpeed(params, gear=2)
    rng = np.random.default_rng(3)
    base = np.array([model.value(n) for n in swept])
    values = jnp.asarray(base * rng.uniform(0.5, 2.0, (L, len(swept))))
    args = _batch(model, swept, values)
    coefficients = tuple(n for n in swept if model.lane_dependence(n) == "affine")
    batch = lanes.pack(jax.vmap(lambda a: model.lane_form(a, coefficients))(args), coefficients)
    y = jax.vmap(ts.static_equilibrium)(args)
    y = y + jnp.asarray(rng.normal(size=y.shape)) * jnp.abs(y).max(axis=1, keepdims=True) * 0.3
    t = jnp.asarray(rng.uniform(0.0, 0.2, L))
    want = jax.vmap(ts.vector_field)(t, y, args)
    got = lanes.field(t, y.T, batch).T
    scale = jnp.abs(want).max(axis=1, keepdims=True)
    assert float(jnp.max(jnp.abs(got - want) / scale)) < 1e-13
    for got_o, want_o in zip(lanes.observe(t, y.T, batch), jax.vmap(model.observe)(t, y, args)):
        assert float(jnp.max(jnp.abs(got_o.T - want_o))) < 1e-12


def _matrices(model, name, value):
    m = model.with_values({name: value})
    form = model.lane_form(m.prepare(m.arrays()), (name,) if model.lane_dependence(name) == "affine" else ())
    return form


@pytest.mark.parametrize("gear", [1, 2])
def test_lane_dependence_declarations_hold_for_every_parameter(gear):
    """'forcing': A, B, P unchanged; 'affine': A moves by delta theta A_theta, B and P unchanged."""
    model = jg.TwoSpeed(gear=gear)
    kinds = {}
    for name in ["rpm"] + model.differentiable_parameters():
        kind = kinds[name] = model.lane_dependence(name)
        if kind == "general":
            continue
        v1 = float(model.value(name))
        v2 = v1 * 1.37 if v1 != 0 else 0.3
        a, b = _matrices(model, name, v1), _matrices(model, name, v2)
        np.testing.assert_array_equal(a.injection, b.injection, err_msg=name)
        np.testing.assert_array_equal(a.projection, b.projection, err_msg=name)
        if kind == "forcing":
            np.testing.assert_array_equal(a.linear, b.linear, err_msg=name)
        else:
            (t1, A1), (t2, A2) = a.coefficients[name], b.coefficients[name]
            np.testing.assert_array_equal(A1, A2, err_msg=name)
            assert float(t2 - t1) != 0.0
            np.testing.assert_allclose(b.linear - a.linear, (t2 - t1) * A1, rtol=0,
                                       atol=1e-12 * float(jnp.abs(a.linear).max()), err_msg=name)
    # what makes the 2-D maps of the paper lane-major: speed, support and mesh parameters
    assert kinds["rpm"] == "forcing" and kinds["mesh_stiffness_2"] == "forcing"
    assert kinds["bearing_stiffness"] == "affine" and kinds["pinion_radius_2"] == "general"


@pytest.mark.slow
def test_lane_batch_equals_vmapped_points_with_tangents_and_restarts():
    model = jg.TwoSpeed(gear=2)
    param = "bearing_stiffness"
    rng = np.random.default_rng(5)
    x = dict(rpm=jnp.asarray(rng.uniform(2000.0, 16000.0, L)), value=jnp.asarray(np.geomspace(1e7, 1e9, L)))
    # half the lanes continue from a given state and phase, half start afresh
    y_eq = jax.vmap(lambda r, k: ts.static_equilibrium(
        ts.prepare(ts.assemble(dataclasses.replace(jg.Params(), bearing_stiffness=k), 2, r))))(x["rpm"], x["value"])
    y_start = y_eq * (1.0 + 0.01 * jnp.asarray(rng.normal(size=y_eq.shape)))
    phase = jnp.asarray(rng.uniform(0.0, 50.0, L))
    fresh = jnp.asarray(np.arange(L) % 2 == 0)
    steps, transient, n_record = jnp.asarray(128), jnp.asarray(2), 3
    coefficients = modes.lane_coefficients(model, param)
    assert coefficients == ("bearing_stiffness",)
    got = modes.lane_points(model, param, n_record, 1, coefficients, x, y_start, phase, fresh, steps, transient,
                            lyapunov=True)
    want = jax.vmap(lambda x1, y1, p1, f1: modes.point(model, param, n_record, 1, x1, y1, p1, f1, steps, transient,
                                                       lyapunov=True))(x, y_start, phase, fresh)
    (r1, y1, ph1, ok1), (r2, y2, ph2, ok2) = got, want
    np.testing.assert_array_equal(ok1, ok2)
    for a, b in ((r1.poincare, r2.poincare), (r1.poincare_rate, r2.poincare_rate), (r1.moments.maximum,
                 r2.moments.maximum), (r1.moments.mean_square, r2.moments.mean_square)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * float(jnp.abs(b).max()))
    np.testing.assert_allclose(r1.log_stretch, r2.log_stretch, rtol=0, atol=1e-10)
    np.testing.assert_allclose(y1, y2, rtol=0, atol=1e-10 * float(jnp.abs(y2).max()))
    np.testing.assert_allclose(ph1, ph2, rtol=1e-14)
    np.testing.assert_array_equal(r1.period, r2.period)


@pytest.mark.devices(2)
@pytest.mark.slow
def test_a_lane_major_sweep_equals_simulate():
    rpm = np.linspace(17000.0, 17310.0, 32)  # periodic; one step count: a 16-lane batch on each of 2 devices
    ds = jg.bifurcation(gear=2, rpm=rpm, transient=150, periods=68)
    for i in (0, 27):
        sim = jg.simulate(gear=2, rpm=rpm[i], transient=150, periods=68)
        np.testing.assert_allclose(ds["Xm2"].values[i], np.asarray(sim.poincare_X[:, 0]), rtol=0, atol=1e-10)
        np.testing.assert_allclose(float(ds["ppv_Xm2"][i]), float(sim.ppv[0]), rtol=1e-10)
        np.testing.assert_allclose(float(ds["rms_Xm0"][i]), float(sim.rms[1]), rtol=1e-10)


@pytest.mark.slow
def test_a_ragged_batch_gives_each_lane_its_own_steps():
    """Lanes with their own steps per period and transients (one with none: a padding lane) equal each lane alone."""
    model = jg.TwoSpeed(gear=2)
    rpm = np.array([1500.0, 2500.0, 3200.0, 17000.0])  # 3 lanes of their own counts, one past the rest
    steps = np.asarray(model.default_steps({"rpm": rpm}))
    steps[3] = 0  # a padding lane: set up, no step
    transient = np.array([3, 5, 4, 0])
    assert len(set(steps.tolist())) == 4
    x = dict(rpm=jnp.asarray(rpm), value=jnp.zeros(4))
    zero = jnp.zeros((4, 40))
    go = lambda xs, n, tr: modes.lane_points(model, None, 3, 1, (), xs, zero[: len(n)], jnp.zeros(len(n)),  # noqa: E731
                                             jnp.ones(len(n), bool), jnp.asarray(n), jnp.asarray(tr), lyapunov=True)
    batch, y_end, _, ok = go(x, steps, transient)
    assert bool(ok[:3].all())
    for i in range(3):
        alone, y_alone, _, _ = modes.lane_points(model, None, 3, 1, (), {k: v[i : i + 1] for k, v in x.items()},
                                                 zero[:1], jnp.zeros(1), jnp.ones(1, bool), int(steps[i]),
                                                 int(transient[i]), lyapunov=True)
        for a, b in ((batch.poincare, alone.poincare), (batch.moments.maximum, alone.moments.maximum),
                     (batch.moments.mean, alone.moments.mean), (batch.log_stretch, alone.log_stretch)):
            np.testing.assert_allclose(a[i], b[0], rtol=0, atol=1e-11 * max(1.0, float(jnp.abs(b).max())))
        np.testing.assert_allclose(y_end[i], y_alone[0], rtol=0, atol=1e-11 * float(jnp.abs(y_alone).max()))


@pytest.mark.devices(2)
@pytest.mark.slow
def test_a_point_does_not_depend_on_its_batch():
    """Mixed step counts and transients laid out in ragged batches on 2 devices equal the points one at a time."""
    from jaxgear.placement import layout

    rpm = np.linspace(1200.0, 3000.0, 20)  # regular, 20 different step counts
    model = jg.TwoSpeed(gear=2)
    steps = model.default_steps({"rpm": rpm})
    _, plans = layout.plan(steps, np.full(20, 4), 3, 16, 2, layout.LANE_COST, ragged=True)
    ragged = [b for b in plans if b.members.shape[1] > 1]
    assert ragged and any(len(set(row[row > 0].tolist())) > 1 for b in ragged for row in b.steps)
    for b in plans:  # every lane carries its own point's bounds
        real = b.members >= 0
        np.testing.assert_array_equal(b.steps[real], steps[b.members[real]])
    kw = dict(gear=2, rpm=rpm, sweep="independent", transient=4, periods=3)
    wide, alone = jg.bifurcation(**kw, batch_size=16), jg.bifurcation(**kw, batch_size=1)
    for name in ("Xm2", "ppv_Xm2", "rms_Xm0"):
        a, b = wide[name].values, alone[name].values
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * float(np.abs(b).max()))
