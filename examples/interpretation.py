"""The interpretation study: which reading of the paper reproduces which of its claims.

    .venv/bin/python examples/interpretation.py [--quick]

The paper leaves choices open that the project's specification had to make (its Sec. S9, in
docs/model.md). Each *reading* below is one such choice made the other way, as jaxgear options
or values (docs/model.md). Every reading is run on short grids, with the maximal Lyapunov
exponent, against three claims:

* **Fig. 17 / conclusion (4)**: a larger STE enlarges chaos. Chaotic fraction of 3000-15000 rpm
  in 2nd gear at E = 20, 120, 300 um; reproduced when the fraction at 300 um exceeds that at
  20 um by 0.1 or more.
* **Figs. 7-10**: chaos in 1st gear. Chaotic fraction of 14000-18000 rpm in 1st gear at
  E = 20 um; reproduced when it is above 0.
* **Fig. 15 / conclusion (2)**: at 11100 rpm (2nd gear), chaos for TVMS ratios k0/A_k below
  13.72 and regular motion above; reproduced when every ratio below is chaotic and every one
  above is not ("partly" when the chaotic share below exceeds the share above).

and the E/s scaling: the chaotic fraction of 3000-15000 rpm against E/s for three half
backlashes s (the dead zone matters through E/s: at E/s = 7.5 it is a small perturbation).

Each point integrates 60 + 68 mesh periods (the transient and a record of two shaft periods, as
the (speed x stiffness) map of examples/paper_lyapunov.py): the exponents carry a finite-time
scatter of about +-50 1/s, far below the 10^3 1/s of the chaotic band. Writes
results/examples/interpretation.nc and docs/figures/interpretation_scaling.png; examples/validate.py
turns them into the study's section of docs/validation.md.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

import jaxgear

jaxgear.placement.configure()  # one XLA device per core, before JAX starts
from jaxgear import Params, TwoSpeed, bifurcation  # noqa: E402
from jaxgear.analysis.chaos import chaotic_fraction  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402

OUT = Path("results/examples")
FIG = Path("docs/figures")

# (name, options as jaxgear parameters, factor on every STE amplitude: the reading of E, whether Fig. 17's
# sweep of E applies: not to a reading that fixes E)
READINGS = (
    ("the specification", {}, 1.0, True),
    ("damping gated by contact", {"gate_damping": True}, 1.0, True),
    ("no damping on the STE rate", {"ste_rate_damping": False}, 1.0, True),
    ("zeta = 0.03", {"mesh_damping_ratio": 0.03}, 1.0, True),
    ("zeta = 0.17", {"mesh_damping_ratio": 0.17}, 1.0, True),
    ("Table 1 C_m literal", {"mesh_damping_model": "table_literal"}, 1.0, True),
    ("E as peak-to-peak", {}, 0.5, True),
    ("STE on the gear-ratio mesh only", {"ste_meshes": "gear-ratio"}, 1.0, True),
    ("Eq. 3 without 2 pi", {"mesh_frequency_model": "eq3_literal"}, 1.0, True),
    ("TVMS in anti-phase with the STE", {"tvms_phase": np.pi}, 1.0, True),
    ("E = 4 um, TVMS in anti-phase", {"tvms_phase": np.pi}, 0.2, False),
)
STE = np.array([20e-6, 120e-6, 300e-6])  # Fig. 17's amplitudes (m)
BAND2, BAND1 = (3000.0, 15000.0), (14000.0, 18000.0)
THRESHOLD = 13.72  # Fig. 15's TVMS ratio
SCALING_BACKLASH = np.array([40e-6, 150e-6, 600e-6])  # half backlashes s (m)
SCALING_RATIO = np.array([0.25, 0.5, 1.0, 2.0, 4.0, 7.5])  # E / s
SHORT = dict(transient=60, periods=68)


def _fraction(ds, band):
    return chaotic_fraction(ds, band)["chaotic_fraction"].values


def study(n2: int, n1: int, n_ratio: int) -> xr.Dataset:
    rpm2, rpm1 = np.linspace(*BAND2, n2), np.linspace(*BAND1, n1)
    ratios = np.linspace(3.33, 20.0, n_ratio)
    names = [r[0] for r in READINGS]
    frac_e = np.full((len(READINGS), STE.size), np.nan)
    frac_1 = np.full(len(READINGS), np.nan)
    chaotic_tvms = np.zeros((len(READINGS), ratios.size), dtype=bool)
    mle_tvms = np.full((len(READINGS), ratios.size), np.nan)
    options = []
    for i, (name, opts, scale, sweeps_ste) in enumerate(READINGS):
        started = time.perf_counter()
        p = Params(**opts)
        options.append(", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in opts.items())
                       + (f"{', ' if opts else ''}E x {scale:g}" if scale != 1.0 else "") or "(defaults)")
        if sweeps_ste:
            ds = bifurcation(TwoSpeed(p, gear=2), rpm=rpm2, param="ste_amplitude", values=scale * STE,
                             lyapunov=True, **SHORT)
            frac_e[i] = _fraction(ds, BAND2)
        p_e = p.replace(ste_amplitude=scale * float(p.ste_amplitude))
        ds = bifurcation(TwoSpeed(p_e, gear=1), rpm=rpm1, lyapunov=True, **SHORT)
        frac_1[i] = float((ds["regime"].values == "chaotic").mean())
        ds = bifurcation(TwoSpeed(p_e, gear=2, rpm=11100.0), rpm=11100.0, param="tvms_ratio", values=ratios,
                         lyapunov=True, **SHORT)
        chaotic_tvms[i] = ds["regime"].values.ravel() == "chaotic"
        mle_tvms[i] = ds["mle"].values.ravel()
        print(f"  {name}: {time.perf_counter() - started:.0f} s; Fig. 17 fractions {np.round(frac_e[i], 2)}, "
              f"1st gear {frac_1[i]:.2f}, Fig. 15 chaotic {chaotic_tvms[i].astype(int)}", flush=True)
    scaling = np.full((SCALING_BACKLASH.size, SCALING_RATIO.size), np.nan)
    for j, s in enumerate(SCALING_BACKLASH):
        ds = bifurcation(TwoSpeed(Params(backlash=float(s)), gear=2), rpm=rpm2, param="ste_amplitude",
                         values=s * SCALING_RATIO, lyapunov=True, **SHORT)
        scaling[j] = _fraction(ds, BAND2)
        print(f"  s = {1e6 * s:.0f} um: chaotic fraction over E/s {SCALING_RATIO}: {np.round(scaling[j], 2)}", flush=True)
    out = xr.Dataset(
        {
            "options": ("reading", np.array(options, dtype=object)),
            "ste_scale": ("reading", np.array([r[2] for r in READINGS])),
            "fraction_ste": (("reading", "ste_amplitude"), frac_e),
            "fraction_gear1": ("reading", frac_1),
            "chaotic_tvms": (("reading", "tvms_ratio"), chaotic_tvms),
            "mle_tvms": (("reading", "tvms_ratio"), mle_tvms),
            "fraction_scaling": (("backlash", "ste_over_backlash"), scaling),
        },
        coords={"reading": np.array(names, dtype=object), "ste_amplitude": STE, "tvms_ratio": ratios,
                "backlash": SCALING_BACKLASH, "ste_over_backlash": SCALING_RATIO},
    )
    out["fraction_ste"].attrs["doc"] = f"chaotic fraction of {BAND2[0]:.0f}-{BAND2[1]:.0f} rpm, 2nd gear, at E x ste_scale"
    out["fraction_gear1"].attrs["doc"] = f"chaotic fraction of {BAND1[0]:.0f}-{BAND1[1]:.0f} rpm, 1st gear"
    out["chaotic_tvms"].attrs["doc"] = "chaotic (MLE) at 11100 rpm, 2nd gear, per TVMS ratio"
    out["fraction_scaling"].attrs["doc"] = (f"chaotic fraction of {BAND2[0]:.0f}-{BAND2[1]:.0f} rpm, 2nd gear, "
                                            "the specification's defaults")
    out.attrs.update(speeds_gear2=n2, speeds_gear1=n1, tvms_ratios=n_ratio, transient=SHORT["transient"],
                     periods=SHORT["periods"], threshold=THRESHOLD)
    return out


def scaling_figure(ds: xr.Dataset, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    for s, row in zip(ds["backlash"].values, ds["fraction_scaling"].values):
        ax.plot(ds["ste_over_backlash"].values, row, "o-", label=f"s = {1e6 * s:.0f} um")
    ax.set_xscale("log")
    ax.set_xticks(ds["ste_over_backlash"].values, [f"{r:g}" for r in ds["ste_over_backlash"].values])
    ax.minorticks_off()
    ax.set_xlabel("STE amplitude / half backlash, E/s (-)")
    ax.set_ylabel(f"chaotic fraction of {BAND2[0]:.0f}-{BAND2[1]:.0f} rpm, 2nd gear (-)")
    ax.set_ylim(-0.03, 1.03)
    ax.axvline(0.5, color="0.6", lw=0.8, ls=":")
    ax.text(0.5, 1.0, " published data (E = 20 um, s = 40 um)", fontsize=8, va="top", color="0.4")
    ax.legend()
    ax.set_title("where the motion turns regular is set by E/s, not by E alone")
    FIG.mkdir(parents=True, exist_ok=True)
    from jaxgear.io.provenance import version
    from jaxgear.plot import save_figure

    save_figure(fig, path, ds, text=f"jaxgear {version()} · twospeed, gear 2 · chaotic fraction of "
                                    f"{BAND2[0]:.0f}-{BAND2[1]:.0f} rpm over E/s")


if __name__ == "__main__":
    quick = "--quick" in sys.argv[1:]
    started = time.perf_counter()
    ds = study(*((8, 4, 4) if quick else (24, 12, 8)))
    OUT.mkdir(parents=True, exist_ok=True)
    write_netcdf(ds, OUT / "interpretation.nc")
    scaling_figure(ds, FIG / "interpretation_scaling.png")
    print(f"interpretation study: {time.perf_counter() - started:.0f} s (wall, compiles included)")
