"""Figures a reader trusts at a glance: units on every axis, provenance in the file, CVD-safe colours,
the chaotic region outlined from a cleaned mask. Synthetic datasets shaped like the sweep's, no simulation."""

from __future__ import annotations

import re

import numpy as np
import pytest
import xarray as xr
from PIL import Image

from jaxgear import plot
from jaxgear.io import provenance

UNIT = re.compile(r"\(([^()]+)\)\s*$")  # a label ends with "(unit)"


def chaos_map(n_param=6, n_rpm=9, chaotic=None, param="bearing_stiffness", coord_units=True) -> xr.Dataset:
    """A map shaped like `jaxgear chaos-map`'s: mle and regime over (param, rpm), attrs like the sweep's."""
    values = np.geomspace(1e6, 8e9, n_param)
    rpm = np.linspace(3000.0, 6000.0, n_rpm)
    if chaotic is None:
        chaotic = np.zeros((n_param, n_rpm), dtype=bool)
        chaotic[1:4, 3:7] = True
        chaotic[5, 0] = True  # an isolated finite-time outlier
    mle = np.where(chaotic, 50.0, -30.0) + np.linspace(0, 1, n_param * n_rpm).reshape(n_param, n_rpm)
    regime = np.where(chaotic, "chaotic", "periodic-1")
    attrs = dict(model="twospeed", observables="Xm2,Xm0", speed_axis="rpm", sweep="independent", gear=2,
                 elapsed_s=1.0, n_points=int(n_param * n_rpm), n_failed=0, param=param,
                 param_bearing_stiffness=3.5e7, param_bearing_stiffness_units="N/m",
                 param_tvms_ratio=10.0, param_tvms_ratio_units="-")
    return xr.Dataset(
        {"mle": ((param, "rpm"), mle, {"units": "1/s", "long_name": "maximal Lyapunov exponent over the record"}),
         "mle_per_period": ((param, "rpm"), mle / 1000.0, {"units": "1"}),
         "regime": ((param, "rpm"), regime)},
        coords={param: (param, values, {"units": "N/m"} if coord_units else {}),
                "rpm": ("rpm", rpm, {"units": "rev/min", "long_name": "input (pinion) speed"})},
        attrs=attrs)


def bifurcation_over_param(n=7) -> xr.Dataset:
    """A one-speed sweep over bearing_stiffness with both directions, Poincare samples and mle."""
    values = np.linspace(1e7, 1e8, n)
    rng = np.random.default_rng(0)
    dims = ("direction", "bearing_stiffness")
    data = {}
    for name in ("Xm2", "Xm0"):
        data[name] = (dims + ("sample",), rng.normal(size=(2, n, 5)), {"units": "1"})
        data[name + "_dot"] = (dims + ("sample",), rng.normal(size=(2, n, 5)), {"units": "1"})
        for m in ("ppv", "rms", "mean"):
            data[f"{m}_{name}"] = (dims, rng.uniform(size=(2, n)), {"units": "1"})
    data["mle"] = (dims, rng.normal(size=(2, n)), {"units": "1/s"})
    return xr.Dataset(data, coords={"direction": ["forward", "backward"],
                                    "bearing_stiffness": ("bearing_stiffness", values, {"units": "N/m"})},
                      attrs=dict(model="twospeed", observables="Xm2,Xm0", speed_axis="rpm", sweep="both", gear=2,
                                 elapsed_s=1.0, n_points=2 * n, param="bearing_stiffness",
                                 param_bearing_stiffness=3.5e7, param_bearing_stiffness_units="N/m"))


def _labels(fig):
    out = []
    for ax in fig.axes:
        out += [t for t in (ax.get_xlabel(), ax.get_ylabel()) if t]
    return out


# --- labels ------------------------------------------------------------------------------------


def test_chaos_map_axes_name_the_parameter_and_its_unit(tmp_path, drawn):
    plot.chaos_map_figure(chaos_map(), tmp_path / "map.png")
    ax, cbar = drawn[0].axes
    assert ax.get_xlabel() == "input speed (rpm)"
    assert ax.get_ylabel() == "bearing stiffness (N/m)"
    assert cbar.get_ylabel() == "maximal Lyapunov exponent (1/s)"


def test_parameter_unit_falls_back_to_the_attributes_then_the_declaration():
    ds = chaos_map(coord_units=False)
    assert plot.unit_of(ds, "bearing_stiffness") == "N/m"  # param_bearing_stiffness_units
    bare = ds.copy()
    bare.attrs = {"param": "bearing_stiffness"}
    assert plot.unit_of(bare, "bearing_stiffness") == "N/m"  # jaxgear.params: number(3.5e7, "N/m", ...)
    assert plot.axis_label(bare, "tvms_ratio") == "tvms ratio (-)"
    gear_pair = xr.Dataset(coords={"frequency": [0.5, 1.0]}, attrs={"model": "gear_pair"})
    assert plot.axis_label(gear_pair, "frequency") == "frequency (-)"


def test_every_axis_of_the_maps_carries_a_unit(tmp_path, drawn):
    ds = chaos_map()
    plot.chaos_map_figure(ds, tmp_path / "a.png")
    plot.mle_curves_figure(ds, tmp_path / "b.png")
    from jaxgear.analysis.chaos import chaotic_fraction

    plot.chaos_sensitivity_figure(chaotic_fraction(ds, (3000, 6000)), tmp_path / "c.png", band=(3000, 6000))
    plot.bifurcation_figure(bifurcation_over_param(), tmp_path / "d.png")
    labels = [lab for fig in drawn for lab in _labels(fig)]
    assert len(labels) >= 12
    for lab in labels:
        assert UNIT.search(lab), f"no unit in axis label {lab!r}"
        assert "unit unknown" not in lab
    assert "bearing stiffness (N/m)" in labels
    assert "RMS Xm2 (-)" in labels
    legend = [t.get_text() for t in drawn[1].axes[0].get_legend().get_texts()]
    assert legend[0] == "bearing_stiffness = 1e+06 N/m"


# --- colours -----------------------------------------------------------------------------------


def test_the_exponent_map_is_drawn_in_a_cvd_safe_diverging_map_centred_at_zero(tmp_path, drawn):
    plot.chaos_map_figure(chaos_map(), tmp_path / "map.png")
    mesh = drawn[0].axes[0].collections[0]
    assert mesh.get_cmap().name == plot.EXPONENT_CMAP == "berlin"
    lo, hi = mesh.get_clim()
    assert lo == -hi


def test_line_colours_come_from_the_petroff_cycle(tmp_path, drawn):
    plot.bifurcation_figure(bifurcation_over_param(), tmp_path / "bif.png")
    import matplotlib.colors as mcolors

    ppv = drawn[0].axes[2]  # row 1 (PPV), first observable
    colours = {mcolors.to_hex(line.get_color()) for line in ppv.get_lines() if line.get_label() in ("forward", "backward")}
    assert colours == {plot.FORWARD, plot.BACKWARD}
    assert set(colours) <= set(plot.COLOURS)


# --- the chaotic region -------------------------------------------------------------------------


def test_an_isolated_chaotic_point_is_removed():
    m = np.zeros((5, 5), dtype=bool)
    m[2, 2] = True
    assert not plot.clean_chaos_mask(m).any()


def test_an_isolated_hole_is_filled():
    m = np.ones((5, 5), dtype=bool)
    m[2, 2] = False
    assert plot.clean_chaos_mask(m).all()


def test_a_solid_block_a_thin_window_and_a_pair_are_kept():
    m = np.zeros((8, 10), dtype=bool)
    m[1:4, 1:4] = True  # a block: its corners too
    m[:, 7] = True  # a window one speed step wide
    m[6, 2:4] = True  # two neighbouring points
    np.testing.assert_array_equal(plot.clean_chaos_mask(m), m)


def test_edges_and_corners_count_only_the_neighbours_inside():
    m = np.zeros((4, 4), dtype=bool)
    m[0, 0] = m[0, 3] = m[3, 1] = True  # a corner, a corner, an edge: all isolated
    assert not plot.clean_chaos_mask(m).any()
    full = np.ones((4, 4), dtype=bool)
    full[0, 0] = full[3, 2] = False  # holes at a corner and an edge
    assert plot.clean_chaos_mask(full).all()
    np.testing.assert_array_equal(plot.clean_chaos_mask(np.ones((1, 1), dtype=bool)), [[True]])
    np.testing.assert_array_equal(plot.clean_chaos_mask([[True, False, False, True, True]]),
                                  [[False, False, False, True, True]])


def test_the_map_outlines_the_cleaned_mask(tmp_path, drawn):
    ds = chaos_map()
    plot.chaos_map_figure(ds, tmp_path / "map.png")
    ax = drawn[0].axes[0]
    from matplotlib.contour import ContourSet

    outlines = [c for c in ax.collections if isinstance(c, ContourSet)]
    assert len(outlines) == 2  # white halo, black line
    (path,) = [p for p in outlines[1].get_paths() if len(p.vertices)]
    y = path.vertices[:, 1]
    assert y.max() < ds["bearing_stiffness"].values[5]  # the outlier of row 5 is not inside the outline
    marked = [line for line in ax.get_lines() if line.get_marker() == "x"]
    np.testing.assert_allclose(marked[0].get_xdata(), [3000.0])


# --- metadata and vector output -------------------------------------------------------------------


def test_png_metadata_names_version_command_and_parameters(tmp_path):
    p = plot.chaos_map_figure(chaos_map(), tmp_path / "map.png")
    info = Image.open(p).info
    assert info["Software"] == f"jaxgear {provenance.version()}"
    assert info["Source"] == provenance.command_line()
    assert "param_bearing_stiffness=35000000 N/m" in info["Description"]
    assert "param=bearing_stiffness" in info["Description"]
    assert info["Title"].startswith(f"jaxgear {provenance.version()} | twospeed, gear 2 | bearing_stiffness 1e+06-8e+09 N/m")


@pytest.mark.parametrize("suffix", [".svg", ".pdf"])
def test_vector_output_carries_the_version(tmp_path, suffix):
    p = plot.chaos_map_figure(chaos_map(), tmp_path / f"map{suffix}")
    data = p.read_bytes()
    assert data.startswith(b"<?xml" if suffix == ".svg" else b"%PDF")
    assert f"jaxgear {provenance.version()}".encode() in data
    assert b"param_bearing_stiffness=35000000 N/m" in data


def test_the_caption_is_short_and_drawn_at_the_bottom(tmp_path, drawn):
    ds = chaos_map()
    plot.chaos_map_figure(ds, tmp_path / "map.jpg")  # JPEG: no metadata, the caption only
    text = plot.caption(ds)
    assert text == (f"jaxgear {provenance.version()} · twospeed, gear 2 · bearing_stiffness 1e+06-8e+09 N/m (6)"
                    " · rpm 3000-6000 rpm (9)")
    (drawn_text,) = [t for t in drawn[0].texts if t.get_text() == text]
    assert drawn_text.get_position()[1] < 0.05 and drawn_text.get_fontsize() == 6


def test_the_shift_figure_labels_its_axes_with_units(tmp_path, drawn):
    t = np.linspace(0.0, 0.3, 50)
    series = {k: ("time", np.sin(t), {"units": u, "long_name": k.replace("_", " ")}) for k, u in (
        ("motor_speed", "rad/s"), ("sleeve_speed", "rad/s"), ("side_speed", "rad/s"), ("pinion_speed", "rad/s"),
        ("motor_torque", "N m"), ("cone_torque", "N m"), ("output_torque", "N m"), ("X_stage", "1"),
        ("X_final", "1"), ("force_stage", "N"), ("force_final", "N"))}
    attrs = dict(model="twospeed shift", gear_from=1, gear_to=2, rpm=3000.0, synchronised=1, lock_time=0.12,
                 sync_time=0.07, rigid_sync_time=0.07, torque_dip=3550.0, torque_hole=0.03,
                 schedule_ramp_down_s=0.01, schedule_release_s=0.02, schedule_engage_s=0.05, schedule_ramp_up_s=0.05,
                 peak_lock_force_stage=4e3, peak_lock_force_final=4e3, steady_mesh_force_stage=3e3,
                 steady_mesh_force_final=3e3, param_backlash=1e-4, param_backlash_units="m")
    ds = xr.Dataset(series, coords={"time": ("time", t, {"units": "s"})}, attrs=attrs)
    p = plot.shift_figure(ds, tmp_path / "shift.png")
    labels = _labels(drawn[0])
    assert labels and all(UNIT.search(lab) for lab in labels), labels
    assert "time (s)" in labels and "speed (rad/s)" in labels
    assert "param_backlash=0.0001 m" in Image.open(p).info["Description"]
