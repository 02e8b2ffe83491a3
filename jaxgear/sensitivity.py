"""Parameter sensitivity of a vibration objective: dJ/dp for every continuous parameter at once.

For an objective J (a band average of PPV/RMS of X_mj or RMS of a body acceleration,
`jaxgear.objectives`) the gradient is taken through the whole computation: static
equilibrium, transient and record, RK4 step by step. Two modes give the same numbers:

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
exponent at every speed of the band (the sweep engine, `lyapunov=True`); where any is chaotic
it withholds the tangent gradient, says why, and offers `method='ensemble'`: the central
difference over +-`step` (relative, log-space) of the objective averaged over `members`
perturbed starts, with common random starts on both sides and a standard error from the
members' scatter. That is the slope of a smoothed, ensemble-averaged objective: what a
statistically stationary response can be asked.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import jax
import numpy as np

from jaxgear import objectives
from jaxgear.models import twospeed
from jaxgear.params import ParameterError, Params, field_info

__all__ = ["Sensitivity", "sensitivity", "regularity", "METHODS", "MODES"]

METHODS = ("tangent", "ensemble")
MODES = ("auto", "reverse", "forward")
# More parameters than this and reverse mode is cheaper (benchmarks/gradient_bench.py: forward
# costs 1.4x J with one tangent and ~1.1x J per tangent beyond, reverse ~12x J for any number).
FORWARD_LIMIT = 8


@dataclasses.dataclass
class Sensitivity:
    """Objective J over a band of speeds and its gradient with respect to parameters."""

    objective: str
    gear: int
    rpm: list[float]
    value: float  # J, the band average
    values: list[float]  # the objective at each speed
    parameters: dict  # name -> {value, unit, gradient, log_sensitivity[, stderr]}
    method: str  # 'reverse', 'forward' or 'ensemble'
    regimes: list[str]  # per speed, from the Lyapunov check ('unchecked' if skipped)
    mle: list[float]  # per speed, 1/s (NaN if unchecked)
    trusted: bool  # False where the tangent gradient was withheld (chaos) or a point failed
    warnings: list[str]
    settings: dict

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_json(self, path) -> None:
        """Write as JSON: {"objective", "value", "parameters": {name: {"value", "gradient", "log_sensitivity"}}, ...}."""
        Path(path).write_text(json.dumps(_plain(self.to_dict()), indent=2, allow_nan=False) + "\n")

    def table(self, limit: int | None = None) -> str:
        """The parameters sorted by |log-sensitivity| (then |gradient|), one per line."""
        rows = sorted(self.parameters.items(),
                      key=lambda kv: (-abs(kv[1]["log_sensitivity"] or 0.0), -abs(kv[1]["gradient"] or 0.0)))
        if limit is not None:
            rows = rows[:limit]
        width = max([len(n) for n, _ in rows] + [9])
        err = self.method == "ensemble"
        head = f"{'parameter':<{width}}  {'value':>12}  {'unit':<9}  {'dJ/dp':>12}  {'dlnJ/dlnp':>10}"
        lines = [head + ("  std.err" if err else "")]
        for name, r in rows:
            g = "withheld" if r["gradient"] is None else f"{r['gradient']:.5g}"
            ls = "-" if r["log_sensitivity"] is None else f"{r['log_sensitivity']:.5f}"
            line = f"{name:<{width}}  {r['value']:>12.6g}  {r['unit']:<9}  {g:>12}  {ls:>10}"
            if err:
                line += f"  {r['stderr']:.2g}"
            lines.append(line)
        return "\n".join(lines)


def _plain(x):
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def regularity(params: Params, gear: int, band: objectives.Band):
    """Regime and maximal Lyapunov exponent (1/s) at each speed of `band`, with its settings.

    One call of the sweep engine with the exponent over the whole band: its defaults per speed
    are `simulate`'s, so passing the band's overrides reproduces the band's settings exactly.
    """
    from jaxgear.sweep import bifurcation

    steps, transient, periods = band.overrides
    ds = bifurcation(params, gear=gear, rpm=band.rpm, sweep="independent", steps=steps, transient=transient,
                     periods=periods, lyapunov=True)
    return [str(r) for r in ds["regime"].values], np.asarray(ds["mle"].values)


def _zero_step(name: str, unit: str, params: Params, step: float) -> float:
    """Absolute step for a parameter whose value is 0 (phases in rad, lengths relative to the backlash)."""
    if unit == "m":
        return step * float(params.backlash)
    return step


def _pair_sensitivity(params, objective, parameters, mode, check, transient, periods, steps) -> Sensitivity:
    """The gear pair's objective at its `frequency` and its gradient (tangent method)."""
    from jaxgear.models.gear_pair import GearPairParams
    from jaxgear.pair import pair_objective, pair_parameters

    params = GearPairParams() if params is None else params
    allowed = pair_parameters(params)
    names = list(allowed) if parameters is None else list(parameters)
    for n in names:
        if n not in allowed:
            raise ParameterError(f"parameter {n!r} cannot be differentiated: choose among {', '.join(allowed)}")
    regimes, mle = ["unchecked"], [math.nan]
    if check:
        from jaxgear.sweep import bifurcation

        ds = bifurcation(params, model="gear_pair", param="frequency", values=[float(params.frequency)],
                         sweep="independent", transient=transient, periods=periods, steps=steps, lyapunov=True)
        regimes, mle = [str(ds["regime"].values[0])], [float(ds["mle"].values[0])]
    theta = {n: float(getattr(params, n)) for n in names}
    used = ("forward" if len(names) <= FORWARD_LIMIT else "reverse") if mode == "auto" else mode
    J, ok, g = pair_objective(params, objective, theta, mode=used, transient=transient, periods=periods, steps=steps)
    warnings = []
    trusted = ok and regimes[0] != "chaotic" and all(math.isfinite(v) for v in g.values())
    if regimes[0] == "chaotic":
        warnings.append(f"chaotic at frequency {params.frequency:g} (maximal Lyapunov exponent > 0): gradient withheld")
    if not ok:
        warnings.append("the simulation diverged: no gradient")
    table = {}
    for n in names:
        grad = g[n] if trusted else None
        ls = None if grad is None or J == 0 else grad * theta[n] / J
        table[n] = dict(value=theta[n], unit="-", gradient=grad, log_sensitivity=ls)
    return Sensitivity(objective=objective, gear=0, rpm=[], value=J if ok else math.nan, values=[J],
                       parameters=table, method=used, regimes=regimes, mle=mle, trusted=trusted, warnings=warnings,
                       settings=dict(model="gear_pair", frequency=float(params.frequency)))


def sensitivity(params: Params | None = None, *, gear: int = 2, rpm=None, objective: str = "rms_Xm2",
                parameters: list[str] | None = None, method: str = "tangent", mode: str = "auto",
                check: bool = True, members: int = 8, step: float = 0.05, seed: int = 0,
                transient: int | None = None, periods: int | None = None, steps: int | None = None,
                model: str = "twospeed") -> Sensitivity:
    """The gradient of `objective`, averaged over the speeds `rpm`, with respect to `parameters`.

    With `model='gear_pair'`, `params` are `GearPairParams`, the operating point is their
    `frequency` (no `rpm`), the objectives `ppv_X`, `rms_X`, `rms_ac_X`, the method 'tangent'.

    Arguments:
        params: model parameters (default: the paper's).
        gear: engaged gear (1 or 2); rpm: one speed or a list (rev/min), equal weights.
        objective: a name of `objectives.objective_names(gear)`.
        parameters: names to differentiate (default: every continuous parameter).
        method: 'tangent' (exact derivative of the computed J) or 'ensemble' (smoothed slope,
            see the module docstring; costs 2 x members evaluations of J per parameter).
        mode: 'auto' (forward for <= 8 parameters, else reverse), 'reverse' or 'forward'.
        check: measure the Lyapunov exponent at each speed first; with 'tangent', a chaotic
            speed withholds the gradient (trusted=False, a warning naming the speeds).
        members, step, seed: the ensemble's size, relative step (log space) and PRNG seed.
        transient, periods, steps: as `simulate` (its defaults when None).
    """
    if model == "gear_pair":
        if method != "tangent":
            raise ParameterError("method = 'ensemble' is available for the twospeed model only")
        if mode not in MODES:
            raise ParameterError(f"mode = {mode!r} is not a mode: choose one of {', '.join(MODES)}")
        return _pair_sensitivity(params, objective, parameters, mode, check, transient, periods, steps)
    if model != "twospeed":
        from jaxgear.models import get_model

        get_model(model)
    if rpm is None:
        raise ParameterError("--rpm is required for the twospeed model (one speed or A:B:N)")
    params = Params() if params is None else params
    gear = twospeed.check_gear(gear)
    objectives.check_objective(objective, gear)
    if method not in METHODS:
        raise ParameterError(f"method = {method!r} is not a method: choose one of {', '.join(METHODS)}")
    if mode not in MODES:
        raise ParameterError(f"mode = {mode!r} is not a mode: choose one of {', '.join(MODES)}")
    allowed = objectives.differentiable_parameters(params)
    names = list(allowed) if parameters is None else list(parameters)
    for n in names:
        if n not in allowed:
            raise ParameterError(f"parameter {n!r} cannot be differentiated: choose among the continuous parameters "
                                 f"({', '.join(allowed)})")
    if not names:
        raise ParameterError("parameters: give at least one parameter to differentiate")
    if method == "ensemble" and (members < 2 or not 0 < step < 1):
        raise ParameterError(f"ensemble needs members >= 2 (got {members}) and 0 < step < 1 (got {step})")
    band = objectives.make_band(params, gear, rpm, transient=transient, periods=periods, steps=steps)
    info = field_info(Params)
    warnings: list[str] = []
    regimes, mle = (["unchecked"] * len(band.rpm), np.full(len(band.rpm), np.nan))
    if check:
        regimes, mle = regularity(params, gear, band)
    chaotic = [r for r, g in zip(band.rpm, regimes) if g == "chaotic"]
    theta = {n: float(getattr(params, n)) for n in names}
    settings = dict(steps=band.steps.tolist(), transient=band.transient.tolist(), record=band.record.tolist(),
                    method=method)

    if method == "tangent":
        used = ("forward" if len(names) <= FORWARD_LIMIT else "reverse") if mode == "auto" else mode
        withhold = bool(chaotic)
        if withhold:
            v, ok, _ = objectives.band_values(params, gear, band, objective)
            grads = {n: None for n in names}
            warnings.append(
                f"chaotic at {', '.join(f'{r:g}' for r in chaotic)} rpm (maximal Lyapunov exponent > 0): the "
                f"derivative of a long-time average of chaotic motion grows with the averaging time and says "
                f"nothing about the average; gradient withheld. Use method='ensemble' (--method ensemble) for "
                f"the slope of the ensemble-averaged objective, or a band of regular speeds")
        else:
            v, ok, g = objectives.band_values(params, gear, band, objective, theta, mode=used)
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
        v, ok, grads, stderr = _ensemble(params, gear, band, objective, names, members, step, seed, info)
        settings.update(members=members, step=step, seed=seed)
        withhold = False
    failed = [r for r, good in zip(band.rpm, ok) if not good]
    if failed:
        warnings.append(f"the simulation diverged at {', '.join(f'{r:g}' for r in failed)} rpm: no gradient there "
                        f"(try more --steps)")
        grads = {n: None for n in names}
    J = float(np.mean(v)) if not failed else math.nan
    table = {}
    for n in names:
        p = theta[n]
        g = grads[n]
        ls = None if g is None or not math.isfinite(J) or J == 0 else g * p / J
        row = dict(value=p, unit=info[n]["unit"], gradient=g, log_sensitivity=ls)
        if used == "ensemble":
            row["stderr"] = stderr[n]
        table[n] = row
    return Sensitivity(objective=objective, gear=gear, rpm=band.rpm.tolist(), value=J, values=np.asarray(v).tolist(),
                       parameters=table, method=used, regimes=list(regimes), mle=np.asarray(mle).tolist(),
                       trusted=not (withhold or failed), warnings=warnings, settings=settings)


def _ensemble(params, gear, band, objective, names, members, step, seed, info):
    """Central differences of the `members`-averaged objective at p exp(+-step) (or p +- a step at p = 0)."""
    base = {n: float(getattr(params, n)) for n in names}
    plus, minus = [], []
    for n in names:
        p = base[n]
        if p != 0:
            plus.append(p * math.exp(step))
            minus.append(p * math.exp(-step))
        else:
            d = _zero_step(n, info[n]["unit"], params, step)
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
    v_lanes, ok_lanes, _ = objectives.band_values(params, gear, band, objective, theta, mode="lanes", keys=keys)
    v_lanes = np.asarray(v_lanes)
    ok = np.asarray(ok_lanes).all(axis=1)
    sides = v_lanes[:, :L].reshape(len(band.rpm), n_par, 2, members).mean(axis=0)  # band average per lane
    v = v_lanes[:, L:].mean(axis=1)  # per speed: the ensemble average at the base point
    grads, stderr = {}, {}
    for i, n in enumerate(names):
        diff = (sides[i, 0] - sides[i, 1]) / (plus[i] - minus[i])  # (members,), common starts on both sides
        grads[n] = float(diff.mean())
        stderr[n] = float(diff.std(ddof=1) / math.sqrt(members))
    return v, ok, grads, stderr
