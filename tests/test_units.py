"""Normalised observables say what they are (issue 28 class 7): long names and figure axes carry the model's
meaning ("x_m2 / s (s = 40 um, half backlash)"), `physical_scale` turns them into metres; two-parameter
figures draw log axes for log-spaced values and the MLE with its regimes; a (parameter x speed) sweep holds
its band summaries. One short twospeed map (9 points) and gear-pair runs; the figures are inspected as drawn."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import jaxgear as jg
from jaxgear import GearPair, plot
from jaxgear.io import read_netcdf, simulation_dataset, write_netcdf
from jaxgear.models.gear_pair import GearPairParams
from jaxgear.studies.sweep.dataset import band_summaries, observable_meaning

PAIR = GearPairParams(damping_ratio=0.05, mean_force=0.1, force_amplitude=0.02)
MEANING = "x_m2 / s (s = 40 um, half backlash)"


class ScaledPair(GearPair):
    """The gear pair with a physical scale of its own (b = 10 um), for the metres of a simulation."""

    def observable_meaning(self, name):
        return "x / b (b = 10 um, half backlash)", 1e-5, "m"


@pytest.fixture(scope="module")
def gear2_map():
    """gear 2, 3 speeds x 3 log-spaced bearing stiffnesses, with exponents (very short records)."""
    return jg.bifurcation(gear=2, rpm=np.array([3000.0, 3100.0, 3200.0]), param="bearing_stiffness",
                          values=np.geomspace(1e7, 1e9, 3), transient=120, periods=34, lyapunov=True)


@pytest.fixture(scope="module")
def pair_log():
    """A log-spaced frequency sweep of the gear pair with exponents."""
    return jg.bifurcation(GearPair(PAIR), param="frequency", values=np.geomspace(0.6, 1.4, 7), lyapunov=True)


def _labels(fig):
    """Every axis label of a figure, its secondary axes and colour bars included, one line each."""
    out = []
    for ax in fig.axes:
        for a in [ax, *ax.child_axes]:
            out += [t.replace("\n", " ") for t in (a.get_xlabel(), a.get_ylabel()) if t]
    return out


# --- long names and the scale -------------------------------------------------------------------


def test_sweep_long_names_carry_the_meaning_and_the_scale(gear2_map, tmp_path):
    write_netcdf(gear2_map, tmp_path / "map.nc")
    ds = read_netcdf(tmp_path / "map.nc")  # what a reader of the file sees
    assert ds["ppv_Xm2"].attrs["long_name"] == f"PPV of {MEANING}"
    assert ds["rms_Xm2"].attrs["long_name"] == f"RMS (mean included) of {MEANING}"
    assert ds["Xm2"].attrs["long_name"] == f"{MEANING} at the Poincare section"
    for var in ("Xm2", "ppv_Xm2", "rms_Xm2", "mean_Xm2", "band_mean_rms_Xm2"):
        a = ds[var].attrs
        assert a["units"] == "1" and a["meaning"] == MEANING and "scale_factor" not in a
        assert float(a["physical_scale"]) == 4e-5 and a["physical_units"] == "m"
    assert "physical_scale" not in ds["Xm2_dot"].attrs  # a rate is not a deflection
    # x physical_scale is the deflection in metres, and reading does not rescale
    np.testing.assert_array_equal(ds["ppv_Xm2"].values, gear2_map["ppv_Xm2"].values)


def test_a_swept_scale_is_not_stated_as_fixed():
    m = jg.TwoSpeed(gear=2)
    assert observable_meaning(m, "Xm2") == (MEANING, 4e-5, "m")
    assert observable_meaning(m, "Xm2", "bearing_stiffness") == (MEANING, 4e-5, "m")
    assert observable_meaning(m, "Xm2", "rpm") == (MEANING, 4e-5, "m")
    assert observable_meaning(m, "Xm2", "backlash") == ("x_m2 / s (its scale varies with backlash)", None, "m")


def test_simulation_names_its_observables_and_gives_metres_beside(tmp_path, drawn):
    sim = jg.simulate(ScaledPair(PAIR))
    ds = simulation_dataset(sim)
    assert ds["X"].attrs["long_name"] == "x / b (b = 10 um, half backlash)"
    assert ds["ppv_X"].attrs["long_name"] == "PPV of x / b (b = 10 um, half backlash) over the record"
    assert ds["spectrum_X"].attrs["physical_scale"] == 1e-5
    assert ds["ppv_X_m"].attrs["units"] == "m"
    np.testing.assert_allclose(float(ds["ppv_X_m"]), float(ds["ppv_X"]) * 1e-5, rtol=1e-15)
    np.testing.assert_allclose(float(ds["rms_ac_X_m"]), float(ds["rms_ac_X"]) * 1e-5, rtol=1e-15)
    plain = simulation_dataset(jg.simulate(GearPair(PAIR)))  # no scale: no metres, the meaning still said
    assert plain["X"].attrs["long_name"] == "x / b (b: half backlash)" and "ppv_X_m" not in plain
    write_netcdf(ds, tmp_path / "sim.nc")
    plot.simulation_figure(read_netcdf(tmp_path / "sim.nc"), tmp_path / "sim.png")
    labels = _labels(drawn[0])
    assert "x / b (b = 10 um, half backlash)" in labels and "X (-)" not in labels
    assert "x (um)" in labels  # the time history's axis in micrometres
    (history,) = [ax for ax in drawn[0].axes if ax.child_axes]
    lo, hi = history.get_ylim()
    np.testing.assert_allclose(history.child_axes[0].get_ylim(), (lo * 10.0, hi * 10.0))


# --- figures ------------------------------------------------------------------------------------


def test_figure_axes_say_the_meaning_not_a_dash(gear2_map, tmp_path, drawn):
    one_speed = gear2_map.isel(rpm=[0])  # a parameter sweep at one speed
    plot.bifurcation_figure(one_speed, tmp_path / "a.png")
    plot.bifurcation_figure(gear2_map, tmp_path / "b.png")
    line, both = _labels(drawn[0]), _labels(drawn[1])
    assert f"PPV of {MEANING}" in line and f"RMS of {MEANING}" in line
    assert "PPV of x_m2 (um)" in line  # the PPV panel's micrometres
    assert f"PPV of {MEANING}" in both  # the 2-D map's colour bar
    assert not [lab for lab in line + both if lab.endswith("(-)") and "x_m" in lab.lower()]


def test_log_spaced_parameter_sweep_gets_a_log_axis_and_an_mle_panel_with_regimes(pair_log, tmp_path, drawn):
    assert plot.log_spaced(pair_log["frequency"].values)
    plot.bifurcation_figure(pair_log, tmp_path / "log.png")
    axes = drawn[0].axes
    assert len(axes) == 4 and all(ax.get_xscale() == "log" for ax in axes)
    mle = axes[3]
    assert mle.get_ylabel() == "MLE (1/tau)"
    marked = {line.get_label() for line in mle.get_lines() if line.get_label() in plot.REGIME_MARKS}
    expected = {plot.regime_class(r) for r in pair_log["regime"].values}
    assert marked == expected and marked
    assert mle.get_legend() is not None
    linear = pair_log.assign_coords(frequency=("frequency", np.linspace(0.6, 1.4, 7), pair_log["frequency"].attrs))
    assert not plot.log_spaced(linear["frequency"].values)
    plot.bifurcation_figure(linear, tmp_path / "lin.png")
    assert drawn[1].axes[-1].get_xscale() == "linear"


def test_two_dimensional_sweep_draws_the_exponent_map_on_a_log_parameter_axis(gear2_map, tmp_path, drawn):
    narrow = gear2_map.assign_coords(bearing_stiffness=("bearing_stiffness", np.geomspace(1e7, 4e7, 3),
                                                        gear2_map["bearing_stiffness"].attrs))  # 4x: only log-spaced
    plot.bifurcation_figure(narrow, tmp_path / "two.png")
    plot.chaos_map_figure(narrow, tmp_path / "map.png")
    ppv, mle = drawn[0].axes[:2]  # (their colour bars after them)
    assert ppv.get_yscale() == mle.get_yscale() == "log"
    assert mle.collections[0].get_cmap().name == plot.EXPONENT_CMAP
    assert drawn[1].axes[0].get_yscale() == "log"


def test_log_spacing_is_detected_from_the_values():
    assert plot.log_spaced(np.geomspace(1e7, 1e9, 5)) and plot.log_spaced(np.geomspace(5.0, 1.0, 4))
    assert not plot.log_spaced([1.0, 2.0, 4.0 * (1 + 1e-6)])
    assert not plot.log_spaced([1.0, 2.0]) and not plot.log_spaced([-1.0, -2.0, -4.0])
    assert not plot.log_spaced(np.linspace(1e7, 1e9, 5))


# --- band summaries -----------------------------------------------------------------------------


def _by_hand(ds, var):
    """Band mean, points and chaotic fraction per parameter value with numpy (failed points left out)."""
    v = ds[var].transpose("bearing_stiffness", "rpm").values
    ok = ds["status"].transpose("bearing_stiffness", "rpm").values == "ok"
    chaotic = ds["regime"].transpose("bearing_stiffness", "rpm").values == "chaotic"
    means, points, fractions = [], [], []
    for row, good, c in zip(v, ok, chaotic):
        keep = good & np.isfinite(row)
        means.append(row[keep].mean() if keep.any() else np.nan)
        points.append(int(good.sum()))
        fractions.append((c & good).sum() / good.sum() if good.any() else np.nan)
    return np.array(means), np.array(points), np.array(fractions)


def test_band_summaries_equal_a_hand_computation(gear2_map):
    ds = gear2_map
    for var in ("ppv_Xm2", "rms_Xm2", "ppv_Xm0", "rms_Xm0"):
        mean, points, fraction = _by_hand(ds, var)
        np.testing.assert_allclose(ds[f"band_mean_{var}"].values, mean, rtol=1e-14)
        np.testing.assert_array_equal(ds["band_points"].values, points)
        np.testing.assert_allclose(ds["chaotic_fraction"].values, fraction, rtol=1e-14)
    assert ds["band_mean_rms_Xm2"].dims == ("bearing_stiffness",)
    assert ds["band_mean_rms_Xm2"].attrs["long_name"] == f"mean over 3000-3200 rpm of RMS (mean included) of {MEANING}"
    assert ds["chaotic_fraction"].attrs["units"] == "1"
    # the question of the issue, without hand-written xarray: the stiffness of the least band-mean RMS
    best = float(ds["band_mean_rms_Xm2"].idxmin("bearing_stiffness"))
    assert best == float(ds["bearing_stiffness"].values[np.argmin(_by_hand(ds, "rms_Xm2")[0])])


def test_band_summaries_leave_failed_points_out(gear2_map):
    ds = gear2_map.copy(deep=True)
    status, regime, ppv = ds["status"].values.astype(object), ds["regime"].values.astype(object), ds["ppv_Xm2"].values
    status[0, 1], regime[0, 1], ppv[0, 1] = "diverged", "failed", np.nan  # one failed point in row 0
    status[1, :], regime[1, :], ppv[1, :] = "diverged", "failed", np.nan  # a row that failed whole
    regime[2, 0] = "chaotic"
    ds["status"] = (ds["status"].dims, status.astype(str))
    ds["regime"] = (ds["regime"].dims, regime.astype(str))
    ds["rms_Xm2"] = ds["rms_Xm2"].where(ds["status"] == "ok")
    out = band_summaries(ds)
    mean, points, fraction = _by_hand(out, "ppv_Xm2")
    np.testing.assert_array_equal(out["band_points"].values, [2, 0, 3])
    np.testing.assert_allclose(out["band_mean_ppv_Xm2"].values, mean, rtol=1e-14)
    assert np.isnan(out["band_mean_ppv_Xm2"].values[1]) and np.isnan(out["chaotic_fraction"].values[1])
    np.testing.assert_allclose(out["band_mean_ppv_Xm2"].values[0], np.mean(gear2_map["ppv_Xm2"].values[0, [0, 2]]))
    np.testing.assert_allclose(out["chaotic_fraction"].values, fraction)
    assert out["chaotic_fraction"].values[2] == pytest.approx(1 / 3)
    xr.testing.assert_identical(band_summaries(out), out)  # applied again: the same


def test_a_map_merged_from_chunks_keeps_its_band_summaries(gear2_map, tmp_path):
    from jaxgear.io.store import run_chunked

    values = gear2_map["bearing_stiffness"].values

    def run(part):  # each chunk as the sweep gives it: whole rows of the parameter axis
        return gear2_map.sel(bearing_stiffness=part)

    merged = run_chunked(run, "bearing_stiffness", values, 3, 1, tmp_path / "map.nc", dict(test="units"))
    for var in ("band_mean_ppv_Xm2", "band_mean_rms_Xm0", "band_points", "chaotic_fraction"):
        xr.testing.assert_identical(merged[var], gear2_map[var])
    back = read_netcdf(tmp_path / "map.nc")
    np.testing.assert_array_equal(band_summaries(back)["band_mean_rms_Xm2"].values, back["band_mean_rms_Xm2"].values)


def test_no_band_without_a_speed_band(pair_log, gear2_map):
    assert not [v for v in pair_log.data_vars if str(v).startswith("band_") or v == "chaotic_fraction"]
    summaries = [v for v in gear2_map.data_vars if str(v).startswith("band_") or v == "chaotic_fraction"]
    one_speed = gear2_map.isel(rpm=[0]).drop_vars(summaries)
    assert "band_points" not in band_summaries(one_speed)
