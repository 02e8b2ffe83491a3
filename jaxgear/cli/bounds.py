"""The work a command plans, counted and bounded before anything is compiled, and refused by the user's own options.

Every command counts the integration steps it plans from its options alone (points x periods x
steps per period x the tangents it carries) and refuses more than
`jaxgear.placement.memory.MAX_STEPS` in one line that names the options to lower, before any
compile. The counts are upper bounds of what the command may do, not estimates of what it will:

* a sweep, a map, `simulate`: their studies count exactly (`check_work` there);
* `sensitivity`, tangent method: the band (transient + record, every speed) once for the value
  and the Lyapunov check, and once more per parameter (a forward tangent each; reverse mode
  costs a few bands whatever the count); ensemble method: 2 x members bands per parameter and
  members at the design itself;
* `optimise`: the scouts (one band each) and every other evaluation (a band with a tangent per
  parameter);
* `continuation`: the transient, the first shooting (at most 21 Newton iterations) and, per point
  of the branch, at most 10 corrector iterations and one measure of the orbit, each `period`
  forcing periods with the Jacobian (one tangent per state coordinate and one for the
  parameter); the period-doubled branch (`--doubled-out`) counts again at twice the period, the
  brute-force sweep beneath it (`--sweep-points`) both directions.

A speed so low that one forcing period would take more than `jaxgear.models.base.MAX_STEPS_PER_PERIOD` steps
(1e-300 rpm overflows the count) is refused by `--rpm` and its value, not by the derived count.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from jaxgear.errors import ParameterError
from jaxgear.placement.memory import check_work

if TYPE_CHECKING:  # the models load JAX: not needed to refuse a mistake in the options
    from jaxgear.models import Model

__all__ = ["MAX_MEMBERS", "check_speeds", "check_axes", "band_steps", "check_sensitivity",
           "check_optimise", "check_continuation"]

MAX_MEMBERS = 4096  # an ensemble slope's standard error falls as 1/sqrt(members): 4096 gives 1.6 % of one member's


def check_speeds(m: Model, speeds, option: str = "--rpm") -> None:
    """Refuse, by `option` and its value, a speed whose forcing period would take more than `MAX_STEPS_PER_PERIOD` steps
    (the model's own rule, `Model.check_steps`, said in the option's words)."""
    if m.speed_axis is None or speeds is None:
        return
    m.check_speeds(speeds, option)


def check_axes(m: Model, param: str | None, speeds_given: bool, values_option: str = "--values") -> None:
    """An axis named twice (`--param rpm` beside `--rpm`) is refused before any work."""
    if param is not None and speeds_given and m.speed_axis is not None and param == m.speed_axis:
        raise ParameterError(f"--param {param} is the speed, which --rpm gives: give the speeds once, with --rpm "
                             f"(or with --param {param} {values_option} A:B:N and no --rpm)")


def band_steps(m: Model, speeds, transient, periods, steps) -> float:
    """Integration steps of one evaluation of an objective over the band (transient and record, every speed)."""
    from jaxgear.studies.objectives import make_band

    check_speeds(m, speeds)
    band = make_band(m, speeds, transient=transient, periods=periods, steps=steps)
    return float(np.sum(band.steps.astype(float) * (band.transient + band.record)))


def _parameters(m: Model, names) -> int:
    return len(names) if names else len(m.differentiable_parameters())


def check_sensitivity(m: Model, speeds, names, method: str, members: int, check: bool, transient, periods,
                      steps) -> None:
    if method == "ensemble" and members > MAX_MEMBERS:  # (fewer than 2: `sensitivity` says why not)
        raise ParameterError(f"--members {members} is not allowed: an ensemble has 2 to {MAX_MEMBERS} members")
    band = band_steps(m, speeds, transient, periods, steps)
    n = _parameters(m, names)
    bands = members * (2 * n + 1) if method == "ensemble" else 1 + int(check) + n
    more = "fewer --members, " if method == "ensemble" else ""
    check_work(band * bands, f"sensitivity of {n} parameters ({bands} bands of {band:.3g} steps)",
               f"{more}fewer --params, speeds, --steps, --transient-periods or --periods")


def check_optimise(m: Model, speeds, names, starts: int, max_evaluations: int, transient, periods, steps,
                   members: int = 8, check: bool = True) -> None:
    if not 1 <= starts <= max_evaluations:
        return  # `optimise` refuses these counts itself, saying how they must relate
    if members > MAX_MEMBERS:  # (fewer than 2: `optimise` says why not)
        raise ParameterError(f"--members {members} is not allowed: an ensemble has 2 to {MAX_MEMBERS} members")
    band = band_steps(m, speeds, transient, periods, steps)
    n = len(names)
    # per search evaluation, at worst: the regime check, the tangent and then the ensemble slope
    search = int(check) + 1 + n + max(members, 2) * (2 * n + 1)
    bands = starts * (1 + int(check)) + max(max_evaluations - starts, 0) * search
    check_work(band * bands, f"{max_evaluations} evaluations over a band of {band:.3g} steps",
               "fewer --max-evaluations, --starts or --members, fewer speeds, --steps, --transient-periods or "
               "--periods")


def check_continuation(m: Model, axis: str, a: float, b: float, *, period: int, steps, transient, max_points: int,
                       doubled: bool, sweep_points: int) -> int | None:
    """Bound a branch's work; returns the steps per period the branch will use (the study's own rule)."""
    if not (np.isfinite(a) and np.isfinite(b)) or a == b:
        return None  # `follow_branch` refuses such a range, in its own words
    speed = axis == m.speed_axis
    if speed:
        for value in (a, b):
            check_speeds(m, value, "--values")
    if steps is None:
        lo, hi = sorted((a, b))
        steps = int(np.max(m.default_steps({axis: np.linspace(lo, hi, 9)}))) if axis in m.operating \
            else int(np.max(m.with_values({axis: a}).default_steps()))
    n_transient = int(m.with_values({axis: a}).default_transient()) if transient is None else int(transient)
    tangents = len(m.state_names) + 2  # the state, its Jacobian's columns, the parameter's column
    branch = float(21 + 11 * max_points) * period * steps * tangents
    work = float(n_transient) * steps + branch * (3 if doubled else 1)  # the doubled branch at twice the period
    if sweep_points:
        work += 2.0 * sweep_points * (n_transient + m.default_record()) * steps
    check_work(work, f"a transient of {n_transient} periods and a branch of up to {max_points} orbits of {period} periods x {steps} steps"
               + (" and its period-doubled branch" if doubled else ""),
               "fewer --max-points, a smaller --period, fewer --steps, --transient-periods or --sweep-points")
    return steps
