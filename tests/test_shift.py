"""Gear shifts through the synchronizer: momentum balance, the rigid closed form, friction, schedules, Fig. 6."""

import math

import numpy as np
import pytest
from hypothesis import Phase, given, settings, strategies as st

from jaxgear.cli import main
from jaxgear.models.synchronized import Schedule, parse_schedule
from jaxgear.params import ParameterError, Params
from jaxgear.physics.synchronizer import cone_torque, cone_torque_capacity
from jaxgear.studies.shift import shift

FAST = Params(axial_load=1400.0)  # 4x the paper's load: a 4x shorter synchronisation keeps the suite quick


@pytest.fixture(scope="module")
def up():
    return shift(FAST, gear_from=1, gear_to=2, rpm=3000.0)


@pytest.fixture(scope="module")
def down():
    return shift(FAST, gear_from=2, gear_to=1, rpm=1000.0)


def test_capacity_is_the_papers():
    p = Params()
    T = float(cone_torque_capacity(p.cone_friction, p.cone_radius, p.cone_angle, p.axial_load))
    assert T == pytest.approx(40.925, abs=1e-3)  # the specification, Sec. S1.3 (docs/model.md)
    assert float(cone_torque_capacity(0.3, 0.0475, p.cone_angle, -350.0)) == 0.0  # withdrawn sleeve loads no cone


@settings(max_examples=200)
@given(st.floats(-1e3, 1e3), st.floats(0.0, 100.0), st.floats(1e-3, 10.0))
def test_friction_law_opposes_slip_and_is_bounded(slip, capacity, width):
    T = float(cone_torque(slip, capacity, width))
    assert T * slip >= 0.0  # +T on the pinion, -T on the sleeve: the slip always loses energy
    assert abs(T) <= capacity + 1e-12
    assert float(cone_torque(-slip, capacity, width)) == pytest.approx(-T, abs=1e-12)


@pytest.mark.parametrize("which", ["up", "down"])
@pytest.mark.slow
def test_angular_momentum_balance(which, request):
    """Within each gear d p_psi / dt = T_m - rho_v T_load: the change equals the impulse, to round-off."""
    res = request.getfixturevalue(which)
    assert res.synchronised
    assert res.momentum_error < 1e-9


@pytest.mark.parametrize("which", ["up", "down"])
def test_sync_time_matches_the_rigid_closed_form(which, request):
    res = request.getfixturevalue(which)
    # compliance (input-shaft spring, the pinion rattling in its backlash) explains the rest
    assert res.sync_time == pytest.approx(res.rigid_sync_time, rel=0.03)
    assert (res.slip_at_engage > 0) == (which == "up")


def test_upshift_numbers(up):
    s = up.series
    # steady 2nd gear at the end: T_m back to 250 N m, output = T_m / rho_v(2) = 309.7 N m
    assert up.output_torque_after == pytest.approx(309.7, rel=0.03)
    assert up.output_torque_before > 2000 and up.torque_dip > up.output_torque_before
    # the sleeve ends at the 2nd-gear pinion speed, 0.1284 of where the motor started (less what it lost)
    final = s["motor_speed"][-1]
    assert final == pytest.approx(s["side_speed"][-1], rel=1e-2)
    assert max(up.peak_lock_force) > max(up.steady_mesh_force)  # re-engagement: teeth cross the backlash
    # friction opposes the slip at every sample of the synchronisation
    slipping = s["mode"] == 1
    assert np.all(s["cone_torque"][slipping] * (s["sleeve_speed"] - s["pinion_speed"])[slipping] >= 0)


# each example is a 0.3 s shift (~2 s): a few random schedules, no shrinking
@settings(max_examples=4, deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.floats(0.005, 0.03), st.floats(0.0, 0.02), st.floats(0.0, 0.03), st.floats(900.0, 2000.0))
@pytest.mark.slow
def test_friction_never_accelerates_the_slip_over_schedules(down_at, gap, neutral, load):
    sched = Schedule(ramp_down=down_at, release=down_at + gap, engage=down_at + gap + neutral, end=0.3)
    res = shift(Params(axial_load=load), gear_from=1, gear_to=2, rpm=3000.0, schedule=sched)
    s = res.series
    slipping = s["mode"] == 1
    assert np.all(s["cone_torque"][slipping] * (s["sleeve_speed"] - s["pinion_speed"])[slipping] >= 0)
    engaged = slipping & (s["t"] >= sched.engage)
    slip = np.abs(s["sleeve_speed"] - s["side_speed"])[engaged]
    # (the slip itself may grow for a moment: a release without a torque ramp leaves the input
    # spring wound, and it spins the sleeve up; that is the spring, not the friction)
    assert res.synchronised and slip[-1] < slip[0]
    assert res.momentum_error < 1e-9


def test_bad_schedules_and_gears_are_refused():
    with pytest.raises(ParameterError, match="overlaps"):
        Schedule(release=0.05, engage=0.04)
    with pytest.raises(ParameterError, match="ramp_down"):
        Schedule(ramp_down=0.05, release=0.04)
    with pytest.raises(ParameterError, match="must be a finite time >= 0"):
        Schedule(engage=-1.0)
    with pytest.raises(ParameterError, match="NAME=SECONDS"):
        parse_schedule("engage:0.1")
    with pytest.raises(ParameterError, match="two different gears"):
        shift(gear_from=2, gear_to=2)
    with pytest.raises(ParameterError, match="does not exist"):
        shift(gear_from=1, gear_to=3)
    with pytest.raises(ParameterError, match="axial_load"):
        Params(axial_load=-350.0)


def test_cli_shift(tmp_path, capsys):
    out = tmp_path / "s.nc"
    code = main(["shift", "--from", "1", "--to", "2", "--rpm", "3000", "--axial-load", "1400", "--out", str(out),
                 "--plot", str(tmp_path / "s.png")])
    assert code == 0 and out.exists() and (tmp_path / "s.png").exists()
    text = capsys.readouterr().out
    assert "synchronised in" in text and "momentum" in text
    # not synchronised by the end: flagged, results kept, exit 3
    code = main(["shift", "--rpm", "3000", "--schedule", "end=0.1", "--out", str(tmp_path / "n.nc")])
    assert code == 3 and (tmp_path / "n.nc").exists()
    assert "did not synchronise" in capsys.readouterr().err
    assert main(["shift", "--schedule", "engage=0.01,release=0.02", "--out", str(tmp_path / "b.nc")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "overlaps" in err[0]


@pytest.mark.slow
def test_fig6_accelerations_match_simulate():
    from jaxgear.studies.accelerations import shaft_accelerations
    from jaxgear.studies.simulation import simulate

    ds = shaft_accelerations(gears=(1,), rpm=[1750.0])
    sim = simulate(Params(), gear=1, rpm=1750.0)
    # input shaft = p_1 (row 0 of rms_acceleration), output = g0 (row 3)
    np.testing.assert_allclose(ds["rms_acceleration"].sel(gear=1, rpm=1750.0, shaft="input").values,
                               [sim.objective(f"rms_acc_{a}_p") for a in "xyz"], rtol=1e-12)
    np.testing.assert_allclose(ds["rms_acceleration"].sel(gear=1, rpm=1750.0, shaft="output").values,
                               [sim.objective(f"rms_acc_{a}_g0") for a in "xyz"], rtol=1e-12)
    # identical isotropic supports: x : y : z of a body follow its line of action (specification S6, docs/model.md)
    v = ds["rms_acceleration"].sel(gear=1, rpm=1750.0, shaft="input").values
    assert v[1] / v[0] == pytest.approx(0.884 / 0.296, rel=0.05)


def test_schedule_defaults_are_valid():
    s = Schedule()
    assert s.ramp_down <= s.release <= s.engage < s.end
    assert math.isfinite(parse_schedule("ramp_up=0.03").ramp_up)


@pytest.mark.slow
def test_sync_time_sensitivity_to_axial_load():
    from jaxgear.studies.shift import shift_sensitivity

    res = shift_sensitivity(FAST, gear_from=1, gear_to=2, rpm=3000.0, names=("axial_load",))
    row = res["axial_load"]
    assert row["closed_form_sync_time"] == -1.0
    assert row["secant_sync_time"] == pytest.approx(-1.0, abs=0.05)  # the trend: t ~ 1 / P
    assert math.isfinite(row["local_sync_time"]) and row["local_sync_time"] < 0
    assert abs(row["secant_torque_dip"]) < 1e-6  # the dip happens at the release, before the cone is loaded
