"""Agreement with scipy's DOP853 (rtol 1e-11) on the same vector field, and step convergence
(the specification, Sec. S7 check 10; docs/model.md)."""

import numpy as np
import pytest
from reference import dop853

import jaxgear as jg
from jaxgear.models import twospeed

PERIODS = 50
# gear, rpm, whether the teeth separate within the window
POINTS = [(1, 10000.0, False), (1, 16000.0, True), (2, 3000.0, True)]


@pytest.fixture(scope="module", params=POINTS, ids=lambda p: f"gear{p[0]}-{p[1]:.0f}rpm")
def reference(request):
    gear, rpm, separates = request.param
    m = twospeed.assemble(jg.Params(), gear, rpm)
    y0 = twospeed.static_equilibrium(m)
    t = float(m.mesh_period) * np.arange(PERIODS + 1)
    y, _ = dop853(m, y0, t, rtol=1e-11, atol=1e-14)
    X = np.stack([(y[:, :20] @ np.asarray(m.G[j]) - _ste(m, t, j)) / float(m.backlash) for j in range(2)], axis=1)
    return gear, rpm, separates, y, X


def _ste(m, t, j):
    return float(m.ste_mean) + float(m.ste_amplitude) * np.cos(float(m.mesh_frequency[j]) * t + float(m.ste_phase))


def _run(gear, rpm, **kw):
    return jg.simulate(gear=gear, rpm=rpm, transient=0, periods=PERIODS, samples_per_period=1, **kw)


@pytest.mark.slow
def test_tight_diffrax_solve_matches_dop853(reference):
    gear, rpm, separates, y, X = reference
    sim = _run(gear, rpm, steps=64, solver="dopri8", adaptive=True, rtol=1e-11, atol=1e-14)
    assert sim.ok
    Xj = np.asarray(sim.poincare_X)
    assert (X.min() < 1.0) == separates  # the window does include contact loss where claimed
    tol = 2e-7 if separates else 1e-9  # the kinks at |x| = s limit both integrators' accuracy
    np.testing.assert_allclose(Xj, X[:-1], rtol=0, atol=tol)
    np.testing.assert_allclose(np.asarray(sim.final_y), y[-1], rtol=1e-6, atol=1e-9 * np.abs(y[-1]).max())


@pytest.mark.slow
def test_default_rk4_matches_dop853(reference):
    gear, rpm, separates, y, X = reference
    sim = _run(gear, rpm)
    assert sim.ok
    Xj = np.asarray(sim.poincare_X)
    # docs/integration.md: the start from the static equilibrium (the STE switches on at t = 0)
    # rings the 80-126 kHz shaft mode, which RK4 resolves with only ~6-12 steps per cycle;
    # once that has decayed the error is the attractor's 1e-7. Contact loss lowers RK4's order.
    if separates:
        np.testing.assert_allclose(Xj, X[:-1], rtol=0, atol=2e-3)
    else:
        np.testing.assert_allclose(Xj, X[:-1], rtol=0, atol=5e-5)
        np.testing.assert_allclose(Xj[-10:], X[-11:-1], rtol=0, atol=1e-6)


def test_halving_the_default_step_changes_regular_motion_little():
    """Specification S7 check 10 (docs/model.md): for regular motion halving h changes the Poincare points
    by < 1e-6 in X."""
    kw = dict(gear=2, rpm=3000.0, transient=300, periods=68, samples_per_period=1)
    base = jg.simulate(**kw)
    fine = jg.simulate(steps=2 * base.steps_per_period, **kw)
    diff = np.max(np.abs(np.asarray(base.poincare_X) - np.asarray(fine.poincare_X)))
    assert diff < 1e-6


def test_steps_beyond_the_rk4_limit_are_flagged_not_silent():
    # 2nd gear: RK4 is unstable above ~3.6 us; 3000 rpm with 48 steps is h = 4.65 us
    sim = jg.simulate(gear=2, rpm=3000.0, transient=50, periods=10, steps=48, samples_per_period=16)
    assert not sim.ok and int(sim.status) == 1
