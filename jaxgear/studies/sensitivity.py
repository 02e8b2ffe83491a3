"""Parameter sensitivity of a vibration objective: dJ/dp for every continuous parameter at once.

For an objective J of any model (a band average of an output's PPV/RMS,
`jaxgear.studies.objectives`) the gradient is taken through the whole computation: initial
state (e.g. the static equilibrium), transient and record, RK4 step by step. Two modes give the same numbers:

* reverse (`jax.grad`): one forward and one backward pass for all parameters; memory is kept
  bounded by a checkpoint per mesh period (`integrate.moments`): one carry per period is
  stored and one period's steps are recomputed at a time. ~12x the cost of J for all 55
  parameters on this machine's CPU; the default for more than eight parameters.
* forward (`jax.jvp`): one tangent per parameter, no memory growth; 1.4x J for one, ~1.1x J
  per tangent beyond: cheaper up to about ten parameters.

The result is reported as the gradient dJ/dp (units of J per unit of p) and the normalised
log-sensitivity d ln J / d ln p = (p / J) dJ/dp: the % change of J per % change of p (0 for a
parameter whose value is 0; its gradient is the column to read).

When the gradient is meaningful. At a stable periodic (or quasi-periodic) attractor the
record average is a smooth function of the parameters once the transient has decayed, and
the tangent derivative converges to its derivative. On a chaotic attractor it does not: the
tangent of the state grows like exp(lambda t), so the derivative of a T-long average grows
with T and changes sign from one T to the next, while the average itself changes smoothly
only in a statistical sense. `sensitivity` therefore first measures the maximal Lyapunov
exponent at every point of the band (the sweep engine, `lyapunov=True`); where any is chaotic
it withholds the tangent gradient, says why, and offers `method='ensemble'`: the central
difference over +-`step` (relative, log-space) of the objective averaged over `members`
perturbed starts, with common random starts on both sides and a standard error from the
members' scatter. That is the slope of a smoothed, ensemble-averaged objective: what a
statistically stationary response can be asked.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import numpy as np

from jaxgear.models import Model, as_model
from jaxgear.params import ParameterError, check_integer, field_info
from jaxgear.progress import Progress
from jaxgear.studies import objectives

__all__ = ["Sensitivity", "sensitivity", "regularity", "gradient_unit", "METHODS", "MODES", "FORWARD_LIMIT"]

METHODS = ("tangent", "ensemble")
MODES = ("auto", "reverse", "forward")
# More parameters than this and reverse mode is cheaper (benchmarks/gradient_bench.py: forward
# costs 1.4x J with one tangent and ~1.1x J per tangent beyond, reverse ~12x J for any number).
FORWARD_LIMIT = 8


class Sensitivity(eqx.Module):
    """Objective J over a band of operating points and its gradient with respect to parameters."""

    objective: str
    model: str  # the model's name
    gear: int | None  # the twospeed model's engaged gear (None for models without one)
    rpm: list  # the band's speeds (empty for a model without a speed axis)
    value: float  # J, the band average
    values: list  # the objective at each point
    parameters: dict  # name -> {value, unit, gradient, log_sensitivity[, stderr]}
    method: str  # 'reverse', 'forward' or 'ensemble'
    regimes: list  # per point, from the Lyapunov check ('unchecked' if skipped)
    mle: list  # per point, per unit of the model's time (NaN if unchecked)
    trusted: bool  # False where the tangent gradient was withheld (chaos) or a point failed
    warnings: list
    settings: dict

    def to_dict(self) -> dict:
        """Plain data: {"objective", "value", "parameters": {name: {"value", "gradient", "log_sensitivity"}}, ...}."""
        return dataclasses.asdict(self)

    def table(self, limit: int | None = None) -> str:
        """The parameters sorted by |log-sensitivity| (then |gradient|), one per line."""
        rows = sorted(self.parameters.items(),
                      key=lambda kv: (-abs(kv[1]["log_sensitivity"] or 0.0), -abs(kv[1]["gradient"] or 0.0)))
        if limit is not None:
            rows = rows[:limit]
        width = max([len(n) for n, _ in rows] + [9])
        err = self.method == "ensemble"
        per = max([len(r.get("gradient_unit", "")) for _, r in rows] + [12])
        head = (f"{'parameter':<{width}}  {'value':>12}  {'unit':<9}  {'dJ/dp':>12}  {'unit of dJ/dp':<{per}}  "
                f"{'dlnJ/dlnp':>10}")
        lines = [head + ("  std.err" if err else "")]
        for name, r in rows:
            g = "withheld" if r["gradient"] is None else f"{r['gradient']:.5g}"
            ls = "-" if r["log_sensitivity"] is None else f"{r['log_sensitivity']:.5f}"
            line = (f"{name:<{width}}  {r['value']:>12.6g}  {r['unit']:<9}  {g:>12}  {r.get('gradient_unit', ''):<{per}}"
                    f"  {ls:>10}")
            if err:
                line += f"  {r['stderr']:.2g}"
            lines.append(line)
        return "\n".join(lines)

    def where(self) -> str:
        """The band in words, for the command line."""
        if self.rpm:
            return f"over {', '.join(f'{r:g}' for r in self.rpm)} rpm (gear {self.gear})"
        return f"of {self.model}"


def gradient_unit(objective_unit: str, parameter_unit: str) -> str:
    """The unit of dJ/dp: "per N/m" for a dimensionless J, "m/s^2 per N/m", "" where both are pure numbers."""
    j = "" if objective_unit in ("1", "") else objective_unit
    p = "" if parameter_unit in ("1", "") else parameter_unit
    if not p:
        return j
    return f"{j} per {p}" if j else f"per {p}"


def regularity(model: Model, band: objectives.Band, progress: bool = False):
    """Regime and maximal Lyapunov exponent at each point of `band`, with its settings.

    One call of the sweep engine with the exponent over the whole band: its defaults per point
    are `simulate`'s, so passing the band's overrides reproduces the band's settings exactly.
    """
    from jaxgear.studies.exponents import lyapunov

    steps, transient, periods = band.overrides
    rpm = band.rpm if model.speed_axis is not None else None
    ds = lyapunov(model, rpm=rpm, steps=steps, transient=transient, periods=periods, progress=progress)
    return [str(r) for r in np.atleast_1d(ds["regime"].values)], np.atleast_1d(np.asarray(ds["mle"].values))


def _zero_step(unit: str, model: Model, step: float) -> float:
    """Absolute step for a parameter whose value is 0 (phases in rad, lengths relative to the model's length scale)."""
    if unit == "m":
        return step * float(model.describe(model.arrays()).get("length_scale", 1.0))
    return step


def sensitivity(model=None, *, gear: int | None = None, rpm=None, objective: str | None = None,
                parameters: list[str] | None = None, method: str = "tangent", mode: str = "auto",
                check: bool = True, members: int = 8, step: float = 0.05, seed: int = 0,
                transient: int | None = None, periods: int | None = None, steps: int | None = None,
                progress: bool = False) -> Sensitivity:
    """The gradient of `objective`, averaged over the band `rpm`, with respect to `parameters`.

    Arguments:
        model: a `Model`, parameters of a registered model, a model name or None (twospeed).
        gear: the twospeed model's engaged gear; rpm: one speed or a list (rev/min), equal
            weights (a model without a speed axis is evaluated at its own parameters).
        objective: a name of `model.objective_names()` (default `model.default_objective()`).
        parameters: names to differentiate (default: every continuous parameter).
        method: 'tangent' (exact derivative of the computed J) or 'ensemble' (smoothed slope,
            see the module docstring; costs 2 x members evaluations of J per parameter).
        mode: 'auto' (forward for <= 8 parameters, else reverse), 'reverse' or 'forward'.
        check: measure the Lyapunov exponent at each point first; with 'tangent', a chaotic
            point withholds the gradient (trusted=False, a warning naming the points).
        members, step, seed: the ensemble's size, relative step (log space) and PRNG seed.
        transient, periods, steps: as `simulate` (its defaults when None).
        progress: show the stages (regularity check, derivative) with their time on stderr
            (`jaxgear.progress`; the check's sweep shows its points).
    """
    model = as_model(model, gear=gear)
    objective = model.default_objective() if objective is None else objective
    model.check_objective(objective)
    if method not in METHODS:
        raise ParameterError(f"method = {method!r} is not a method: choose one of {', '.join(METHODS)}")
    if mode not in MODES:
        raise ParameterError(f"mode = {mode!r} is not a mode: choose one of {', '.join(MODES)}")
    allowed = model.differentiable_parameters()
    if isinstance(parameters, str):
        parameters = [parameters]
    names = list(allowed) if parameters is None else list(parameters)
    for n in names:
        if n not in allowed:
            raise ParameterError(f"parameter {n!r} cannot be differentiated: choose among the continuous parameters "
                                 f"({', '.join(allowed)})")
    if not names:
        raise ParameterError("parameters: give at least one parameter to differentiate")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ParameterError(f"parameter {repeated[0]} is given more than once")
    members = check_integer("members", members, 1)
    seed = check_integer("seed", seed, None)
    if method == "ensemble" and (members < 2 or not (isinstance(step, (int, float)) and 0 < step < 1)):
        raise ParameterError(f"ensemble needs members >= 2 (got {members}) and 0 < step < 1 (got {step})")
    band = objectives.make_band(model, rpm, transient=transient, periods=periods, steps=steps)
    info = field_info(type(model.params))
    warnings: list[str] = []
    regimes, mle = (["unchecked"] * len(band.rpm), np.full(len(band.rpm), np.nan))
    with Progress(f"sensitivity of {objective}", 1 + int(check), "stages", enabled=progress) as bar:
        if check:
            bar.note("regularity check (Lyapunov exponents)")
            regimes, mle = regularity(model, band, progress)
            bar.advance(1)
        bar.note(f"derivative ({method})")
        result = _derivatives(model, band, objective, names, method, mode, members, step, seed, info, regimes, mle,
                              warnings)
        bar.advance(1, note="")
    return result


def _derivatives(model, band, objective, names, method, mode, members, step, seed, info, regimes, mle, warnings):
    """The derivative of the band-averaged objective (tangent or ensemble), as a `Sensitivity`."""
    point_names = [f"{r:g} rpm" for r in band.rpm] if model.speed_axis else [model.label()]
    chaotic = [w for w, g in zip(point_names, regimes) if g == "chaotic"]
    theta = {n: float(getattr(model.params, n)) for n in names}
    settings = dict(steps=band.steps.tolist(), transient=band.transient.tolist(), record=band.record.tolist(),
                    method=method)

    if method == "tangent":
        used = ("forward" if len(names) <= FORWARD_LIMIT else "reverse") if mode == "auto" else mode
        withhold = bool(chaotic)
        if withhold:
            v, ok, _ = objectives.band_values(model, band, objective)
            grads = {n: None for n in names}
            warnings.append(
                f"chaotic at {', '.join(chaotic)} (maximal Lyapunov exponent > 0): the "
                f"derivative of a long-time average of chaotic motion grows with the averaging time and says "
                f"nothing about the average; gradient withheld. Use method='ensemble' (--method ensemble) for "
                f"the slope of the ensemble-averaged objective, or a band of regular points")
        else:
            v, ok, g = objectives.band_values(model, band, objective, theta, mode=used)
            grads = {n: float(np.mean(g[n])) for n in names}
            blown = [n for n in names if not math.isfinite(grads[n])]
            if blown and all(ok):
                withhold = True
                grads = {n: None for n in names}
                warnings.append(f"the tangent derivative overflowed ({', '.join(blown)}): the motion is probably "
                                f"chaotic (run without --no-check to measure it); use --method ensemble")
        stderr = {}
    else:
        used = "ensemble"
        v, ok, grads, stderr = _ensemble(model, band, objective, names, members, step, seed, info)
        settings.update(members=members, step=step, seed=seed)
        withhold = False
    failed = [w for w, good in zip(point_names, ok) if not good]
    if failed:
        warnings.append(f"the simulation diverged at {', '.join(failed)}: no gradient there (try more --steps)")
        grads = {n: None for n in names}
    J = float(np.mean(v)) if not failed else math.nan
    table = {}
    for n in names:
        p = theta[n]
        g = grads[n]
        ls = None if g is None or not math.isfinite(J) or J == 0 else g * p / J
        row = dict(value=p, unit=info[n]["unit"], gradient=g,
                   gradient_unit=gradient_unit(model.objective_unit(objective), info[n]["unit"]), log_sensitivity=ls)
        if used == "ensemble":
            row["stderr"] = stderr[n]
        table[n] = row
    return Sensitivity(objective=objective, model=model.name, gear=model.options().get("gear"),
                       rpm=band.rpm.tolist() if model.speed_axis else [], value=J, values=np.asarray(v).tolist(),
                       parameters=table, method=used, regimes=list(regimes), mle=np.asarray(mle).tolist(),
                       trusted=not (withhold or failed), warnings=warnings, settings=settings)


def _ensemble(model, band, objective, names, members, step, seed, info):
    """Central differences of the `members`-averaged objective at p exp(+-step) (or p +- a step at p = 0)."""
    base = {n: float(getattr(model.params, n)) for n in names}
    plus, minus = [], []
    for n in names:
        p = base[n]
        if p != 0:
            plus.append(p * math.exp(step))
            minus.append(p * math.exp(-step))
        else:
            d = _zero_step(info[n]["unit"], model, step)
            plus.append(d)
            minus.append(-d)
    n_par = len(names)
    # lanes: (parameter i, side +/-, member k), then the members at the base point
    lanes = {n: np.full((n_par, 2, members), base[n]) for n in names}
    for i, n in enumerate(names):
        lanes[n][i, 0, :] = plus[i]
        lanes[n][i, 1, :] = minus[i]
    L = n_par * 2 * members
    theta = {n: np.concatenate([a.reshape(L), np.full(members, base[n])]) for n, a in lanes.items()}
    member_keys = np.asarray(jax.random.split(jax.random.PRNGKey(seed), members))
    keys = np.concatenate([np.broadcast_to(member_keys[None, None], (n_par, 2, members, 2)).reshape(L, 2),
                           member_keys])
    v_lanes, ok_lanes, _ = objectives.band_values(model, band, objective, theta, mode="lanes", keys=keys)
    v_lanes = np.asarray(v_lanes)
    ok = np.asarray(ok_lanes).all(axis=1)
    sides = v_lanes[:, :L].reshape(len(band.rpm), n_par, 2, members).mean(axis=0)  # band average per lane
    v = v_lanes[:, L:].mean(axis=1)  # per point: the ensemble average at the base point
    grads, stderr = {}, {}
    for i, n in enumerate(names):
        diff = (sides[i, 0] - sides[i, 1]) / (plus[i] - minus[i])  # (members,), common starts on both sides
        grads[n] = float(diff.mean())
        stderr[n] = float(diff.std(ddof=1) / math.sqrt(members))
    return v, ok, grads, stderr
