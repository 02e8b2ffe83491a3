"""The paper's other readings as options (docs/validation.md, the interpretation study): each does what it says."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear.models import twospeed


def _mesh(p, t=1.234e-3, rpm=7000.0, gear=2):
    m = twospeed.assemble(p, gear, rpm)
    y = twospeed.static_equilibrium(m)
    # a velocity off the rigid motion, so that G qdot is not zero
    y = y.at[20:].add(1e-3 * m.G[0] / jnp.linalg.norm(m.G[0]))
    return m, twospeed.mesh_state(t, y[:20], y[20:], m), y


def test_eq3_literal_mesh_frequency_is_the_angular_one_over_two_pi():
    base, lit = jg.Params(), jg.Params(mesh_frequency_model="eq3_literal")
    for gear in (1, 2):
        w = np.asarray(twospeed.assemble(base, gear, 6000.0).mesh_frequency)
        w_lit = np.asarray(twospeed.assemble(lit, gear, 6000.0).mesh_frequency)
        np.testing.assert_allclose(w_lit, w / (2 * np.pi), rtol=1e-15)
        # the host-side period every step count is built from is the model's own 2 pi / w_hn
        np.testing.assert_allclose(twospeed.mesh_period(lit, gear, 6000.0), 2 * np.pi / w_lit[0], rtol=1e-14)
        np.testing.assert_allclose(twospeed.mesh_period(base, gear, 6000.0), 60.0 / (6000.0 * getattr(
            base, f"pinion_teeth_{gear}")), rtol=1e-15)


def test_ste_on_the_gear_ratio_mesh_only_leaves_the_final_drive_without():
    _, all_, _ = _mesh(jg.Params(ste_harmonics=np.array([[3e-6, 1e-6]])))
    _, one, _ = _mesh(jg.Params(ste_harmonics=np.array([[3e-6, 1e-6]]), ste_meshes="gear-ratio"))
    assert float(all_.ste[1]) != 0.0 and float(all_.ste_rate[1]) != 0.0
    assert float(one.ste[1]) == 0.0 and float(one.ste_rate[1]) == 0.0
    assert float(one.ste[0]) == float(all_.ste[0]) and float(one.ste_rate[0]) == float(all_.ste_rate[0])


def test_damping_without_the_ste_rate_differs_by_c_edot_exactly():
    p = jg.Params()
    m, on, _ = _mesh(p)
    _, off, _ = _mesh(p.replace(ste_rate_damping=False))
    assert float(jnp.min(jnp.abs(on.ste_rate))) > 0
    # F = k f(x) + c (G qdot - edot) against k f(x) + c G qdot
    np.testing.assert_allclose(np.asarray(off.force - on.force), np.asarray(m.mesh_damping * on.ste_rate),
                               rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(on.force))))
    np.testing.assert_array_equal(np.asarray(off.x), np.asarray(on.x))


@pytest.mark.parametrize("field, value", [("ste_meshes", "final"), ("mesh_frequency_model", "hz"),
                                          ("ste_rate_damping", "no")])
def test_a_reading_outside_its_choices_is_refused_in_one_line(field, value):
    with pytest.raises(jg.ParameterError, match=f"{field} = '{value}' is not allowed"):
        jg.Params(**{field: value})
