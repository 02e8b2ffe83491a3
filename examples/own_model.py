"""A model of your own through every jaxgear tool: Ueda's forced Duffing oscillator.

    x'' + k x' + x^3 = B cos t,        k = 0.05, B = 7.5: Ueda's chaotic ("Japanese") attractor

The whole model is the two classes below: its parameters (validated, with units and meaning,
settable from TOML or `--set`) and the `Model` (vector field, initial state, stroboscopic
period; everything else has defaults). Then, with nothing else written:

1. `simulate`: one run at B = 7.5 (time series, Poincare section, spectrum, PPV/RMS);
2. `bifurcation`: the Poincare samples over B, both sweep directions;
3. `lyapunov`: the maximal exponent at k = 0.05, B = 7.5, printed as `mle = <value>` (per unit of t);
4. `sensitivity`: d ln J / d ln p of the RMS of x, where the motion is periodic (tangent) and in
   the chaos at B = 7.5 (withheld there; the ensemble slope instead);
and a figure of the four. On the command line the same model runs as
`jaxgear simulate --model examples/own_model.py:Ueda --out ueda.nc`.

Run: .venv/bin/python examples/own_model.py [--quick] [--out DIR]   (about 1 minute; --quick: 20 s)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxgear as jg


class UedaParams(jg.ParameterSet):
    """Parameters of x'' + k x' + x^3 = B cos t (dimensionless)."""

    damping: float = jg.number(0.05, "-", "damping coefficient k", "nonnegative")
    forcing: float = jg.number(7.5, "-", "forcing amplitude B", "finite")


class Ueda(jg.Model):
    """Ueda's forced Duffing oscillator; state y = [x, x'], forcing period 2 pi."""

    params: UedaParams = eqx.field(default_factory=UedaParams)
    name = "ueda"
    observables = ("x",)
    exponent_unit = "1/t"

    def vector_field(self, t, y, p):
        x, v = y
        return jnp.stack([v, -p.damping * v - x**3 + p.forcing * jnp.cos(t)])

    def initial_state(self, p):
        return jnp.array([1.0, 0.0])

    def period(self, p):
        return 2 * jnp.pi


def main(quick: bool = False, out: Path = Path("results/examples")) -> dict:
    model = Ueda()
    out.mkdir(parents=True, exist_ok=True)

    # 1. one operating point
    sim = jg.simulate(model, periods=512)
    print(f"simulate: {model.label()}, status {['ok', 'diverged', 'max_steps'][int(sim.status)]}, "
          f"PPV x = {float(sim.ppv[0]):.4f}, RMS x = {float(sim.rms[0]):.4f}")

    # 2. bifurcation diagram over B, both directions
    B = np.linspace(5.0, 12.0, 36 if quick else 141)
    bif = jg.bifurcation(model, param="forcing", values=B, sweep="both", periods=64)
    regimes = {str(k): int(v) for k, v in zip(*np.unique(bif["regime"].values, return_counts=True))}
    print(f"bifurcation: {bif.attrs['n_points']} points over B = {B[0]:g}..{B[-1]:g}, regimes {regimes}")

    # 3. the maximal Lyapunov exponent at k = 0.05, B = 7.5
    ly = jg.lyapunov(model, periods=1000 if quick else 4000)
    mle = float(ly["mle"])
    print(f"mle = {mle:.4f}")
    print(f"  ({ly['regime'].values}, {float(ly['mle_per_period']):.4f} per forcing period, "
          f"{'1000' if quick else '4000'} periods)")

    # 4. sensitivities: tangent where periodic, withheld in the chaos (and the ensemble slope there)
    regular = model.replace(forcing=float(B[np.argmax(np.char.startswith(bif["regime"].values[0].astype(str),
                                                                          "periodic"))]))
    tangent = jg.sensitivity(regular, objective="rms_x")
    print(f"sensitivity at B = {float(regular.params.forcing):g} ({tangent.regimes[0]}): "
          + ", ".join(f"d ln J/d ln {n} = {r['log_sensitivity']:.4f}" for n, r in tangent.parameters.items()))
    chaotic = jg.sensitivity(model, objective="rms_x", periods=128)
    ensemble = jg.sensitivity(model, objective="rms_x", method="ensemble", members=8 if quick else 32, periods=128,
                              check=False)
    print(f"sensitivity at B = 7.5 ({chaotic.regimes[0]}): tangent "
          + ("withheld" if not chaotic.trusted else "given")
          + "; ensemble slope " + ", ".join(f"dJ/d{n} = {r['gradient']:.4f} +- {r['stderr']:.4f}"
                                            for n, r in ensemble.parameters.items()))

    _figure(sim, bif, ly, out / "own_model.png")
    print(f"wrote {out / 'own_model.png'}")
    return dict(mle=mle, regimes=regimes, tangent=tangent, chaotic=chaotic, ensemble=ensemble, sim=sim, bif=bif)


def _figure(sim, bif, ly, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    X, V = np.asarray(sim.X[:, 0]), np.asarray(sim.Xdot[:, 0])
    axes[0].plot(X, V, lw=0.2, color="0.6")
    axes[0].plot(np.asarray(sim.poincare_X[:, 0]), np.asarray(sim.poincare_Xdot[:, 0]), ".", ms=2, color="C3")
    axes[0].set(xlabel="x (-)", ylabel="x' (-)", title="B = 7.5: phase portrait and Poincare section (t = 2 pi k)")
    for d, colour in ((0, "C0"), (1, "C3")):
        B = bif["forcing"].values
        P = bif["x"].isel(direction=d).values
        axes[1].plot(np.repeat(B, P.shape[1]), P.ravel(), ".", ms=0.8, color=colour, alpha=0.5,
                     label=str(bif["direction"].values[d]))
    axes[1].set(xlabel="forcing amplitude B (-)", ylabel="x at t = 2 pi k (-)", title="bifurcation diagram (k = 0.05)")
    axes[1].legend(fontsize=8)
    axes[2].plot(bif["forcing"].values, bif["ppv_x"].isel(direction=0).values, label="PPV x (forward)")
    axes[2].set(xlabel="forcing amplitude B (-)", ylabel="PPV of x (-)",
                title=f"mle at B = 7.5: {float(ly['mle']):.3f} per unit t")
    fig.suptitle("jaxgear with a model of your own: Ueda's oscillator x'' + k x' + x^3 = B cos t")
    from jaxgear.io.provenance import version
    from jaxgear.plot import save_figure

    save_figure(fig, path, text=f"jaxgear {version()} · Ueda's oscillator (examples/own_model.py) · simulate, "
                                "bifurcation over B, lyapunov")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (for the tests)")
    parser.add_argument("--out", type=Path, default=Path("results/examples"))
    args = parser.parse_args()
    jg.placement.configure()
    main(args.quick, args.out)
