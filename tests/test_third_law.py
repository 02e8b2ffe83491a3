"""Newton's third law at every mesh and every torsional coupling (the specification,
Sec. S7 check 7; docs/model.md)."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.models import twospeed


@pytest.fixture(params=[(1, 16000.0), (2, 4246.0)], ids=["gear1", "gear2"])
def state(request):
    gear, rpm = request.param
    m = twospeed.assemble(jg.Params(), gear, rpm)
    rng = np.random.default_rng(gear)
    y = twospeed.static_equilibrium(m) + np.concatenate([3e-5 * rng.standard_normal(20), 0.3 * rng.standard_normal(20)])
    return m, y


def test_mesh_forces_are_equal_and_opposite(state):
    m, y = state
    fr = twospeed.forces(1.7e-3, y[:20], y[20:], m)
    F = np.asarray(fr.mesh.force)
    assert np.all(np.abs(F) > 0)
    bodies = [(twospeed.PINION, twospeed.GEAR), (twospeed.PINION0, twospeed.GEAR0)]
    for j, (p, g) in enumerate(bodies):
        Q = np.asarray(fr.meshes[j])
        np.testing.assert_allclose(Q[p + 1 : p + 4] + Q[g + 1 : g + 4], 0.0, atol=1e-12 * abs(F[j]))
        # the force on the pinion is -F n_j along the line of action, on the gear +F n_j
        n = np.asarray(m.G[j, p + 1 : p + 4])
        np.testing.assert_allclose(Q[p + 1 : p + 4], -F[j] * n, rtol=1e-13)
        # mesh torques on pinion and gear are in the ratio of the base radii
        np.testing.assert_allclose(Q[p] / Q[g], m.G[j, p] / m.G[j, g], rtol=1e-13)
        others = np.delete(Q, [p, p + 1, p + 2, p + 3, g, g + 1, g + 2, g + 3])
        assert np.all(others == 0.0)


def test_each_coupling_torque_acts_with_opposite_signs(state):
    m, y = state
    fr = twospeed.forces(1.7e-3, y[:20], y[20:], m)
    for row, (i, j) in zip(np.asarray(fr.couplings), twospeed.COUPLING_PAIRS):
        assert row[i] != 0.0
        assert row[i] == -row[j]
        assert np.count_nonzero(row) == 2


def test_total_of_the_elements_is_the_vector_field(state):
    m, y = state
    fr = twospeed.forces(1.7e-3, y[:20], y[20:], m)
    acc = np.asarray(fr.total()) * np.asarray(m.inv_mass)
    dy = np.asarray(twospeed.vector_field(1.7e-3, y, m))
    keep = [i for i in range(20) if i != twospeed.SLEEVE]
    np.testing.assert_allclose(dy[20:][keep], acc[keep], rtol=1e-12, atol=1e-9)


def test_internal_forces_do_no_net_work_on_the_rigid_mode(state):
    m, y = state
    fr = twospeed.forces(1.7e-3, y[:20], y[20:], m)
    internal = np.asarray(fr.couplings.sum(0) + fr.meshes.sum(0) + fr.bearings)
    # bearings act on translations (rho = 0 there); couplings and meshes are orthogonal to rho
    np.testing.assert_allclose(internal @ np.asarray(m.rho), 0.0, atol=1e-9 * np.abs(internal).max())
