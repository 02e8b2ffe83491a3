"""The paper's single-speed response figures (Figs. 8, 10, 12, 14): phase portraits with Poincare points.

At each speed the paper describes, jaxgear's regime (with the maximal Lyapunov exponent) beside the
paper's words, and one figure per paper figure: a panel per speed, the phase portrait of the
observable the paper shows, its Poincare points, and both labels. Every point from equilibrium
(the paper's continuation branch may differ where it reports bistability).

    .venv/bin/python examples/paper_responses.py      # ~1 minute; results/examples/responses.nc, docs/figures/fig08..14.png
    .venv/bin/python examples/paper_responses.py DIR  # the same under DIR/ (DIR/docs/figures, DIR/results/examples)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

import jaxgear as jg

jg.placement.configure()  # one XLA device per core, before JAX starts
from jaxgear import bifurcation  # noqa: E402
from jaxgear.io import write_netcdf  # noqa: E402
from jaxgear.plot import save_figure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# figure -> (gear, observable index 0 = active stage / 1 = final drive, [(rpm, the paper's words)])
FIGURES = {
    "fig08": (1, 0, [(3500.0, "quasi-periodic, enlarged (3101-4915)"), (16000.0, "chaotic (15800-16470)"),
                     (18000.0, "quasi-periodic (16850-20000)"), (19850.0, "high-amplitude impacts (19700-20000)")]),
    "fig10": (1, 1, [(1000.0, "quasi-periodic"), (16500.0, "chaotic (15510-17450)"), (19000.0, "quasi-periodic")]),
    "fig12": (2, 0, [(2000.0, "quasi-periodic (1000-3250)"), (3400.0, "chaotic (3291-3578)"),
                     (11025.0, "1/2 subharmonic"), (11300.0, "chaotic (11030-11500)"),
                     (15000.0, "quasi-periodic (11600-20000)"), (17000.0, "quasi-periodic, two curves")]),
    "fig14": (2, 1, [(2000.0, "quasi-periodic"), (5500.0, "chaotic (4915-6156)"), (10260.0, "period-2 impact"),
                     (16000.0, "quasi-periodic (14370-19620)")]),
}


def main(root=ROOT):
    """Figures into root/docs/figures, the table into root/results/examples (root: this checkout by default)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = jg.Params()
    rows = []
    for fig, (gear, j, points) in FIGURES.items():
        rpm = np.array([r for r, _ in points])
        ds = bifurcation(p, gear=gear, rpm=rpm, sweep="independent", lyapunov=True, progress=True)
        name = jg.TwoSpeed(gear=gear).observables[j]
        f, axes = plt.subplots(1, len(points), figsize=(3.6 * len(points), 3.4), constrained_layout=True)
        for k, ((r, words), ax) in enumerate(zip(points, np.atleast_1d(axes))):
            sim = jg.simulate(p, gear=gear, rpm=r)
            X, Xd = np.asarray(sim.X[:, j]), np.asarray(sim.Xdot[:, j])
            ax.plot(X, Xd, lw=0.25, color="C0")
            ax.plot(np.asarray(sim.poincare_X[:, j]), np.asarray(sim.poincare_Xdot[:, j]), ".", ms=2.5, color="C3")
            for level in (-1, 1):
                ax.axvline(level, color="0.6", lw=0.6, ls="--")
            regime = str(ds["regime"].values[k])
            mle = float(ds["mle"].values[k])
            ax.set(xlabel=f"{name} (-)", ylabel=f"{name}_dot (-)", title=f"{r:.0f} rpm\npaper: {words}\njaxgear: {regime}, "
                                                             f"MLE {mle:.0f} 1/s")
            ax.title.set_fontsize(8)
            rows.append(dict(figure=fig, gear=gear, observable=name, rpm=r, paper=words, regime=regime, mle=mle,
                             x_min=float(X.min()), x_max=float(X.max())))
        f.suptitle(f"{fig}: gear {gear}, {name}", fontsize=9)
        (root / "docs" / "figures").mkdir(parents=True, exist_ok=True)
        save_figure(f, root / "docs" / "figures" / f"{fig}.png", ds)
        print(fig, [(row["rpm"], row["regime"]) for row in rows if row["figure"] == fig])
    out = xr.Dataset({k: ("point", np.array([row[k] for row in rows])) for k in rows[0]})
    path = root / "results" / "examples" / "responses.nc"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_netcdf(out, path)
    print(f"wrote {path} and {root / 'docs' / 'figures'}/fig08.png, fig10.png, fig12.png, fig14.png")


if __name__ == "__main__":
    import sys

    main(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else ROOT)
