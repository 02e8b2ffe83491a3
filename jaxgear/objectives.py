"""Vibration objectives: scalar measures of the steady-state response, differentiable, averaged over speeds.

An objective J is a measure of one observable over the record of a simulation (after the
discarded transient), averaged over a band of input speeds with equal weights:

    J = (1/S) sum_s m(rpm_s),     m in {PPV, RMS, RMS of the fluctuation} of X_mj = x_mj / s,
                                  or the RMS of a gear body's translational acceleration (m/s^2).

Names (gear n engaged; `objective_names(n)` lists them):

* ``ppv_Xm{n}``, ``rms_Xm{n}``, ``rms_ac_Xm{n}`` (active stage), and the same for ``Xm0`` (final
  drive): max - min, sqrt(mean X^2) (mean included), sqrt(mean X^2 - mean(X)^2), over every step;
* ``rms_acc_{axis}_{body}``: RMS of the acceleration of body p (input shaft, the active pinion),
  g (active wheel), p0 (intermediate shaft, final pinion) or g0 (output) along axis x, y (radial)
  or z (axial): the paper's Fig. 6 quantity (MODEL.md Sec. 6);
* ``rms_acc_{axis}``: sqrt of the mean over the four bodies of the mean-square acceleration along
  an axis, and ``rms_acc``: over all twelve.

The measures are computed by `integrate.moments`, the same arithmetic as `simulate` and the
sweeps, so `jaxgear simulate` and `jaxgear bifurcation` print the same numbers for the same
settings (tests hold them equal to 1e-12). `band_values` evaluates the objective and, on
request, its gradient with respect to any continuous parameters, by reverse mode (one backward
pass for all of them, per-period checkpoints) or forward mode (one tangent per parameter).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxgear import devices, integrate
from jaxgear.simulate import (_check_counts, observe_vibration, record_periods, steps_per_period,
                              transient_periods, vibration_bound)
from jaxgear.models import twospeed
from jaxgear.params import ParameterError, Params

__all__ = ["objective_names", "check_objective", "measure", "from_simulation", "Band",
           "make_band", "band_values", "differentiable_parameters", "with_values"]

BODY_NAMES = ("p", "g", "p0", "g0")
AXES = ("x", "y", "z")
N_MESH = 2  # observable = [x_mn, x_m0, 12 accelerations]


def objective_names(gear: int) -> list[str]:
    """Every objective name available with gear `gear` engaged."""
    names = [f"{m}_{x}" for x in (f"Xm{gear}", "Xm0") for m in ("ppv", "rms", "rms_ac")]
    names += [f"rms_acc_{a}_{b}" for b in BODY_NAMES for a in AXES]
    return names + [f"rms_acc_{a}" for a in AXES] + ["rms_acc"]


def check_objective(name: str, gear: int) -> str:
    """`name` if it is an objective of gear `gear`, else a one-line `ParameterError`."""
    gear = twospeed.check_gear(gear)
    names = objective_names(gear)
    if name not in names:
        raise ParameterError(f"objective {name!r} is not available in gear {gear}: choose one of {', '.join(names)}")
    return name


def measure(name: str, gear: int, maximum, minimum, mean, mean_square, backlash):
    """The objective `name` from the extrema and moments of the observable [x_mn, x_m0, accelerations (12)]."""
    kind, _, what = name.partition("_X") if "_X" in name else (name, "", "")
    if what:  # a mesh measure: ppv_Xm2, rms_ac_Xm0, ...
        j = 0 if what == f"m{gear}" else 1
        if kind == "ppv":
            return (maximum[j] - minimum[j]) / backlash
        if kind == "rms":
            return jnp.sqrt(mean_square[j]) / backlash
        return jnp.sqrt(jnp.maximum(mean_square[j] - mean[j] ** 2, 0.0)) / backlash
    acc_ms = mean_square[N_MESH:].reshape(len(BODY_NAMES), len(AXES))
    parts = name.split("_")[2:]  # rms_acc[_axis[_body]]
    if not parts:
        return jnp.sqrt(jnp.mean(acc_ms))
    a = AXES.index(parts[0])
    if len(parts) == 1:
        return jnp.sqrt(jnp.mean(acc_ms[:, a]))
    return jnp.sqrt(acc_ms[BODY_NAMES.index(parts[1]), a])


def from_simulation(sim, name: str) -> float:
    """The objective `name` of one `Simulation` (what `jaxgear simulate` reports)."""
    check_objective(name, sim.gear)
    return float(measure(name, sim.gear, jnp.concatenate([sim.x_max, jnp.zeros(12)]),
                         jnp.concatenate([sim.x_min, jnp.zeros(12)]), jnp.concatenate([sim.x_mean, sim.acc_mean]),
                         jnp.concatenate([sim.x_mean_square, sim.acc_mean_square]), sim.backlash))


def differentiable_parameters(params: Params) -> list[str]:
    """Names of the continuous scalar parameters (all but the discrete choices and the harmonic tables)."""
    import dataclasses

    return [f.name for f in dataclasses.fields(params) if f.metadata.get("kind") not in ("static", "harmonics")]


def with_values(params: Params, values: dict):
    """`params` with some continuous fields replaced by (possibly traced) values; no validation of tracers."""
    names = list(values)
    return eqx.tree_at(lambda p: [getattr(p, n) for n in names], params, [values[n] for n in names])


class Band(NamedTuple):
    """The speeds of an objective with each one's integration settings (host arrays), as `simulate` sets them."""

    rpm: np.ndarray  # (S,)
    steps: np.ndarray  # (S,) steps per mesh period
    transient: np.ndarray  # (S,) mesh periods discarded
    record: np.ndarray  # (S,) mesh periods recorded
    overrides: tuple = (None, None, None)  # the (steps, transient, periods) given; None = simulate's default

    @property
    def max_steps(self) -> int:
        return int(self.steps.max())

    @property
    def max_periods(self) -> int:
        # Rounded up so that neighbouring bands share a compiled program.
        n = int((self.transient + self.record).max())
        return 64 * -(-n // 64)


def make_band(params: Params, gear: int, rpm, *, transient: int | None = None, periods: int | None = None,
              steps: int | None = None) -> Band:
    """Validated speeds and their settings (`simulate`'s defaults where None)."""
    gear = twospeed.check_gear(gear)
    rpm = np.atleast_1d(np.asarray(rpm, dtype=float))
    if rpm.ndim != 1 or rpm.size == 0:
        raise ParameterError("rpm must be one speed or a non-empty list of speeds (rev/min)")
    for r in rpm:
        twospeed.check_speed(r)
    n = np.array([steps_per_period(params, gear, r) if steps is None else int(steps) for r in rpm])
    tr = np.array([transient_periods(params, gear, r) if transient is None else int(transient)
                   for r in rpm])
    rec = np.full(rpm.shape, record_periods(params, gear) if periods is None else int(periods))
    _check_counts(int(n.min()), 32 if steps is None else 1, int(tr.min()), int(rec.min()))
    return Band(rpm, n, tr, rec, (steps, transient, periods))


def _speed_moments(gear, params, theta, x, max_steps, max_periods, key=None):
    """(model, moments of [x_m, accelerations]) at one speed, as a function of the values `theta` of some parameters.

    With `key`, the start is the static equilibrium displaced by the ensemble perturbation of
    the sweeps (a few backlash widths along each mesh), for ensemble-averaged objectives.
    """
    m = twospeed.assemble(with_values(params, theta), gear, x["rpm"])
    y0 = twospeed.static_equilibrium(m)
    if key is not None:
        from jaxgear.models import get_model

        y0 = get_model("twospeed").perturb(m, y0, key)
    return m, integrate.moments(twospeed.vector_field, observe_vibration, m, y0, 0.0, m.mesh_period, x["steps"],
                                x["transient"], x["record"], max_steps=max_steps, max_periods=max_periods,
                                bound=vibration_bound(m))


def _speed_objective(gear, name, params, theta, x, max_steps, max_periods, key=None):
    """(objective, finite) at one speed (see `_speed_moments`)."""
    m, mom = _speed_moments(gear, params, theta, x, max_steps, max_periods, key)
    return measure(name, gear, mom.maximum, mom.minimum, mom.mean, mom.mean_square, m.backlash), mom.finite


@eqx.filter_jit
def _values(gear, name, mode, max_steps, max_periods, params, theta, xs):
    def one(prm_theta, x):
        prm, th = prm_theta
        f = lambda t: _speed_objective(gear, name, prm, t, x, max_steps, max_periods)  # noqa: E731
        if mode == "lanes":  # x carries this unit's lane values and key (see band_values)
            th = {n: x["lane_" + n] for n in th}
            v, ok = _speed_objective(gear, name, prm, th, x, max_steps, max_periods, x.get("key"))
            return v, ok, {}
        if mode == "moments":  # every measure at once: the mean squares of all observables (14,)
            _, mom = _speed_moments(gear, prm, th, x, max_steps, max_periods)
            return mom.mean_square, mom.finite, {}
        if mode == "value":
            v, ok = f(th)
            return v, ok, jax.tree_util.tree_map(jnp.zeros_like, th)
        if mode == "reverse":
            (v, ok), g = jax.value_and_grad(f, has_aux=True)(th)
            return v, ok, g
        # forward: one tangent per parameter, the primal computed once (tangents alone are batched)
        names = list(th)
        basis = {n: jnp.eye(len(names))[i] for i, n in enumerate(names)}
        (v, ok), (dv, _) = jax.vmap(lambda e: jax.jvp(f, (th,), (e,)), out_axes=(None, 0))(basis)
        return v, ok, {n: dv[i] for i, n in enumerate(names)}

    def block(prm_theta, xs_block):
        return jax.lax.map(lambda x: one(prm_theta, x), xs_block)

    return block((params, theta), xs)


def band_values(params: Params, gear: int, band: Band, name: str, theta: dict | None = None, *,
                mode: str = "value", keys=None):
    """Per-speed objective values (S,), finite flags (S,) and gradients {name: (S,)} (zeros for mode 'value').

    `theta` maps parameter names to the values at which to evaluate (default: none
    differentiated). `mode`: 'value', 'reverse' (jax.grad, per-period checkpoints) or
    'forward' (jax.jvp, one tangent per parameter). One compiled call for the band; the
    speeds are split over the host's devices and mapped sequentially on each.
    """
    if mode not in ("value", "reverse", "forward", "lanes", "moments"):
        raise ValueError(f"mode = {mode!r}: choose 'value', 'reverse', 'forward' or 'lanes'")
    gear = twospeed.check_gear(gear)
    if mode != "moments":
        check_objective(name, gear)
    theta = {} if theta is None else {k: jnp.asarray(v, dtype=jnp.float64) for k, v in theta.items()}
    if mode == "forward" and not theta:
        mode = "value"
    S = len(band.rpm)
    units = dict(rpm=band.rpm, steps=band.steps, transient=band.transient, record=band.record)
    if mode == "lanes":
        # One unit per (speed, lane), mapped one at a time: a search has a few lanes (scouts, an
        # ensemble's members), and vmap below 16 lanes is slower per point than one point alone.
        L = len(next(iter(theta.values()))) if theta else 1
        units = {k: np.repeat(a, L) for k, a in units.items()}
        for n, a in theta.items():
            units["lane_" + n] = np.tile(np.asarray(a, dtype=float).reshape(L), S)
        if keys is not None:
            units["key"] = np.tile(np.asarray(keys).reshape(L, -1), (S, 1))
        theta = {n: jnp.zeros(()) for n in theta}
    n_units = len(units["rpm"])
    cost = units["steps"] * (units["transient"] + units["record"])
    order = devices.balance(n_units, cost)
    pad = order < 0
    xs = {k: np.asarray(a)[np.where(pad, int(np.argmin(cost)), order)] for k, a in units.items()}
    xs["transient"] = np.where(pad, 0, xs["transient"])  # padding: the cheapest unit, no transient, discarded
    xs = {k: jnp.asarray(a) for k, a in xs.items()}
    arrays = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), params)
    statics = (gear, name, mode, band.max_steps, band.max_periods)
    v, ok, g = devices.map_blocks(lambda shared, u: _values(*statics, *shared, u), (arrays, theta), xs)
    keep = order >= 0
    back = np.empty(n_units, dtype=int)
    back[order[keep]] = np.nonzero(keep)[0]
    v, ok = np.asarray(v)[back], np.asarray(ok)[back]
    if mode == "lanes":
        return v.reshape(S, -1), ok.reshape(S, -1), {}
    g = {k: np.asarray(a)[back] for k, a in g.items()}
    return v, ok, g
