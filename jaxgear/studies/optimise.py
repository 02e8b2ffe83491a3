"""Gradient-based design: tune parameters (by default the bearing stiffness) to minimise a vibration objective.

Problem: minimise J(p) (a band average of `jaxgear.studies.objectives`, any model) over p in a box
lo_i <= p_i <= hi_i, in log space: the search variable is w_i = ln(p_i / lo_i) in
[0, ln(hi_i / lo_i)], so a stiffness spanning decades is searched evenly, and L-BFGS-B's
first trial step (of unit length) changes p by a factor e rather than jumping across the
box. The solver is scipy's L-BFGS-B, the standard for smooth box-constrained problems
(projected quasi-Newton steps with a line search); dJ/dw_i = p_i dJ/dp_i comes from
jaxgear's exact gradient (forward mode for <= 8 parameters, reverse beyond), and J from the
same program as `simulate`.

The landscape over a band of speeds is generally multimodal (each resonance that crosses
the band makes a valley), so `starts` > 1 first scouts J at log-spaced designs (one batched
call, no gradients) and starts L-BFGS-B from the best; every evaluation is counted and
recorded. The regime at the start and at the optimum is checked with the Lyapunov exponent:
a gradient through chaos is not meaningful (`jaxgear.sensitivity`), and a result that ends
in a chaotic band is flagged.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import equinox as eqx
import numpy as np

from jaxgear.models import as_model
from jaxgear.params import ParameterError, check_integer
from jaxgear.progress import Progress
from jaxgear.studies import objectives
from jaxgear.studies.sensitivity import FORWARD_LIMIT, regularity

__all__ = ["Optimisation", "optimise", "parse_bounds"]


class Optimisation(eqx.Module):
    """What `optimise` did: the history of every evaluation, the parameters and J before and after."""

    objective: str
    model: str
    gear: int | None
    rpm: list[float]
    parameters: list[str]
    bounds: dict  # name -> [lo, hi]
    initial: dict  # {"values": {name: p}, "objective": J}
    final: dict  # {"values": {name: p}, "objective": J}
    history: list  # one dict per evaluation: {"evaluation", "phase" (scout|search), "values", "objective", "gradient"}
    evaluations: int  # evaluations of J: scouts (J only) + search steps (J and gradient)
    success: bool
    message: str
    regimes: dict  # {"initial": [...], "final": [...]} per speed
    warnings: list[str]
    diverged: bool  # a simulation of the search diverged (the search stopped there)
    seconds: float

    @property
    def reduction(self) -> float:
        """Relative reduction of J, 1 - J_final / J_initial."""
        return 1.0 - self.final["objective"] / self.initial["objective"]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def parse_bounds(text: str, name: str) -> tuple[float, float]:
    """'LO:HI' -> (lo, hi) with 0 < lo < hi (log-space search)."""
    parts = text.split(":")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise ParameterError(f"bounds {text!r} for {name} are not LO:HI (two numbers)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ParameterError(f"bounds {text!r} for {name} are not allowed: need 0 < LO < HI (searched in log space)")
    return lo, hi


class _Diverged(Exception):
    pass


class _Budget(Exception):
    pass


def optimise(model=None, *, gear: int | None = None, rpm=None, objective: str | None = None,
             parameters: tuple[str, ...] = ("bearing_stiffness",), bounds: dict, starts: int = 1,
             max_evaluations: int = 30, tolerance: float = 1e-6, check: bool = True,
             progress: bool | Callable[[dict], None] = False, transient: int | None = None,
             periods: int | None = None, steps: int | None = None,
             on_evaluation: Callable[[dict], None] | None = None) -> Optimisation:
    """Minimise `objective` over the band `rpm` by tuning `parameters` within `bounds` (log space, L-BFGS-B).

    Arguments:
        model: a `Model`, parameters of a registered model, a model name or None (twospeed);
            `gear`, `rpm` as in `sensitivity` (a model without a speed axis: no `rpm`).
        objective: default `model.default_objective()`.
        bounds: {name: (lo, hi)}, 0 < lo < hi, for every name in `parameters`.
        starts: 1 starts from the current values (clipped into the box); n > 1 first
            evaluates J (no gradient, one batched call) at the current values and n - 1
            log-spaced points spanning the box, and searches from the best of them.
        max_evaluations: budget of evaluations in all (scouts included).
        tolerance: stop when the relative decrease of J per iteration falls below it.
        progress: True shows the evaluations done of the budget, the rate and the best J so far
            on stderr (`jaxgear.progress`); a callable is taken as `on_evaluation` (as before).
        on_evaluation: called with each history entry (the CLI prints them).
        transient, periods, steps: as `simulate`.
    """
    from scipy.optimize import minimize

    if callable(progress):
        on_evaluation, progress = progress, False
    t_start = time.perf_counter()
    model = as_model(model, gear=gear)
    objective = model.default_objective() if objective is None else objective
    model.check_objective(objective)
    allowed = model.differentiable_parameters()
    names = [parameters] if isinstance(parameters, str) else list(parameters)
    if not names:
        raise ParameterError("parameters: give at least one parameter to tune")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ParameterError(f"parameter {repeated[0]} is given more than once: tune each parameter once, with "
                             "one pair of bounds")
    for n in names:
        if n not in allowed:
            raise ParameterError(f"parameter {n!r} cannot be tuned: choose among the continuous parameters "
                                 f"({', '.join(allowed)})")
        if n not in bounds:
            raise ParameterError(f"bounds for {n} are missing: give --bounds LO:HI (0 < LO < HI)")
        lo, hi = (float(b) for b in bounds[n])
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ParameterError(f"bounds for {n} = ({lo:g}, {hi:g}) are not allowed: need 0 < LO < HI")
        model.check_values(n, np.array([lo, hi]))  # the whole box within the parameter's own range
    starts = check_integer("starts", starts, 1)
    max_evaluations = check_integer("max_evaluations", max_evaluations, 1)
    if starts > 1 and max_evaluations <= starts:
        raise ParameterError(f"max_evaluations = {max_evaluations} is not allowed with starts = {starts}: the scouts "
                             f"alone take {starts} evaluations; give at least {starts + 1}")
    extra = sorted(set(bounds) - set(names))
    if extra:
        raise ParameterError(f"bounds are given for {extra[0]}, which is not tuned: add it to the parameters or drop "
                             "its bounds")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise ParameterError(f"tolerance = {tolerance!r} is not allowed: must be a finite number > 0")
    with Progress(f"optimise {objective}", max_evaluations, "evaluations", enabled=progress) as bar:
        band = objectives.make_band(model, rpm, transient=transient, periods=periods, steps=steps)
        lo = np.array([float(bounds[n][0]) for n in names])
        hi = np.array([float(bounds[n][1]) for n in names])
        span = np.log(hi / lo)
        mode = "forward" if len(names) <= FORWARD_LIMIT else "reverse"
        warnings: list[str] = []
        history: list[dict] = []

        def values_of(w):
            return np.clip(lo * np.exp(w), lo, hi)

        def record(theta, J, grad_p, phase):
            entry = dict(evaluation=len(history) + 1, phase=phase, values=theta, objective=J,
                         gradient=None if grad_p is None else dict(zip(names, grad_p.tolist())))
            history.append(entry)
            bar.advance(1, note=f"best J = {min(h['objective'] for h in history):.6g}")
            if on_evaluation is not None:
                on_evaluation(entry)

        def evaluate(w):
            p = values_of(w)
            theta = dict(zip(names, p.tolist()))
            v, ok, g = objectives.band_values(model, band, objective, theta, mode=mode)
            if not ok.all():
                bad = ", ".join(f"{r:g} rpm" for r in band.rpm[~ok]) if model.speed_axis else model.label()
                raise _Diverged(f"the simulation diverged at {bad} with {theta}")
            J = float(np.mean(v))
            grad_p = np.array([float(np.mean(g[n])) for n in names])
            if not np.all(np.isfinite(grad_p)):
                raise _Diverged(f"the gradient overflowed at {theta} (chaotic motion? see jaxgear sensitivity)")
            record(theta, J, grad_p, "search")
            return J, grad_p * p  # dJ/dw, w = ln(p / lo)

        current = np.array([float(getattr(model.params, n)) for n in names])
        if np.any((current < lo) | (current > hi)):
            warnings.append("the initial values lie outside the bounds; the search starts from the nearest bound")
        w0 = np.log(np.clip(current, lo, hi) / lo)
        start = w0
        if starts > 1:
            # Scouts: the current design and log-spaced ones over the box, J only, in one batched call.
            grid = np.linspace(0.0, 1.0, starts - 1)[:, None] * span[None, :] if starts > 2 else span[None, :] * 0.5
            scouts = np.concatenate([w0[None, :], np.atleast_2d(grid)])
            lanes = {n: values_of(scouts)[:, i] for i, n in enumerate(names)}
            v, ok, _ = objectives.band_values(model, band, objective, lanes, mode="lanes")
            J_scout = np.where(ok.all(axis=0), v.mean(axis=0), np.inf)
            for k in range(len(scouts)):
                record({n: float(lanes[n][k]) for n in names}, float(J_scout[k]), None, "scout")
            start = scouts[int(np.argmin(J_scout))]
            J0 = float(J_scout[0])
        else:
            J0 = None
        cache: dict = {}

        scale: list = []

        def fun(w):
            # J / J_start: the gradient becomes the log-sensitivity d ln J / d ln p, of order 1, so the
            # quasi-Newton model's first (identity-Hessian) step is a sensible change of p.
            key = tuple(np.round(w, 14))
            if key not in cache:
                if len(cache) >= budget:  # scipy's maxfun may be overrun inside a line search; the budget may not
                    raise _Budget()
                J, g = evaluate(w)
                if not scale:
                    scale.append(abs(J) if J != 0 else 1.0)
                cache[key] = (J / scale[0], g / scale[0])
            return cache[key]

        # w = ln(p / lo): L-BFGS-B's first trial step has unit length, i.e. a factor e on p.
        budget = max(1, max_evaluations - (starts if starts > 1 else 0))
        diverged = False
        try:
            res = minimize(fun, start, jac=True, method="L-BFGS-B", bounds=[(0.0, float(s_)) for s_ in span],
                           options=dict(maxfun=budget, ftol=tolerance, gtol=1e-12, maxcor=10))
            end, J_end, message, success = res.x, float(res.fun) * scale[0], str(res.message), bool(res.success)
        except (_Diverged, _Budget) as err:
            diverged = isinstance(err, _Diverged)
            searched = [h for h in history if h["phase"] == "search"]
            if searched:
                last = min(searched, key=lambda h: h["objective"])
                end = np.log(np.array([last["values"][n] for n in names]) / lo)
                J_end = last["objective"]
            else:  # the very first evaluation diverged: the result says so, at the start
                end, J_end = start, math.nan
            success = False
            message = str(err) if diverged else f"STOP: the budget of {max_evaluations} evaluations is spent"
            if diverged:
                warnings.append(f"{err}; choose other bounds or more --steps")
        if J0 is None:
            J0 = history[0]["objective"] if history else math.nan
        best = (end, J_end)
        initial_values = dict(zip(names, values_of(w0).tolist()))
        final_values = dict(zip(names, values_of(best[0]).tolist()))
        regimes = {"initial": ["unchecked"] * len(band.rpm), "final": ["unchecked"] * len(band.rpm)}
        if check and math.isfinite(J_end):
            regimes["initial"] = regularity(model.replace(**initial_values), band)[0]
            regimes["final"] = regularity(model.replace(**final_values), band)[0]
            for when in ("initial", "final"):
                where = [f"{r:g} rpm" for r in band.rpm] if model.speed_axis else [model.label()]
                chaotic = [w for w, g in zip(where, regimes[when]) if g == "chaotic"]
                if chaotic:
                    warnings.append(f"the {when} design is chaotic at {', '.join(chaotic)}: gradients there are "
                                    f"not meaningful (see jaxgear sensitivity --method ensemble)")
        return Optimisation(objective=objective, model=model.name, gear=model.options().get("gear"),
                            rpm=band.rpm.tolist() if model.speed_axis else [], parameters=names,
                            bounds={n: [float(a), float(b)] for n, a, b in zip(names, lo, hi)},
                            initial=dict(values=initial_values, objective=J0), final=dict(values=final_values,
                            objective=best[1]), history=history, evaluations=len(history), success=success,
                            message=message, regimes=regimes, warnings=warnings, diverged=diverged,
                            seconds=time.perf_counter() - t_start)
