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
recorded.

A gradient through chaos is not meaningful (`jaxgear.sensitivity`: the tangent of a chaotic
record average grows like exp(lambda T), 1e30-1e90 at the band's speeds), so with `check` every
evaluation first measures the maximal Lyapunov exponent at each point of the band (one sweep,
~0.1 s after its compile), and where any point is chaotic the tangent gradient is not used:
J there is the average over `members` perturbed starts and dJ/dp its central difference over
p exp(+-step), with common random starts (`sensitivity(method='ensemble')`): the slope of the
ensemble-averaged objective, the one a statistically stationary response can be asked. A
tangent gradient that is not finite or whose log-sensitivity exceeds `ABSURD` (chaos the check
missed, or no check) is replaced in the same way. The history says, per evaluation, the band's
regime counts and which gradient was taken; the result is `trusted` only when the search
followed tangent gradients of regular motion alone, ended at a design with no chaotic point,
and no simulation diverged (the command line exits 3 otherwise, as `sensitivity` does). The
optimum reported is the best design evaluated, scouts included, so it is never worse than
the best scout.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import equinox as eqx
import numpy as np

from jaxgear.models import as_model
from jaxgear.params import ParameterError, check_integer, field_info
from jaxgear.progress import Progress
from jaxgear.studies import objectives
from jaxgear.studies.sensitivity import FORWARD_LIMIT, _ensemble, regularity

__all__ = ["Optimisation", "optimise", "parse_bounds", "ABSURD"]

# |d ln J / d ln p| beyond this is no derivative of a regular response: resonance peaks of the
# gearbox give log-sensitivities of order 1-100, a tangent through chaos 1e30 and more.
ABSURD = 1e4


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
    # one dict per evaluation: {"evaluation", "phase" (scout|search), "values", "objective", "gradient",
    # "gradient_source" (tangent|ensemble|None for a scout), "regimes" ({regime: points} of the band), "chaotic"}
    history: list
    evaluations: int  # evaluations of J: scouts (J only) + search steps (J and gradient)
    success: bool
    message: str
    regimes: dict  # {"initial": [...], "final": [...]} per speed
    warnings: list[str]
    diverged: bool  # a simulation of the search diverged (the search stopped there)
    trusted: bool  # tangent gradients of regular motion only, a regular optimum, nothing diverged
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
             periods: int | None = None, steps: int | None = None, members: int = 8, step: float = 0.05,
             seed: int = 0, on_evaluation: Callable[[dict], None] | None = None) -> Optimisation:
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
        check: measure the band's regimes (Lyapunov exponent) at every evaluated design; where a
            point is chaotic, take the ensemble slope instead of the tangent gradient.
        members, step, seed: the ensemble's perturbed starts, relative step (log space) and PRNG
            seed, as `sensitivity(method='ensemble')`.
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
    members = check_integer("members", members, 2)
    seed = check_integer("seed", seed, None)
    if not (isinstance(step, (int, float)) and math.isfinite(step) and 0 < step < 1):
        raise ParameterError(f"step = {step!r} is not allowed: the ensemble's relative step must be in (0, 1)")
    info = field_info(type(model.params))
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

        where = [f"{r:g} rpm" for r in band.rpm] if model.speed_axis else [model.label()]
        point_regimes: dict = {}  # design (rounded values) -> the band's regimes, per point

        def regimes_at(theta):
            if not check:
                return ["unchecked"] * len(where)
            key = tuple(round(v, 12) for v in theta.values())
            if key not in point_regimes:
                point_regimes[key] = regularity(model.replace(**theta), band)[0]
            return point_regimes[key]

        def record(theta, J, grad_p, phase, source, regimes):
            counts = {r: regimes.count(r) for r in sorted(set(regimes))}
            entry = dict(evaluation=len(history) + 1, phase=phase, values=theta, objective=J,
                         gradient=None if grad_p is None else dict(zip(names, grad_p.tolist())),
                         gradient_source=source, regimes=counts, chaotic=counts.get("chaotic", 0))
            history.append(entry)
            bar.advance(1, note=f"best J = {min(h['objective'] for h in history):.6g}")
            if on_evaluation is not None:
                on_evaluation(entry)

        def diverged_at(ok, theta):
            bad = ", ".join(f"{r:g} rpm" for r in band.rpm[~np.asarray(ok)]) if model.speed_axis else model.label()
            return _Diverged(f"the simulation diverged at {bad} with {theta}")

        def evaluate(w):
            p = values_of(w)
            theta = dict(zip(names, p.tolist()))
            regimes = regimes_at(theta)
            chaotic = [x for x, r in zip(where, regimes) if r == "chaotic"]
            grad_p = None
            if not chaotic:
                v, ok, g = objectives.band_values(model, band, objective, theta, mode=mode)
                if not ok.all():
                    raise diverged_at(ok, theta)
                J = float(np.mean(v))
                grad_p = np.array([float(np.mean(g[n])) for n in names])
                logs = grad_p * p / J if J != 0 else grad_p
                if not (np.all(np.isfinite(grad_p)) and np.all(np.abs(logs) <= ABSURD)):
                    warnings.append(f"the tangent gradient at {theta} is not a derivative of a regular response "
                                    f"(d ln J / d ln p = {', '.join(f'{x:.3g}' for x in logs)}): the ensemble "
                                    "slope was taken instead")
                    grad_p = None
            if grad_p is None:
                v, ok, grads, _ = _ensemble(model.replace(**theta), band, objective, names, members, step, seed,
                                            info)
                if not np.asarray(ok).all():
                    raise diverged_at(ok, theta)
                J = float(np.mean(v))
                grad_p = np.array([grads[n] for n in names])
                source = "ensemble"
            else:
                source = "tangent"
            record(theta, J, grad_p, "search", source, regimes)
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
                theta = {n: float(lanes[n][k]) for n in names}
                record(theta, float(J_scout[k]), None, "scout", None, regimes_at(theta))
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
            end, J_end = start, math.nan  # replaced below by the best design evaluated, if any
            success = False
            message = str(err) if diverged else f"STOP: the budget of {max_evaluations} evaluations is spent"
            if diverged:
                warnings.append(f"{err}; choose other bounds or more --steps")
        if J0 is None:
            J0 = history[0]["objective"] if history else math.nan
        # The optimum is the best design evaluated (scouts included): never worse than the best scout,
        # and on the search's own values when L-BFGS-B's last iterate is it.
        finite = [h for h in history if math.isfinite(h["objective"])]
        if finite:
            top = min(finite, key=lambda h: h["objective"])
            if not math.isfinite(J_end) or top["objective"] < J_end:
                end, J_end = np.log(np.array([top["values"][n] for n in names]) / lo), top["objective"]
        initial_values = dict(zip(names, values_of(w0).tolist()))
        final_values = dict(zip(names, values_of(end).tolist()))
        regimes = {"initial": ["unchecked"] * len(where), "final": ["unchecked"] * len(where)}
        if check and math.isfinite(J_end):
            regimes = {"initial": regimes_at(initial_values), "final": regimes_at(final_values)}
            for when in ("initial", "final"):
                chaotic = [x for x, g in zip(where, regimes[when]) if g == "chaotic"]
                if chaotic:
                    warnings.append(f"the {when} design is chaotic at {', '.join(chaotic)}: J there is a statistic "
                                    f"of chaotic motion (a search step there takes the average of {members} perturbed "
                                    "starts and its slope)")
        ensemble = [h["evaluation"] for h in history if h["gradient_source"] == "ensemble"]
        if ensemble:
            warnings.append(f"the tangent gradient was not used at evaluation(s) {', '.join(map(str, ensemble))} "
                            f"(chaos): the search followed the ensemble slope there")
        trusted = (not diverged and math.isfinite(J_end) and not ensemble
                   and "chaotic" not in regimes["final"])
        return Optimisation(objective=objective, model=model.name, gear=model.options().get("gear"),
                            rpm=band.rpm.tolist() if model.speed_axis else [], parameters=names,
                            bounds={n: [float(a), float(b)] for n, a, b in zip(names, lo, hi)},
                            initial=dict(values=initial_values, objective=J0), final=dict(values=final_values,
                            objective=J_end), history=history, evaluations=len(history), success=success,
                            message=message, regimes=regimes, warnings=warnings, diverged=diverged,
                            trusted=trusted, seconds=time.perf_counter() - t_start)
