"""The model interface: one `eqx.Module` class per model, holding its parameters, read by every tool.

A model is a forced dynamical system dy/dt = f(t, y, args) whose steady states jaxgear studies:
`simulate`, every sweep mode of `bifurcation`, `lyapunov`, maps, objectives, `sensitivity`,
`optimise`, the netCDF writer, the figures and the command line all take any `Model`.

What a subclass provides (the abstract part is marked; everything else has a default):

* fields: `params`, a `ParameterSet` (validated, TOML, `--set`, `jaxgear params`), any
  operating-point leaves (the twospeed model's input speed `rpm`) and static options
  (`eqx.field(static=True)`, e.g. the engaged gear). Each quantity is stored once: the arrays
  the dynamics read are computed from the fields by `arrays()` when a computation starts.
* `arrays()` -> args: the assembled arrays the vector field reads (default: the parameters as
  float64 arrays); `prepare(args)`: operators derived from them once per integration, before
  any loop (default: none), so that a step does not rebuild them.
* **`vector_field(t, y, args)`** (diffrax's convention), **`initial_state(args)`**,
  **`period(args)`** (the stroboscopic period: the Poincare section is t0 + k period),
  **`observables`** (names of the dimensionless quantities the sweeps sample and classify),
  `observe(t, y, args)` -> (values, rates) (default: the first coordinates of y = [q, qdot]),
  `rate_factor(args)` (d values/dt = rates * rate_factor, default 1),
  `forcing_rate(args)` (the phase a continuation keeps continuous, default 2 pi / period).
* `extra_outputs`, `extras(t, y, args)`: further quantities whose moments the objectives use.
* integration defaults (host side): `default_steps`, `default_transient`, `default_record`;
  the divergence `bound` on |observable|.
* exponents: `tangent_start`, `tangent_project` (remove neutral directions), `tangent_norm`
  (the metric growth is measured in), `is_chaotic(mle, mle_per_period)`, `exponent_unit`.
* objectives: `objective_names()` (PPV, RMS and RMS of the fluctuation of every output by
  default), `objective(name, moments, args)`.
* `perturb(args, y, key)` (ensembles), `label()` and `describe(args)` (captions, attributes).
* optional, for speed: `lane_form(args, coefficients)` and `lane_dependence(name)`, the vector
  field split for the lane-major engine of the sweeps (`integrate.lanes`).

`speed_axis` names the operating leaf that `rpm=` (`--rpm`) sweeps, if the model has one;
`with_values({name: value})` sets operating leaves or parameters, traced values included (the
sweeps vmap over it); `replace(**changes)` does the same with validation.

See `docs/models.md` for a model written from scratch (Ueda's forced Duffing oscillator,
`examples/own_model.py`).
"""

from __future__ import annotations

import abc
import dataclasses
import difflib
import math
import warnings
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, PRNGKeyArray

from jaxgear.integrate.running import Moments
from jaxgear.params import ParameterError, ParameterSet, field_info

__all__ = ["Model", "MEASURES", "MAX_STEPS_PER_PERIOD", "check_distinct"]

# 1e8 steps of a forcing period: at the models' 1-2 us steps, a period of minutes (a speed of
# hundredths of a rpm), where a mesh-frequency study has lost its meaning
MAX_STEPS_PER_PERIOD = 10**8

# What an objective measures of an output over the record: PPV, RMS (mean included), RMS of the fluctuation.
MEASURES = ("ppv", "rms", "rms_ac")


def check_distinct(name: str, values: np.ndarray) -> np.ndarray:
    """`values` if no value repeats (an axis holds each value once), else a one-line `ParameterError`."""
    unique, counts = np.unique(values, return_counts=True)
    if np.any(counts > 1):
        raise ParameterError(f"{name} values repeat ({unique[counts > 1][0]:g}): give each value once")
    return values


def _as_float64(tree):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), tree)


class Model(eqx.Module):
    """Abstract base of every model (see the module docstring for what a subclass provides)."""

    params: eqx.AbstractVar[ParameterSet]

    name: ClassVar[str] = "model"
    speed_axis: ClassVar[str | None] = None
    time_unit: ClassVar[str] = "1"
    exponent_unit: ClassVar[str] = "1/time"
    bound: ClassVar[float] = 1e6
    steps: ClassVar[int] = 128  # default steps per period
    transient: ClassVar[tuple[int, int]] = (300, 150)  # default periods discarded: from the start, per continuation step
    record: ClassVar[int] = 128  # default periods recorded
    # the vector field is periodic in t with `period` (a forced oscillator): every lane of a section map may restart
    # each period at t = 0, the forcing then computed once for all lanes (the transmission's is not: its second mesh
    # has another period)
    periodic_field: ClassVar[bool] = False

    # --- names -----------------------------------------------------------------------------

    @property
    @abc.abstractmethod
    def observables(self) -> tuple[str, ...]:
        """Names of the dimensionless observables (sampled on the section, classified, PPV/RMS)."""

    def observable_meaning(self, name: str) -> tuple[str, float | None, str]:
        """What the dimensionless observable `name` is: (text, scale, unit), observable = quantity / scale.

        The text names the quantity and its normalisation for axes, long names and printed lines
        (e.g. "x_m2 / s (s = 40 um, half backlash)"); `scale` in `unit` turns the observable back
        into the physical quantity (None where the observable is a pure number of the model's own).
        """
        return f"observable {name}", None, "1"

    @property
    def extra_outputs(self) -> tuple[str, ...]:
        """Names of further outputs (`extras`) whose moments the objectives use."""
        return ()

    @property
    def outputs(self) -> tuple[str, ...]:
        """Every output whose extrema and moments a simulation keeps: observables, then extras."""
        return tuple(self.observables) + tuple(self.extra_outputs)

    @property
    def output_units(self) -> tuple[str, ...]:
        """Units of `outputs` (observables are dimensionless)."""
        return ("1",) * len(self.observables) + ("",) * len(self.extra_outputs)

    @property
    def coordinates(self) -> tuple[str, ...] | None:
        """Names of q when the state is y = [q, qdot] (datasets then hold q and qdot), else None."""
        return None

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state's entries (for datasets); default y0, y1, ..."""
        n = jax.eval_shape(lambda: self.initial_state(self.arrays())).shape[0]
        return tuple(f"y{i}" for i in range(n))

    # --- arrays ----------------------------------------------------------------------------

    def arrays(self):
        """The arrays the vector field reads, computed from the model's fields (default: the parameters)."""
        return _as_float64(self.params)

    def prepare(self, args):
        """Operators derived from `args` once per integration, before any loop (default: `args` unchanged)."""
        return args

    # --- dynamics --------------------------------------------------------------------------

    @abc.abstractmethod
    def vector_field(self, t, y, args) -> Float[Array, " n"]:
        """dy/dt at (t, y); reads parameters only from `args` (prepared or not)."""

    @abc.abstractmethod
    def initial_state(self, args) -> Float[Array, " n"]:
        """The state a run starts from (e.g. a static equilibrium)."""

    @abc.abstractmethod
    def period(self, args) -> Float[Array, ""]:
        """The stroboscopic period T (units of t): samples at t0 + k T form the Poincare section."""

    def forcing_rate(self, args) -> Float[Array, ""]:
        """Rate of the forcing phase (rad per unit of t): a continuation restarts at t' = phase / rate'."""
        return 2 * jnp.pi / self.period(args)

    def observe(self, t, y, args):
        """(values (k,), rates (k,)) of the observables; default: q_i and qdot_i, i < k, of y = [q, qdot]."""
        k, half = len(self.observables), y.shape[0] // 2
        return y[:k], y[half : half + k]

    def rate_factor(self, args):
        """d values / dt = rates * rate_factor(args) for `observe` and `output_values` (default 1: rates are derivatives).

        The loops take each step's extrema from the cubic Hermite interpolant of the values
        and their time derivatives (`integrate.running.add_step`).
        """
        return 1.0

    def extras(self, t, y, args) -> Float[Array, " m"]:
        """Values of `extra_outputs` at (t, y) (default none)."""
        return jnp.zeros(0, dtype=y.dtype)

    def output_values(self, t, y, args):
        """(every output, its rate): observables then extras (whose rates are not kept: zeros)."""
        value, rate = self.observe(t, y, args)
        extra = self.extras(t, y, args)
        return jnp.concatenate([value, extra]), jnp.concatenate([rate, jnp.zeros_like(extra)])

    def output_bound(self) -> np.ndarray:
        """|output| beyond this is a divergence: `bound` on the observables, none on the extras."""
        return np.concatenate([np.full(len(self.observables), self.bound), np.full(len(self.extra_outputs), np.inf)])

    def contact_margins(self, t, y, args):
        """Signed distances to the contact boundaries, (values (g,), time derivatives (g,)), or None (default).

        Positive on the side of the static equilibrium; a periodic orbit whose minimum of a
        margin passes through zero grazes that boundary (`studies.orbits`: the non-smooth
        bifurcation where contact is lost or impacts start).
        """
        return None

    def perturb(self, args, y, key: PRNGKeyArray):
        """y displaced at random for an ensemble member: coordinates within +-2, rates within +-1."""
        a, b = jax.random.split(key)
        half = y.shape[0] // 2
        return y + jnp.concatenate([jax.random.uniform(a, (half,), minval=-2.0, maxval=2.0),
                                    jax.random.uniform(b, (y.shape[0] - half,), minval=-1.0, maxval=1.0)])

    # --- the lane-major engine (optional) ----------------------------------------------------

    def lane_form(self, args, coefficients: tuple[str, ...] = ()):
        """This model at one point as an `integrate.lanes.LaneForm`, or None (the default).

        With a lane form, the wide batches of a sweep step in the lane-major layout (one
        shared GEMM per stage); without, they `vmap` `vector_field`. A pure function of
        `args` (the point's leaves are already in them); `coefficients` names the swept leaves
        whose part of the linear operator the form must give apart (`lane_dependence`).
        """
        return None

    def lane_dependence(self, name: str) -> str:
        """How the swept leaf `name` enters `lane_form`: "forcing", "affine" or "general" (default).

        "forcing": only the constant and the force's arrays change with it; "affine": also
        the linear part, as theta * A_theta (its `LaneForm.coefficients` entry); "general":
        anything else (a batch sweeping it vmaps `vector_field`). `tests/test_lanes.py`
        checks a model's answers against its assembly.
        """
        return "general"

    # --- integration defaults (host side, vectorised over points) ----------------------------

    def _points(self, points, name):
        """Values of `name` at the points (a dict of arrays), or the model's own value."""
        if points is not None and name in points:
            return np.asarray(points[name], dtype=float)
        return np.asarray(self.value(name), dtype=float)

    def _shape(self, points):
        return np.broadcast_shapes(*(np.shape(v) for v in (points or {}).values())) if points else ()

    def default_steps(self, points: dict | None = None, multiple: int = 1) -> np.ndarray:
        """Steps per period at each point (a dict of axis values), a multiple of `multiple`."""
        n = multiple * math.ceil(self.steps / multiple)
        return np.full(self._shape(points), n, dtype=np.int64)

    def default_transient(self, points: dict | None = None, continuation: bool = False) -> np.ndarray:
        """Periods discarded at each point: from the initial state, or per continuation step."""
        return np.full(self._shape(points), self.transient[1 if continuation else 0], dtype=np.int64)

    def default_record(self) -> int:
        """Periods recorded (at least 3: the section needs a sequence)."""
        return int(self.record)

    def settle_history(self) -> int:
        """The longest orbit, in forcing periods, that a settling transient looks for (`integrate.settle`): an
        orbit of n <= this many periods ends the transient once it has repeated whole (default 8)."""
        return 8

    # --- exponents ------------------------------------------------------------------------

    def tangent_start(self, args) -> Float[Array, " n"]:
        """Initial tangent of the maximal exponent (default: along every entry)."""
        n = self.initial_state(args).shape[0]
        return jnp.ones(n) / jnp.sqrt(n)

    def tangent_project(self, v, args):
        """v with neutral directions (symmetries, slaved coordinates) removed (default: v)."""
        return v

    def tangent_norm(self, v, args):
        """The linear scaling whose Euclidean norm measures a tangent's growth (default: v)."""
        return v

    def is_chaotic(self, mle, mle_per_period):
        """Whether a finite-time maximal exponent says chaos (default: > 0.01 per period)."""
        return mle_per_period > 0.01

    # --- objectives -----------------------------------------------------------------------

    def _measures(self) -> dict:
        table = {}
        for j, out in enumerate(self.outputs):
            for m in MEASURES:
                table[f"{m}_{out}"] = (m, j)
        return table

    def objective_names(self) -> list[str]:
        """Every objective: `ppv_`, `rms_`, `rms_ac_` of each output (observables first)."""
        return list(self._measures())

    def objective_unit(self, name: str) -> str:
        """Unit of the objective `name` (that of its output)."""
        table = self._measures()
        return self.output_units[table[name][1]] if name in table else "1"

    def objective_meaning(self, name: str) -> tuple[str, float | None, str]:
        """What the objective `name` is, as `observable_meaning`: e.g. ("rms of x_m2 / s (s = 40 um, half
        backlash)", 4e-5, "m") for `rms_Xm2`; an extra output's objective is in its own unit (scale None)."""
        kind, j = self._measures()[self.check_objective(name)]
        out = self.outputs[j]
        what = {"ppv": "PPV", "rms": "RMS", "rms_ac": "RMS about the mean"}.get(kind, kind)
        if out in self.observables:
            text, scale, unit = self.observable_meaning(out)
            return f"{what} of {text}", scale, unit
        return f"{what} of {out}", None, self.output_units[j]

    def default_objective(self) -> str:
        return f"rms_{self.observables[0]}"

    def check_objective(self, name: str) -> str:
        """`name` if it is an objective of this model, else a one-line `ParameterError`."""
        names = self.objective_names()
        if name not in names:
            raise ParameterError(f"objective {name!r} is not available for {self.label()}: choose one of "
                                 f"{', '.join(names)}")
        return name

    def objective(self, name: str, moments: Moments, args):
        """The objective `name` from the moments of `outputs` over the record."""
        kind, j = self._measures()[name]
        if kind == "ppv":
            return moments.maximum[j] - moments.minimum[j]
        if kind == "rms":
            return jnp.sqrt(moments.mean_square[j])
        return jnp.sqrt(jnp.maximum(moments.mean_square[j] - moments.mean[j] ** 2, 0.0))

    # --- operating point and parameters ---------------------------------------------------

    def float64(self) -> "Model":
        """The model with every leaf a float64 array, so that `jit` traces its values instead of specialising on them."""
        return _as_float64(self)

    @classmethod
    def create(cls, params: ParameterSet | None = None, **options) -> "Model":
        """The model from parameters (default ones if None) and options (the fields of the model class)."""
        if params is not None:
            options["params"] = params
        return cls(**options)

    @property
    def operating(self) -> tuple[str, ...]:
        """Names of the model's own leaves that sweeps may set (besides the parameters)."""
        return tuple(f.name for f in dataclasses.fields(self)
                     if f.name != "params" and not f.metadata.get("static", False))

    def value(self, name):
        """The value of an operating leaf or a parameter."""
        return getattr(self, name) if name in self.operating else getattr(self.params, name)

    def with_values(self, values: dict) -> "Model":
        """The model with some operating leaves or parameters set (traced values allowed; not validated)."""
        if not values:
            return self
        names = list(values)
        where = lambda m: [getattr(m, n) if n in self.operating else getattr(m.params, n) for n in names]  # noqa: E731
        return eqx.tree_at(where, self, [values[n] for n in names])

    def replace(self, **changes) -> "Model":
        """A copy with operating leaves, options or parameters changed, validated like a construction."""
        fields = {f.name for f in dataclasses.fields(self)}
        own = {k: v for k, v in changes.items() if k in fields}
        par = {k: v for k, v in changes.items() if k not in fields}
        if par:
            own["params"] = own.get("params", self.params).replace(**par)
        return dataclasses.replace(self, **own)

    def differentiable_parameters(self) -> list[str]:
        """The continuous scalar parameters (all but discrete choices and harmonic tables)."""
        return [f.name for f in dataclasses.fields(self.params) if f.metadata.get("kind") not in ("static", "harmonics")]

    def check_axis(self, name: str) -> str:
        """`name` if a sweep may run along it (an operating leaf or a continuous parameter), else a one-line error."""
        if name in self.operating:
            return name
        fields = {f.name: f for f in dataclasses.fields(self.params)}
        if name not in fields:
            hint = difflib.get_close_matches(name, list(fields) + list(self.operating), n=1)
            extra = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise ParameterError(f"unknown parameter '{name}'{extra}; `jaxgear params` lists them all")
        if fields[name].metadata["kind"] in ("static", "harmonics"):
            raise ParameterError(f"{name} is a discrete or array parameter and cannot be a sweep axis")
        return name

    def check_values(self, name: str, values) -> np.ndarray:
        """Host-side validation of the values of an axis (one-line error naming the field and its range)."""
        if isinstance(values, (str, bytes)):
            raise ParameterError(f"values of {name} must be numbers, got the text {values!r}")
        values = np.asarray(values, dtype=float)
        if name in self.operating:
            self.check_operating(name, values)
        else:
            self.params.replace(**{name: values})
        return values

    def check_operating(self, name: str, values) -> None:
        """Host-side validation of values of an operating leaf (default: a model built with each)."""
        for v in np.atleast_1d(values):
            self.replace(**{name: float(v)})

    def check_scalar(self) -> "Model":
        """The model if every numeric parameter is one number (what a run needs), else a one-line error."""
        for f in dataclasses.fields(self.params):
            if f.metadata.get("kind") in ("static", "harmonics"):
                continue
            v = getattr(self.params, f.name)
            if not isinstance(v, jax.core.Tracer) and np.ndim(v) != 0:
                raise ParameterError(f"{f.name} has {np.size(v)} values: a run takes one value of each parameter "
                                     f"(sweep values with bifurcation(param='{f.name}', values=...))")
        return self

    def check_steps(self, points: dict | None = None, option: str | None = None) -> None:
        """Refuse, by the value the user gave (`option`, else the axis' name), a point whose forcing period would
        take more than MAX_STEPS_PER_PERIOD default steps: 1e-300 rpm is refused as itself, not as the step count
        it overflows to (no warning before the one line)."""
        axis = self.speed_axis
        if axis is None:
            return
        speeds = np.atleast_1d(np.asarray(points[axis] if points and axis in points else self.value(axis), dtype=float))
        n = self._steps_per_period(speeds)
        bad = ~((n >= 1) & (n <= MAX_STEPS_PER_PERIOD))
        if not bad.any():
            return
        unit = self.operating_units.get(axis, "")
        value = float(speeds[np.argmax(bad)])
        lowest = self._lowest_speed(speeds[~bad])
        at_least = f"; give speeds of at least {lowest:.3g} {unit}" if lowest is not None else "; give a higher speed"
        said = f"{option} {value:g}" if option else f"{axis} = {value:g}"
        raise ParameterError(f"{said} is not allowed: at {value:g} {unit} one forcing period would take more than "
                             f"{MAX_STEPS_PER_PERIOD:.0e} steps{at_least}")

    def _steps_per_period(self, speeds: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an overflowing count is refused by the speed that made it
            return np.asarray(self.default_steps({self.speed_axis: speeds}), dtype=float)

    def _lowest_speed(self, sound: np.ndarray) -> float | None:
        """The speed below which a period takes more than MAX_STEPS_PER_PERIOD steps (steps per period ~ 1/speed),
        from a speed whose count is sound: one of those given, else the model's default speed."""
        field = next((f for f in dataclasses.fields(self) if f.name == self.speed_axis), None)
        default = field.default if field is not None and isinstance(field.default, (int, float)) else None
        for ref in [float(v) for v in sound] + ([float(default)] if default is not None else []):
            n = float(self._steps_per_period(np.array([ref]))[0])
            if 1 <= n <= MAX_STEPS_PER_PERIOD:
                return ref * n / MAX_STEPS_PER_PERIOD
        return None

    def check_speeds(self, rpm, option: str | None = None) -> np.ndarray:
        """Validated values of the speed axis (one value or a non-empty 1-D list), or a one-line error naming the
        value as given (`option`, e.g. '--rpm', else the axis' name)."""
        axis = self.speed_axis
        if rpm is None:
            raise ParameterError(f"{axis} is required for the {self.name} model (one value or a list, "
                                 f"{self.axis_unit(axis)})")
        if isinstance(rpm, (str, bytes)):
            raise ParameterError(f"{axis} = {rpm!r} is not allowed: must be numbers ({self.axis_unit(axis)})")
        try:
            speeds = np.atleast_1d(np.asarray(rpm, dtype=float))
        except (TypeError, ValueError):
            raise ParameterError(f"{axis} = {rpm!r} is not allowed: must be numbers ({self.axis_unit(axis)})") from None
        if speeds.ndim != 1 or speeds.size == 0:
            raise ParameterError(f"{axis} must be one value or a non-empty 1-D list ({self.axis_unit(axis)})")
        speeds = check_distinct(axis, self.check_values(axis, speeds))
        self.check_steps({axis: speeds}, option)
        return speeds

    def axis_unit(self, name: str) -> str:
        if name in self.operating:
            return self.operating_units.get(name, "")
        return field_info(type(self.params))[name]["unit"]

    @property
    def operating_units(self) -> dict[str, str]:
        return {}

    # --- descriptions ---------------------------------------------------------------------

    def options(self) -> dict:
        """The model's static options (e.g. the engaged gear), for attributes and captions."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.metadata.get("static", False)}

    def label(self) -> str:
        """A short caption of the model at its operating point."""
        return self.name

    def describe(self, args) -> dict:
        """Scalar facts about the operating point for datasets (e.g. frequencies), host floats."""
        return {}
