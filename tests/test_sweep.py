"""Batched sweeps: the batch changes nothing, continuation shows proven hysteresis, chunks match one chain."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear import GearPair, bifurcation
from jaxgear.models.gear_pair import GearPairParams, non_impact_amplitude
from jaxgear.params import ParameterError
from jaxgear.placement import layout
from jaxgear.studies.sweep.grid import make_grid
from jaxgear.studies.sweep.modes import run_chains

BOTH = ("forward", "backward")

# Kahraman-Singh pair, softening backlash resonance: the non-impact branch (A < F_m) is exact
PAIR = GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02)
FREQ = np.linspace(0.6, 1.4, 41)


@pytest.fixture(scope="module")
def pair_both():
    return bifurcation(GearPair(PAIR), param="frequency", values=FREQ, sweep="both", chain="sequential")


@pytest.mark.slow
def test_batched_point_equals_simulate():
    rpm = np.array([3000.0, 3200.0, 17000.0])
    ds = bifurcation(gear=2, rpm=rpm, transient=150, periods=68)
    for i, r in enumerate(rpm):
        sim = jg.simulate(gear=2, rpm=r, transient=150, periods=68)
        np.testing.assert_allclose(ds["Xm2"].values[i], np.asarray(sim.poincare_X[:, 0]), rtol=0, atol=1e-10)
        np.testing.assert_allclose(ds["Xm0_dot"].values[i], np.asarray(sim.poincare_Xdot[:, 1]), rtol=0, atol=1e-10)
        np.testing.assert_allclose(float(ds["ppv_Xm2"][i]), float(sim.ppv[0]), rtol=1e-10)
        np.testing.assert_allclose(float(ds["rms_Xm0"][i]), float(sim.rms[1]), rtol=1e-10)


def test_forward_and_backward_sweeps_show_the_proven_hysteresis(pair_both):
    A = non_impact_amplitude(PAIR, FREQ)
    half_ppv = pair_both["ppv_X"].values / 2  # (direction, frequency)
    no_impact = A < PAIR.mean_force  # the linear branch exists and is an attractor there
    # wherever the forward sweep stays out of impact it follows the analytic branch exactly
    fwd_linear = no_impact & (half_ppv[0] < PAIR.mean_force)
    np.testing.assert_allclose(half_ppv[0][fwd_linear], A[fwd_linear], rtol=5e-3)
    # hysteresis: a band where the backward sweep rides the impacting branch on top of an existing linear one
    bistable = no_impact & (half_ppv[1] > 1.5 * A)
    assert bistable.sum() >= 4
    assert np.all(np.abs(half_ppv[0][bistable] - A[bistable]) < 5e-3 * A[bistable])
    band = FREQ[bistable]
    assert 0.75 < band.min() and band.max() < 0.95  # below the linear resonance: a softening system
    # outside the band both directions agree
    agree = ~bistable
    np.testing.assert_allclose(half_ppv[0][agree], half_ppv[1][agree], rtol=1e-3)


def test_ensemble_finds_both_attractors_in_the_band(pair_both):
    ds = bifurcation(GearPair(PAIR), param="frequency", values=np.array([0.7, 0.85, 1.3]),
                     sweep="ensemble", members=16, seed=1)
    np.testing.assert_array_equal(ds["n_attractors"].values, [1, 2, 1])


@pytest.mark.slow
def test_chunked_continuation_matches_one_chain_away_from_seams():
    rpm = np.linspace(2000.0, 5000.0, 24)
    kw = dict(gear=2, rpm=rpm, sweep="forward", transient=120, periods=68)
    one = bifurcation(chunks=1, **kw)
    three = bifurcation(chunks=3, overlap=3, **kw)
    # each chunk restarts 3 points early from equilibrium; once its transient has passed,
    # regular branches coincide with the single chain's
    regular = (one["regime"].values != "irregular") & (three["regime"].values != "irregular")
    assert regular.sum() >= 8
    np.testing.assert_allclose(three["ppv_Xm2"].values[regular], one["ppv_Xm2"].values[regular], rtol=2e-3)
    np.testing.assert_allclose(three["rms_Xm0"].values[regular], one["rms_Xm0"].values[regular], rtol=2e-4)


@pytest.mark.slow
def test_parameter_axis_and_two_dimensional_grid():
    ds = bifurcation(gear=2, rpm=np.array([3000.0, 3500.0]), param="bearing_stiffness",
                     values=np.array([1e7, 3.5e7, 1e8]), transient=60, periods=34)
    assert ds["ppv_Xm2"].dims == ("bearing_stiffness", "rpm") and ds["Xm2"].shape == (3, 2, 34)
    sim = jg.simulate(jg.Params(bearing_stiffness=1e8), gear=2, rpm=3500.0, transient=60, periods=34)
    np.testing.assert_allclose(ds["Xm2"].values[2, 1], np.asarray(sim.poincare_X[:, 0]), atol=1e-10)


@pytest.mark.slow
def test_failed_points_are_flagged_and_masked_without_touching_the_rest():
    # 48 steps per mesh period is stable at 12000 rpm (h = 1.2 us) but not at 3000 rpm (4.65 us)
    ds = bifurcation(gear=2, rpm=np.array([3000.0, 12000.0]), steps=48, transient=50,
                     periods=20)
    assert list(ds["status"].values) == ["diverged", "ok"]
    assert np.isnan(ds["ppv_Xm2"].values[0]) and np.all(np.isnan(ds["Xm2"].values[0]))
    assert np.isfinite(ds["ppv_Xm2"].values[1]) and ds["regime"].values[0] == "failed"
    assert ds.attrs["n_failed"] == 1
    # a continuation restarts from equilibrium after a failure
    fwd = bifurcation(gear=2, rpm=np.array([3000.0, 12000.0, 12500.0]), steps=48,
                      transient=50, periods=20, sweep="forward")
    assert list(fwd["status"].values) == ["diverged", "ok", "ok"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(rpm=[3000.0], sweep="sideways"), "is not a sweep mode"),
        (dict(rpm=[3000.0], param="bering_stiffness", values=[1e7]), "did you mean 'bearing_stiffness'"),
        (dict(rpm=[3000.0], param="bearing_stiffness", values=[-1.0]), "bearing_stiffness = array[1] N/m is not allowed"),
        (dict(rpm=[3000.0], param="gear_teeth_2", values=[30.0]), "cannot be a sweep axis"),
        (dict(rpm=[-3000.0]), "rpm"),
        (dict(rpm=[3000.0], gear=3), "gear = 3 does not exist"),
        (dict(rpm=None), "rpm is required"),
        (dict(rpm=[3000.0], param="tvms_ratio"), "param and values go together"),
    ],
)
def test_bad_sweeps_are_refused(kwargs, message):
    with pytest.raises(ParameterError) as err:
        bifurcation(**kwargs)
    assert message in str(err.value)


def test_lyapunov_exponent_of_the_linear_branch_is_minus_zeta():
    # on the non-impact branch with constant stiffness the pair is a damped linear oscillator:
    # both exponents are -zeta (per unit tau), whatever the forcing
    ds = bifurcation(GearPair(PAIR), param="frequency", values=np.array([0.6, 1.3]), lyapunov=True,
                     periods=400)
    np.testing.assert_allclose(ds["mle"].values, -PAIR.damping_ratio, rtol=1e-3)
    assert list(ds["regime"].values) == ["periodic-1", "periodic-1"]


@pytest.mark.slow
def test_gearbox_exponent_separates_regular_and_chaotic_points():
    ds = bifurcation(gear=2, rpm=np.array([2000.0, 8000.0]), lyapunov=True)
    mle = ds["mle"].values
    assert mle[0] < 0 and mle[1] > 1000  # specification S7 (docs/model.md): ~ -40 1/s regular, 3200 1/s at 8000 rpm
    assert ds["regime"].values[1] == "chaotic" and ds["regime"].values[0].startswith("periodic")
    np.testing.assert_allclose(ds["mle_per_period"].values, mle * 60 / (86 * np.array([2000.0, 8000.0])), rtol=1e-12)


@pytest.mark.devices(2)
@pytest.mark.slow
def test_chunks_stepped_side_by_side_equal_each_chunk_alone():
    """16 chunks on 2 devices: 8 chains per device run as the lanes of one scan, each with its own step counts
    (the first pass alone, no seam recomputed: each chunk from its own start)."""
    rpm = np.concatenate([np.linspace(2500.0, 3000.0, 16), np.linspace(17000.0, 17310.0, 16)])  # mixed step counts
    model = jg.TwoSpeed(gear=2).float64()

    def raw(speeds, chunks):
        grid = make_grid(model, speeds, None, None, 40, None)
        return run_chains(model, None, grid, 34, 1, ("forward",), True, chunks, 0, False, verify=False)

    side, facts = raw(rpm, 16)
    assert facts["chain_pieces"] == 16
    grid = make_grid(model, rpm, None, None, 40, None)
    work = (grid.steps[0] * (grid.transient_continued[0] + 34)).astype(float)
    pieces = layout.axis_pieces(work, 16)
    for c in (2, 12):  # a low-speed chunk (its own step counts) and a high-speed one
        a, b = pieces[c]
        alone = raw(rpm[a:b], 1)[0]
        for name in ("maximum", "mean_square", "poincare"):
            x, y = side[name][0, 0, a:b], alone[name][0, 0]
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * float(np.abs(y).max()), err_msg=name)


def test_a_backward_sweep_alone_is_the_backward_half_of_both(pair_both):
    for kw in (dict(chain="sequential"), dict(chunks=4)):
        down = bifurcation(GearPair(PAIR), param="frequency", values=FREQ, sweep="backward", **kw)
        np.testing.assert_array_equal(down["regime"].values, pair_both["regime"].values[1])
        np.testing.assert_allclose(down["ppv_X"].values, pair_both["ppv_X"].values[1], rtol=1e-6)


def test_chains_cut_across_the_hysteresis_band_are_the_one_chain_at_every_point(pair_both):
    """The pair's softening band (W 0.80-0.90, two coexisting branches): pieces that start there from the initial
    state land on the other branch; their seams say so and they are run again from their neighbour's end."""
    model = GearPair(PAIR).float64()
    grid = make_grid(model, np.array([1.0]), FREQ, "frequency", None, None)
    first, _ = run_chains(model, "frequency", grid, model.default_record(), 1, ("forward", "backward"), False, 8, 2,
                          False, verify=False)
    unverified = (first["maximum"] - first["minimum"])[..., 0, 0]  # (direction, frequency)
    assert np.max(np.abs(unverified / pair_both["ppv_X"].values - 1)) > 0.1  # the first pass alone is off-branch
    for chunks in (4, 8):
        ds = bifurcation(GearPair(PAIR), param="frequency", values=FREQ, sweep="both", chunks=chunks)
        assert ds.attrs["chain_pieces"] == chunks and ds.attrs["seams_recomputed"] >= 1
        np.testing.assert_array_equal(ds["regime"].values, pair_both["regime"].values)
        np.testing.assert_allclose(ds["ppv_X"].values, pair_both["ppv_X"].values, rtol=1e-6)


def test_the_engine_cuts_a_chain_into_pieces_of_equal_work_where_that_pays():
    work = np.concatenate([np.full(20, 8.0), np.full(180, 1.0)])  # low speeds cost 8x a high one
    pieces = layout.axis_pieces(work, 4)
    assert pieces[0][0] == 0 and pieces[-1][1] == 200 and all(p[1] == q[0] for p, q in zip(pieces, pieces[1:]))
    shares = [work[a:b].sum() for a, b in pieces]
    assert max(shares) - min(shares) <= 8.0 and pieces[0][1] - pieces[0][0] < 15  # a short low-speed piece
    plan = layout.chains(pieces, BOTH, 3)
    for c in plan:  # each lead lies in its predecessor's core, just before its own core in the run's order
        if c.predecessor < 0:
            assert c.lead.size == 0
            continue
        before = plan[c.predecessor].core
        np.testing.assert_array_equal(c.lead, before[-c.lead.size :])
        assert abs(int(c.core[0]) - int(c.lead[-1])) == 1
    one = lambda plan: len(plan) == 2  # noqa: E731  one chain per direction
    assert one(layout.chain_plan(work, 1.5 * work, BOTH, 1, 2, 2, True, parallel=False))
    assert one(layout.chain_plan(work[:3], work[:3], BOTH, 1, 2, 2, True))  # too short to cut
    assert len(layout.chain_plan(work, 1.5 * work, BOTH, 1, 2, 2, True, pieces=6)) == 12
    flat = np.ones(1000)  # points of equal cost: the lanes side by side wait for nobody
    assert len(layout.chain_plan(flat, 1.5 * flat, BOTH, 1, 2, 2, True)) > 2
    assert one(layout.chain_plan(flat, 1.5 * flat, BOTH, 1, 2, 2, False))  # without the lane engine: no side by side
    assert one(layout.chain_plan(flat, 1.5 * flat, BOTH, 1, 0, 2, True))  # no overlap, no seam to check: not cut
    down = layout.chains(layout.axis_pieces(flat[:7], 2), ("backward",), 2)  # a backward sweep alone runs down
    assert list(down[1].core) == [6, 5, 4] and list(down[0].core) == [3, 2, 1, 0] and down[0].predecessor == 1


@pytest.mark.parametrize("kwargs, message", [
    (dict(chain="sideways"), "is not a way to run a continuation"),
    (dict(chain="sequential", chunks=3), "not with chain = 'sequential'"),
    (dict(chunks=3, overlap=0), "overlap = 0 leaves the seams"),
    (dict(chain="parallel", sweep="independent"), "is for continuation sweeps"),
])
def test_bad_chains_are_refused(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        bifurcation(GearPair(PAIR), param="frequency", values=FREQ[:6], **{"sweep": "forward", **kwargs})




@pytest.mark.slow
def test_first_gear_chains_cut_across_its_hysteresis_band_follow_the_one_chain_both_ways():
    """1st gear, 12300-14100 rpm: the band between the folds at 12578 and 13712 rpm (docs/validation.md), where a
    piece started from the static equilibrium may sit on the other branch: every point keeps the one chain's regime."""
    kw = dict(gear=1, rpm=np.linspace(12300.0, 14100.0, 16), sweep="both")
    one = bifurcation(chain="sequential", **kw)
    cut = bifurcation(chunks=4, **kw)
    assert cut.attrs["chain_pieces"] == 4 and cut.attrs["seams_recomputed"] >= 1
    assert one.attrs["chain_pieces"] == 1 and one.attrs["seams_recomputed"] == 0
    np.testing.assert_array_equal(cut["regime"].values, one["regime"].values)
    jump = np.abs(np.diff(one["ppv_Xm1"].values, axis=1)).max(axis=1)
    assert np.all(jump > 1.0)  # each direction jumps between the branches (PPV 1.4 <-> 3.8 X)
    periodic = np.char.startswith(one["regime"].values.astype(str), "periodic")
    np.testing.assert_allclose(cut["ppv_Xm1"].values[periodic], one["ppv_Xm1"].values[periodic], rtol=1e-3)
