"""Settled points stop early: a transient that ends once its section repeats is the fixed one cut short."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear import GearPair, bifurcation, integrate
from jaxgear.models.gear_pair import GearPairParams

PAIR = GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02)
FREQ = np.linspace(0.6, 1.4, 41)  # the softening band included: periodic orbits of both branches


def test_a_settled_transient_is_the_fixed_one_cut_short():
    model = GearPair(PAIR).float64()
    args = model.prepare(model.arrays())
    y0, T, steps = model.initial_state(args), model.period(args), 128
    y, ran = integrate.settle(model.vector_field, args, y0, 0.0, T, steps, 300, observe=model.observe,
                              history=8, tol=1e-8, rate_factor=model.rate_factor(args))
    assert 10 < int(ran) < 300  # a damped forced oscillator: a period-1 orbit long before the fixed 300 periods
    fixed = integrate.advance(model.vector_field, args, y0, 0.0, T / steps, int(ran) * steps)
    np.testing.assert_array_equal(np.asarray(y), np.asarray(fixed))  # the same steps at the same times, bit for bit
    # and it is where the whole transient ends up: its section is the converged one
    full = integrate.advance(model.vector_field, args, y0, 0.0, T / steps, 300 * steps)
    np.testing.assert_allclose(np.asarray(model.observe(ran * T, y, args)[0]),
                               np.asarray(model.observe(300 * T, full, args)[0]), rtol=0, atol=1e-6)
    never, n = integrate.settle(model.vector_field, args, y0, 0.0, T, steps, 300, observe=model.observe,
                                history=8, tol=-1.0, rate_factor=model.rate_factor(args))
    assert int(n) == 300  # a tolerance nothing meets: the whole transient
    np.testing.assert_array_equal(np.asarray(never),
                                  np.asarray(integrate.advance(model.vector_field, args, y0, 0.0, T / steps, 300 * steps)))


@pytest.mark.parametrize("sweep", ["independent", "both"])
def test_settled_sweeps_keep_every_regime_and_their_ppv_and_rms(sweep):
    kw = dict(param="frequency", values=FREQ, sweep=sweep, **({"chain": "sequential"} if sweep == "both" else {}))
    fixed = bifurcation(GearPair(PAIR), settle=False, **kw)
    settled = bifurcation(GearPair(PAIR), **kw)
    np.testing.assert_array_equal(settled["regime"].values, fixed["regime"].values)
    for name in ("ppv_X", "rms_X"):
        np.testing.assert_allclose(settled[name].values, fixed[name].values, rtol=1e-6, err_msg=name)
    ran, full = settled["transient_periods"].values, fixed["transient_periods"].values
    assert np.all(ran <= full) and ran.mean() < 0.5 * full.mean()  # the saving
    assert settled.attrs["settle_history"] == 8 and fixed.attrs["settle_history"] == 0


def test_a_point_that_has_not_settled_runs_the_whole_transient_bit_for_bit():
    """The transmission's slow modes take longer than 40 periods to settle to 1e-8: the same numbers, exactly."""
    kw = dict(gear=2, rpm=np.array([3000.0, 9000.0]), transient=40, periods=34)
    on, off = bifurcation(**kw), bifurcation(settle=False, **kw)
    np.testing.assert_array_equal(on["transient_periods"].values, [40, 40])
    for name in ("Xm2", "ppv_Xm2", "rms_Xm0"):
        np.testing.assert_array_equal(on[name].values, off[name].values, err_msg=name)
    assert on.attrs["settle_history"] == jg.Params().gear_teeth_2  # orbits of up to one turn of the gear


def test_settle_must_be_a_switch():
    with pytest.raises(jg.ParameterError, match="settle = 'yes' is not allowed"):
        bifurcation(GearPair(PAIR), param="frequency", values=FREQ[:3], settle="yes")
