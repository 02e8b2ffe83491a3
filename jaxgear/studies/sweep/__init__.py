"""Bifurcation sweeps: thousands of operating points of any model in one compiled computation.

`bifurcation(...)` integrates every point of a (parameter x speed) grid with the fixed-step
engine of `jaxgear.integrate` (the same computation as `simulate`), discards transients and
keeps, per point, the Poincare samples of the model's observables (values and rates once per
period) and PPV/RMS over every step of the record. Memory grows with the samples kept, never
with the steps taken.

Sweep modes:

* `independent`: every point from the initial state, all in parallel (batches of points
  sharing their step counts, vmapped, in a `lax.map`, dealt over devices).
* `forward` / `backward` / `both`: numerical continuation along the sweep axis (the speed, or
  the parameter when one speed is given): each point starts from the final state of its
  neighbour, with the forcing phase kept continuous (t0' = t_end w_old / w_new), so jumps and
  hysteresis appear. The axis is cut into pieces of equal work that run side by side (`chain`
  'auto': as many as the engine's cost table finds quickest, one where that is one chain per
  direction; `chunks` to choose), each starting `overlap` points early from the initial state.
  At every seam the overlap is compared with the previous piece's chain (regime and Poincare
  quantiles, as the ensemble compares its members); a piece that is on another attractor there
  is run again from the previous piece's end state, until every seam agrees: the result is the
  sequential chain's branch at every point (`modes.run_chains`). `chain='sequential'`: one chain
  per direction.
* `ensemble`: `members` runs per point from randomly perturbed initial states
  (`Model.perturb`), clustered into distinct attractors by their Poincare sets
  (`classify.count_attractors`).

The parts: `grid` (axes and loop bounds), `modes` (the compiled programs), `dataset` (the
labelled result); the batch layout and the devices are `jaxgear.placement`.
"""

from __future__ import annotations

import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from jaxgear.models import Model, as_model
from jaxgear.models.base import check_distinct
from jaxgear.params import ParameterError, check_integer
from jaxgear.placement.memory import check_fits, check_work
from jaxgear.progress import Progress
from jaxgear.studies.sweep.dataset import sweep_dataset
from jaxgear.studies.sweep.grid import make_grid
from jaxgear.studies.sweep.modes import point, run_chains, run_independent

__all__ = ["bifurcation", "exponent_derivative", "SWEEPS", "CHAINS"]

SWEEPS = ("independent", "forward", "backward", "both", "ensemble")
CHAINS = ("auto", "parallel", "sequential")


def _axes(model: Model, rpm, param, values):
    """Validated axis values: (speeds (n_r,), values (n_v,) or None)."""
    if model.speed_axis is not None:
        speeds = model.check_speeds(rpm)
    else:
        if rpm is not None:
            raise ParameterError(f"model {model.name!r} has no input speed: sweep a parameter with param/values instead")
        if param is None:
            raise ParameterError(f"model {model.name!r} needs a parameter axis (e.g. param='frequency', values=...)")
        speeds = np.array([1.0])
    if (param is None) != (values is None):
        raise ParameterError("param and values go together: name the parameter and give its values")
    if param is not None:
        model.check_axis(param)
        if isinstance(values, (str, bytes)):
            raise ParameterError(f"values of {param} must be numbers, got the text {values!r}")
        try:
            values = np.atleast_1d(np.asarray(values, dtype=float))
        except (TypeError, ValueError):
            raise ParameterError(f"values of {param} must be numbers, got {values!r}") from None
        if values.ndim != 1 or values.size == 0:
            raise ParameterError(f"values of {param} must be one value or a non-empty 1-D list")
        model.check_values(param, values)  # one-line error naming the field and its range
        check_distinct(param, values)
    return speeds, values


def bifurcation(model=None, *, gear: int | None = None, rpm=None, param: str | None = None, values=None,
                sweep: str = "independent", transient: int | None = None, periods: int | None = None,
                steps: int | None = None, chain: str = "auto", chunks: int | None = None, overlap: int = 2,
                members: int = 8,
                seed: int = 0, batch_size: int = 128, attractor_tolerance: float = 0.1,
                lyapunov: bool = False, settle: bool = True, progress: bool = False) -> xr.Dataset:
    """Bifurcation data of a model over its speed axis (`rpm`) and/or values of parameter `param`.

    `model` is a `Model`, parameters of a registered model, a model name or None (the twospeed
    model); `gear` selects the twospeed model's engaged gear. Returns an xarray Dataset with
    dims `rpm` (models with a speed axis), `param` (if given), `direction` (for `both`),
    `member` (ensemble) and `sample` (Poincare index), holding the Poincare samples of each
    observable (`Xm2`, `Xm0`; `X` for the gear pair) and their rates, `ppv_*`, `rms_*`,
    `mean_*`, `regime`, `period`, `status` and, for `ensemble`, `n_attractors`. Failed points
    are NaN with status 'diverged'; the rest are untouched.

    With `lyapunov`, the maximal Lyapunov exponent is propagated alongside (`jax.linearize` of
    each step, renormalised every period, the model's neutral directions projected out, its
    metric) over the record: `mle` (per unit of the model's time), `mle_per_period`, and
    `regime` becomes 'chaotic' where the model's threshold says so.

    Continuation (`sweep` forward, backward, both) runs each direction's chain in `chunks` pieces
    side by side, verified at their seams (see the module's text): `chain` 'auto' lets the engine's
    cost table choose how many (one where cutting would not pay), 'parallel' at least two,
    'sequential' one chain per direction; `overlap` (>= 1 with pieces) points are compared at each
    seam. The dataset's attributes `chain_pieces`, `seams_recomputed` and `chain_passes` say what ran.

    `settle` (default): a point's transient ends once its Poincare section repeats, one whole orbit
    of up to `model.settle_history()` periods within `modes.SETTLE_TOLERANCE` (`integrate.settle`);
    a point that does not settle runs the whole transient. The record is as long either way.
    `transient_periods` says how many periods each point ran. `settle=False`: the fixed transient.

    `progress`: show the points done, rate and ETA on stderr (`jaxgear.progress`; a live bar in
    a terminal or notebook, else one line at the end). The numbers do not depend on it.
    """
    model = as_model(model, gear=gear)
    if sweep not in SWEEPS:
        raise ParameterError(f"sweep = {sweep!r} is not a sweep mode: choose one of {', '.join(SWEEPS)}")
    transient = None if transient is None else check_integer("transient", transient, 0)
    steps = None if steps is None else check_integer("steps", steps, 1)
    members = check_integer("members", members, 1)
    overlap = check_integer("overlap", overlap, 0)
    batch_size = check_integer("batch_size", batch_size, 1)
    seed = check_integer("seed", seed, None)
    chunks = None if chunks is None else check_integer("chunks", chunks, 1)
    if not isinstance(settle, (bool, np.bool_)):
        raise ParameterError(f"settle = {settle!r} is not allowed: True (a transient ends once settled) or False")
    if chain not in CHAINS:
        raise ParameterError(f"chain = {chain!r} is not a way to run a continuation: choose one of {', '.join(CHAINS)}")
    if chain != "auto" and sweep not in ("forward", "backward", "both"):
        raise ParameterError(f"chain = {chain!r} is for continuation sweeps (forward, backward, both), not {sweep}")
    if chunks is not None and chunks > 1 and chain == "sequential":
        raise ParameterError(f"chunks = {chunks} cuts the chain into pieces: not with chain = 'sequential'")
    if chunks is not None and chunks > 1 and overlap < 1:
        raise ParameterError("overlap = 0 leaves the seams of a chunked continuation unchecked: must be >= 1")
    if not (isinstance(attractor_tolerance, (int, float)) and math.isfinite(attractor_tolerance)
            and attractor_tolerance >= 0):
        raise ParameterError(f"attractor_tolerance = {attractor_tolerance!r} is not allowed: must be a finite "
                             "distance >= 0 (in units of the observables)")
    speeds, values = _axes(model, rpm, param, values)
    n_r, n_v = len(speeds), (len(values) if values is not None else 1)
    samples_per_period = 1  # sweeps keep Poincare samples and per-step extrema/moments, no series
    grid = make_grid(model, speeds, values, param, transient, steps)
    n_record = model.default_record() if periods is None else check_integer("periods", periods, 3)
    K = members if sweep == "ensemble" else 1
    n_dir = 2 if sweep == "both" else 1
    # per point: the section (values and rates), the tangent's growth; on the devices, on the host, in the dataset
    check_fits(4 * 8.0 * n_dir * n_r * n_v * K * n_record * (2 * len(model.observables) + 1),
               f"a sweep of {n_dir * n_r * n_v * K} points x {n_record} periods",
               "fewer points or --members, fewer --periods, or a chunked `jaxgear map`")
    work = float(np.sum(grid.steps * (grid.transient_fresh + n_record))) * n_dir * K
    check_work(work, f"a sweep of {n_dir * n_r * n_v * K} points", "fewer points, --steps, --transient-periods or --periods")
    traced = model.float64()
    history = int(model.settle_history()) if settle else 0
    started = time.perf_counter()
    label = f"{sweep} sweep" + (" with Lyapunov exponents" if lyapunov else "")
    with Progress(label, n_dir * n_r * n_v * K, enabled=progress) as bar:
        if sweep in ("independent", "ensemble"):
            res = run_independent(traced, param, grid, n_record, samples_per_period, K, seed, batch_size, lyapunov,
                                  bar.live, history)
            if sweep == "independent":
                res = {k: a[:, :, :, 0] for k, a in res.items()}
            directions = None
        else:
            directions = ("forward", "backward") if sweep == "both" else (sweep,)
            along_speed = n_r > 1 or n_v == 1
            res, facts = run_chains(traced, param, grid, n_record, samples_per_period, directions, along_speed,
                                    chunks, overlap, lyapunov, bar.live, attractor_tolerance,
                                    parallel={"auto": None, "parallel": True, "sequential": False}[chain],
                                    settle=history)
        if not bar.live:  # the one line at the end counts them all
            bar.advance(n_dir * n_r * n_v * K)
    elapsed = time.perf_counter() - started
    ds = sweep_dataset(model, grid, param, res, sweep, directions, n_record, elapsed, attractor_tolerance, lyapunov)
    ds.attrs["settle_history"] = history
    if directions is not None:
        ds.attrs.update(facts)
    return ds


def exponent_derivative(model=None, *, gear: int | None = None, rpm: float | None = None, param: str,
                        transient: int | None = None, periods: int | None = None, steps: int | None = None):
    """The maximal Lyapunov exponent of one point and its derivative d mle / d param.

    Forward-mode differentiation (`jax.jvp`) through the whole computation: the transient, the
    state steps and the linearised tangent steps with their renormalisations. Meaningful where
    the exponent depends smoothly on the parameter (regular windows); in chaotic windows the
    finite-time exponent is a rough function of the parameter and its derivative says little.
    Returns (mle, d mle / d param) in the units of `mle` per unit of the parameter.
    """
    model = as_model(model, gear=gear, rpm=rpm, need_speed=True)
    model.check_axis(param)
    speeds = np.array([float(getattr(model, model.speed_axis))]) if model.speed_axis else np.array([1.0])
    value = float(model.value(param))
    grid = make_grid(model, speeds, np.array([value]), param, transient, steps)
    n_record = model.default_record() if periods is None else int(periods)
    x = jax.tree_util.tree_map(lambda a: a[0], grid.leaves(np.array([0]), np.array([0])))
    return _exponent_jvp(model.float64(), param, n_record, x)


@eqx.filter_jit
def _exponent_jvp(model, param, n_record, x):
    def mle(value):
        xv = dict(x, value=value)
        out = point(model, param, n_record, 1, xv, jnp.zeros(()), 0.0, True, x["steps"], x["transient_fresh"],
                    lyapunov=True)[0]
        return jnp.sum(out.log_stretch) / (n_record * out.period)

    return jax.jvp(mle, (x["value"],), (jnp.ones_like(x["value"]),))
