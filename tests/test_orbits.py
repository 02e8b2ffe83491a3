"""Periodic orbits: Newton's convergence, the closed-form multipliers of the linear branch, and the gear pair's
frequency response followed around its fold (the jumps of both sweep directions, the grazing points)."""

import numpy as np
import pytest

from jaxgear import GearPair, GearPairParams
from jaxgear.models.gear_pair import non_impact_amplitude
from jaxgear.params import ParameterError
from jaxgear.studies.orbits import ShootingFailed, doubled_orbit, follow_branch, period_map, settle, shoot
from jaxgear.studies.sweep import bifurcation

# the softening pair of tests/test_pair.py: the sweeps disagree in a band below resonance
PAIR = GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02)
STEPS = 128


def _grazing_frequencies(p):
    """Where the linear response's amplitude equals the mean load, A(W) = F_m: its roots around resonance."""
    W = np.linspace(0.5, 1.5, 200001)
    f = non_impact_amplitude(p, W) - p.mean_force
    i = np.nonzero(np.sign(f[1:]) != np.sign(f[:-1]))[0]
    return W[i] - f[i] * (W[i + 1] - W[i]) / (f[i + 1] - f[i])


def test_newton_converges_quadratically_from_a_perturbed_orbit():
    model = GearPair(PAIR.replace(frequency=1.3))
    orbit = shoot(model, "frequency", 1.3, np.array([1.1, 0.0]), steps=STEPS, tol=1e-13)
    assert orbit.residual < 1e-13 and orbit.iterations <= 3  # linear in contact: one step, then rounding
    off = orbit.state + np.array([0.02, -0.01])
    again = shoot(model, "frequency", 1.3, off, steps=STEPS, tol=1e-13)
    np.testing.assert_allclose(again.state, orbit.state, rtol=0, atol=1e-12)
    # an impacting orbit (piecewise smooth): still converges, in a few steps
    imp = shoot(GearPair(PAIR.replace(frequency=1.0)), "frequency", 1.0, np.array([1.1, 0.0]), steps=STEPS)
    assert imp.residual < 1e-10 and imp.iterations < 15


def test_shooting_refuses_with_a_reason():
    with pytest.raises(ShootingFailed, match="Newton did not converge"):
        shoot(GearPair(PAIR.replace(frequency=1.0)), "frequency", 1.0, np.array([1.1, 0.0]), steps=STEPS, max_iter=1)
    with pytest.raises(ParameterError, match="periods"):
        shoot(GearPair(PAIR), "frequency", 1.0, np.array([1.1, 0.0]), steps=STEPS, periods=0)


@pytest.fixture(scope="module")
def branch():
    return follow_branch(GearPair(PAIR), "frequency", 1.2, 0.6, steps=STEPS, ds=0.02, ds_max=0.05)


def test_the_linear_branch_has_the_closed_form_multipliers(branch):
    """In contact (x > 1 all along) the pair is x'' + 2 zeta x' + x = F: mu = exp((-zeta +- i sqrt(1 - zeta^2)) T)."""
    W = branch["frequency"].values
    contact = branch["contact_margin_min"].values[:, 0] > 0.01
    assert contact.sum() >= 5
    z = PAIR.damping_ratio
    T = 2 * np.pi / W[contact]
    lam = -z + 1j * np.sqrt(1 - z**2)  # eigenvalue of the flow; the map of N RK4 steps has R(h lam)^N exactly
    hl = lam * T / STEPS
    rk4 = (1 + hl + hl**2 / 2 + hl**3 / 6 + hl**4 / 24) ** STEPS
    mods, angles = branch["multiplier_abs"].values[contact], branch["multiplier_angle"].values[contact]
    for k in (0, 1):
        np.testing.assert_allclose(mods[:, k], np.abs(rk4), rtol=1e-11)
        np.testing.assert_allclose(np.abs(angles[:, k]), np.abs(np.angle(rk4)), atol=1e-10)
        np.testing.assert_allclose(mods[:, k], np.exp(-z * T), rtol=1e-5)  # the flow's, to the RK4 error
    np.testing.assert_allclose(branch["ppv_X"].values[contact], 2 * non_impact_amplitude(PAIR, W[contact]),
                               rtol=1e-6)
    assert branch["stable"].values[contact].all()


def test_the_branch_grazes_where_the_linear_amplitude_reaches_the_load_and_folds_at_the_jump(branch):
    labels = list(branch["bifurcation"].values)
    W = branch["frequency"].values
    graze = W[[i for i, s in enumerate(labels) if s == "grazing"]]
    folds = W[[i for i, s in enumerate(labels) if s == "fold"]]
    lo, hi = _grazing_frequencies(PAIR)
    # the non-impact branch grazes at both ends of the band, where its amplitude reaches the mean load
    assert graze.size == 2 and branch.attrs["stop_reason"].startswith("left the range")
    assert ((W >= 0.6) & (W <= 1.2)).all(), (labels, branch.attrs)
    assert np.min(np.abs(graze - hi)) < 1e-5 and np.min(np.abs(graze - lo)) < 1e-5, (graze, lo, hi)
    # impacting from the upper grazing down to the first fold (stable), unstable back up to a second fold next to the
    # lower grazing, where the branch joins the non-impact one again: the saddle between the two attractors
    assert folds.size == 2, folds
    i1, i2 = (i for i, s in enumerate(labels) if s == "fold")
    stable = branch["stable"].values
    assert stable[:i1].all() and not stable[i1 + 1 : i2].any() and stable[i2 + 1 :].all()
    assert folds[0] < lo < folds[1] < hi
    # the brute-force sweeps jump where the branch folds: down at the first fold, up at the second
    grid = np.linspace(0.6, 1.2, 121)
    ds = bifurcation(GearPair(PAIR), param="frequency", values=grid, sweep="both")
    fwd, bwd = ds["ppv_X"].isel(direction=0).values, ds["ppv_X"].isel(direction=1).values
    jump_up = grid[np.argmax(np.abs(np.diff(fwd)))]  # the last point of the forward sweep before its jump
    jump_down = grid[np.argmax(np.abs(np.diff(bwd))) + 1]  # the last point of the backward sweep before its jump
    step = grid[1] - grid[0]
    assert folds[1] - step <= jump_up <= folds[1], (jump_up, folds)
    assert folds[0] <= jump_down <= folds[0] + step, (jump_down, folds)


@pytest.mark.slow
def test_a_period_doubling_switches_onto_the_period_two_branch_born_there():
    """The pair with F_a = 0.2 and a smooth dead zone: its period-1 orbit doubles near W = 1.8; the period-2 orbits
    found from there obey the flip normal form, and the branch they start is the brute-force attractor."""
    model = GearPair(GearPairParams(force_amplitude=0.2, deadzone="smooth", deadzone_width=0.1))
    one = follow_branch(model, "frequency", 2.0, 1.2, ds=0.02, ds_max=0.05)
    labels = list(one["bifurcation"].values)
    i = labels.index("period-doubling")
    w_pd = float(one["frequency"].values[i])
    assert 1.75 < w_pd < 1.85 and not one["stable"].values[i + 1]  # the period-1 orbit is unstable below
    orbits = [doubled_orbit(model, one, amplitude=a) for a in (2e-2, 1e-2)]
    offsets = np.array([o.value - w_pd for o in orbits])
    assert np.all(offsets < 0)  # born on the side where the period-1 orbit is unstable: supercritical
    assert 3.6 < offsets[0] / offsets[1] < 4.4  # lam - lam* = kappa a^2
    # the leading multiplier leaves +1 (the square of the -1 at lam*) as a^2 too
    gaps = np.array([1 - abs(o.multipliers[0]) for o in orbits])
    assert np.all(gaps > 0) and 3.6 < gaps[0] / gaps[1] < 4.4
    for o, a in zip(orbits, (2e-2, 1e-2)):
        assert o.periods == 2 and o.residual < 1e-10 and o.stable
        # a genuine period-2 orbit: one period takes it across the doubled orbit, about 2 a of its size away
        step = np.linalg.norm(np.asarray(period_map(model, "frequency", 1, STEPS, o.state, o.value)) - o.state)
        assert 1.6 < step / (a * np.linalg.norm(one["section_state"].values[i])) < 2.4
    two = follow_branch(model, "frequency", orbits[1].value, 1.2, periods=2, y0=orbits[1].state, ds=0.01,
                        ds_max=0.05)
    k = int(np.argmin(np.abs(two["frequency"].values - 1.7)))
    w = float(two["frequency"].values[k])
    assert two["stable"].values[k]
    y = settle(model, "frequency", w, STEPS, transient=600)
    images = [two["section_state"].values[k], np.asarray(period_map(model, "frequency", 1, STEPS,
                                                                     two["section_state"].values[k], w))]
    assert min(np.max(np.abs(y - im)) for im in images) < 1e-6
    with pytest.raises(ParameterError, match="is not a period doubling"):
        doubled_orbit(model, one, point=0)
    for bad in (dict(point="3"), dict(amplitude="0.01"), dict(amplitude=1.5), dict(point=10**6)):
        with pytest.raises(ParameterError, match="is not"):
            doubled_orbit(model, one, **bad)
    # the exact dead zone's doubling sits at a corner of the map: refused, not guessed
    exact = follow_branch(GearPair(GearPairParams(force_amplitude=0.2)), "frequency", 2.0, 1.2, ds=0.02, ds_max=0.05)
    with pytest.raises(ShootingFailed, match="flip normal form"):
        doubled_orbit(GearPair(GearPairParams(force_amplitude=0.2)), exact, amplitude=1e-2)


def test_the_continuation_command(tmp_path):
    from jaxgear.cli import main

    out, fig = tmp_path / "branch.nc", tmp_path / "branch.png"
    pair = ["--model", "gear_pair", "--set", "mean_force=0.1", "--set", "force_amplitude=0.02"]
    assert main(["continuation", *pair, "--param", "frequency", "--values", "1.2:1.0", "--out", str(out),
                 "--plot", str(fig)]) == 0
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert list(ds["bifurcation"].values).count("grazing") == 1 and ds["stable"].values.all()  # no fold above 1
        assert set(ds.data_vars) >= {"multiplier_abs", "multiplier_angle", "stable", "bifurcation", "ppv_X", "section_state"}
        assert all("long_name" in v.attrs for v in ds.variables.values())  # CF: every variable says what it is
        assert all("units" in v.attrs for n, v in ds.variables.items() if v.dtype.kind in "fi" and n != "section_state")
    assert fig.stat().st_size > 0
    assert main(["continuation", *pair, "--param", "frequency", "--values", "1.3", "--out", str(tmp_path / "x.nc")]) == 2
    assert main(["continuation", *pair, "--param", "frequency", "--values", "1.2:1.0", "--out", str(out)]) == 2  # exists
    # the period-2 branch born at a period doubling, in a file and in the figure of its own
    smooth = ["--model", "gear_pair", "--set", "force_amplitude=0.2", "--set", "deadzone=smooth", "--set",
              "deadzone_width=0.1"]
    doubled, fig2 = tmp_path / "doubled.nc", tmp_path / "doubled.png"
    assert main(["continuation", *smooth, "--param", "frequency", "--values", "2.0:1.6", "--out",
                 str(tmp_path / "one.nc"), "--doubled-out", str(doubled), "--plot", str(fig2)]) == 0
    with xr.open_dataset(doubled) as ds:
        assert ds.attrs["periods"] == 2 and ds["frequency"].values.max() < 1.7975 and ds["stable"].values.all()
    assert fig2.stat().st_size > 0
    # no doubling on the branch: said, and nothing written under that name
    none = tmp_path / "none.nc"
    assert main(["continuation", *pair, "--param", "frequency", "--values", "1.2:1.1", "--out",
                 str(tmp_path / "b2.nc"), "--doubled-out", str(none)]) == 0
    assert not none.exists()


@pytest.mark.slow
def test_a_twenty_dof_orbit_is_the_attractor_of_the_sweep_with_the_monodromy_of_the_flow():
    """2nd gear at 17000 rpm (periodic): the orbit of one intermediate-shaft revolution (z_g2 mesh periods, the
    forcing's common period) by shooting from a transient. Its section samples are the sweep's Poincare samples;
    its monodromy matrix (AD through the steps) is the map's finite-difference derivative; no tangent of the
    sweep's exponent grows faster than its leading multiplier allows."""
    import jax.numpy as jnp

    import jaxgear as jg
    from jaxgear import integrate
    from jaxgear.models import twospeed
    from jaxgear.studies.orbits import period_map, settle
    from jaxgear.studies.orbits.shooting import map_and_jacobian

    rpm = 17000.0
    model = jg.TwoSpeed(gear=2, rpm=rpm)
    z = int(model.params.gear_teeth_2)
    steps = int(model.default_steps())
    orbit = shoot(model, "rpm", rpm, settle(model, "rpm", rpm, steps), periods=z, steps=steps)
    assert orbit.residual < 1e-10 and orbit.stable and orbit.multipliers.size == 36  # rigid mode, sleeve angle, rates
    args = model.prepare(model.arrays())
    T = float(twospeed.mesh_period(model.params, 2, rpm))
    ds = jg.bifurcation(model, rpm=[rpm], sweep="independent", lyapunov=True)
    rec = integrate.record(model.vector_field, args, jnp.asarray(orbit.state), 0.0, T, steps, z, observe=model.observe)
    cycle = np.asarray(rec.poincare)[:, 0]
    # a brute-force transient reaches it slowly (~7.8 1/s, measured; docs/continuation.md): to 1e-4 after the sweep's
    # 0.1 s, to rounding after 2.1 s (440 revolutions)
    samples = ds["Xm2"].values.ravel()
    assert min(np.max(np.abs(samples - np.resize(np.roll(cycle, -k), samples.size))) for k in range(z)) < 1e-4
    long = jg.simulate(model, transient=440 * z, periods=z, steps=steps)
    np.testing.assert_allclose(np.asarray(long.poincare_X)[:, 0], cycle, rtol=0, atol=1e-10)
    _, M, _ = map_and_jacobian(model, "rpm", z, steps, jnp.asarray(orbit.state), rpm)
    y = jnp.asarray(orbit.state)
    for d in (model.tangent_start(args), jnp.zeros(40).at[20:].set(model.tangent_start(args)[:20] / T)):
        eps = 1e-4
        fd = (period_map(model, "rpm", z, steps, y + eps * d, rpm) - period_map(model, "rpm", z, steps, y - eps * d, rpm))
        np.testing.assert_allclose(np.asarray(M) @ np.asarray(d), np.asarray(fd) / (2 * eps), rtol=0,
                                   atol=1e-6 * float(jnp.abs(fd / (2 * eps)).max()))
    floquet = np.log(np.abs(orbit.multipliers[0])) / (z * T)
    assert float(ds["mle"].values.ravel()[0]) < floquet + 15.0  # finite-time scatter of the exponent: ~10 1/s


@pytest.mark.slow
def test_the_continuation_command_on_the_transmission_and_its_refusals(tmp_path, capsys):
    from jaxgear.cli import main

    out = tmp_path / "b.nc"
    assert main(["continuation", "--gear", "2", "--param", "rpm", "--values", "17000:16950:2", "--period", "34",
                 "--out", str(out)]) == 0
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert ds.attrs["param"] == "rpm" and ds.attrs["periods"] == 34 and ds["stable"].values.all()
        assert ds["rpm"].values.min() >= 16950 and ds.sizes["point"] >= 2
    for bad, word in ((["--values", "17000:17000"], "different"), (["--values", "17000:16950", "--period", "0"],
                      "--period"), (["--values", "a:b"], "numbers"), (["--values", "17000:16950", "--param", "nope"],
                      "unknown parameter"), (["--values", "17000:16950", "--ds-min", "0"], "--ds-min")):
        capsys.readouterr()
        args = ["continuation", "--gear", "2", "--param", "rpm", *bad, "--out", str(tmp_path / "x.nc")]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert word in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_grazing_is_located_where_the_margin_crosses_and_a_jump_is_not_one():
    """The bisection of a step: a margin that crosses zero continuously is located there; one that jumps (the
    corrector moved to another branch inside the step) gives no point, so the step is retried shorter."""
    from jaxgear.studies.orbits.branch import _locate

    class Point:  # what the test functions read of an accepted point
        def __init__(self, s):
            self.s, self.mu, self.tangent = s, np.array([0.5 + 0.0j]), np.array([0.0, 1.0])

    def run(margin):
        def measures(p):
            return None, None, None, np.array([[margin(p.s)]])

        base, end = Point(0.0), Point(1.0)
        return _locate(lambda b, h: Point(h), (base, measures(base)), 1.0, "grazing", 0, measures,
                       (end, measures(end)), rtol=1e-6)

    p, _, h = run(lambda s: s - 0.3)
    assert abs(h - 0.3) < 1e-5 and p.s >= 0.3
    assert run(lambda s: -1.0 if s < 0.3 else 0.5)[0] is None
