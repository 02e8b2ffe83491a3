"""One operating point in detail: integrate a model, keep a sampled series, its section and its moments.

Fixed steps (the default) run on `jaxgear.integrate.record`, the engine shared with the
sweeps, so a point of a batched sweep is the same computation as `simulate`. The adaptive
option runs `diffrax.diffeqsolve` (`jaxgear.integrate.sampled_solve`) in step-time, so every
sample time is an exact number.

Defaults come from the model (`default_steps`, `default_transient`, `default_record`); for the
twospeed model those of docs/model.md, specification S5 (docs/integration.md): classical RK4 with h <= 2 us
(1st gear) / 1 us (2nd), at least 128 steps per mesh period; a transient of max(0.1 s, 300 T_hn)
discarded; a record of max(300, 4 z_gn) mesh periods in whole intermediate-shaft periods.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from jaxgear import integrate
from jaxgear.analysis.spectrum import amplitude_spectrum
from jaxgear.integrate.running import Moments
from jaxgear.models import Model, as_model
from jaxgear.params import ParameterError, check_integer
from jaxgear.placement.memory import check_fits, check_work, release_compiled_code

__all__ = ["Simulation", "simulate", "check_counts", "STATUS"]

STATUS = {0: "ok", 1: "diverged", 2: "max_steps"}


class Simulation(eqx.Module):
    """A sampled trajectory of a model at one operating point.

    Series cover the record (after the transient) at `samples_per_period` points per period;
    the Poincare section is taken once per period, t_k = t_record + k T. Observables have a
    last axis k (the model's `observables`); the extrema and moments are over every step of
    the record, for every output (observables, then the model's extra outputs).
    """

    model: Model
    arrays: Any  # the model's assembled arrays at this point (frequencies, scales)
    steps_per_period: int = eqx.field(static=True)
    samples_per_period: int = eqx.field(static=True)
    period: Float[Array, ""]  # T, units of t
    t: Float[Array, " n"]
    y: Float[Array, "n N"]  # states at the samples
    X: Float[Array, "n k"]  # observables at the samples
    Xdot: Float[Array, "n k"]  # their rates
    poincare_y: Float[Array, "P N"]
    final_t: Float[Array, ""]
    final_y: Float[Array, " N"]  # state at the end, for continuation
    status: Int[Array, ""]  # see STATUS
    steps_taken: Int[Array, ""]  # accepted + rejected steps of the solver
    moments: Moments  # of every output over every step of the record

    @property
    def names(self) -> tuple[str, ...]:
        return self.model.observables

    @property
    def poincare_X(self):
        return self.X[:: self.samples_per_period]

    @property
    def poincare_Xdot(self):
        return self.Xdot[:: self.samples_per_period]

    @property
    def ppv(self):
        """Peak-to-peak of each observable over every step of the record, (k,)."""
        k = len(self.names)
        return self.moments.maximum[:k] - self.moments.minimum[:k]

    @property
    def rms(self):
        """RMS of each observable (mean included) over every step of the record, (k,)."""
        return jnp.sqrt(self.moments.mean_square[: len(self.names)])

    @property
    def rms_ac(self):
        """RMS of each observable's fluctuation about its mean over every step of the record, (k,)."""
        k = len(self.names)
        return jnp.sqrt(jnp.maximum(self.moments.mean_square[:k] - self.moments.mean[:k] ** 2, 0.0))

    @property
    def ok(self) -> bool:
        return int(self.status) == 0

    def objective(self, name: str) -> float:
        """The objective `name` of the model (PPV/RMS of an output, ...) over this record."""
        self.model.check_objective(name)
        return float(self.model.objective(name, self.moments, self.arrays))

    def spectrum(self, *, window: bool = False):
        """Amplitude spectra of the observables over the record: (f / f_forcing (m,), amplitudes (m, k))."""
        dt = self.t[1] - self.t[0]
        f_ref = 1.0 / self.period
        amps = [amplitude_spectrum(self.X[:, j], dt, f_ref, window=window) for j in range(self.X.shape[1])]
        return amps[0][0], jnp.stack([a for _, a in amps], axis=1)


def _check_tolerances(rtol, atol) -> None:
    for name, value in (("rtol", rtol), ("atol", atol)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ParameterError(f"{name} = {value!r} is not allowed: an adaptive step needs a finite tolerance > 0")
    if not 1e-14 <= rtol < 1:
        raise ParameterError(f"rtol = {rtol!r} is not allowed: a relative tolerance must be in [1e-14, 1) (below "
                             "1e-14 is float64 round-off, and the steps shrink without end)")


def check_counts(n_steps: int, samples: int, n_transient: int, n_record: int) -> None:
    """One-line errors for step and period counts a run cannot use."""
    if samples < 1:
        raise ParameterError(f"samples_per_period = {samples} is not allowed: must be an integer >= 1")
    if n_steps < 1 or n_steps % samples:
        raise ParameterError(
            f"steps = {n_steps} is not allowed: steps per period must be a positive multiple of "
            f"samples_per_period = {samples}"
        )
    if n_transient < 0:
        raise ParameterError(f"transient = {n_transient} is not allowed: must be >= 0 periods")
    if n_record < 1:
        raise ParameterError(f"periods = {n_record} is not allowed: must be >= 1 period")


@eqx.filter_jit
def _fixed(model, args, y0, t0, n_steps, n_transient, *, n_record, samples, solver):
    f = model.vector_field
    T = model.period(args)
    h = T / n_steps
    y = integrate.advance(f, args, y0, t0, h, n_transient * n_steps, solver)
    t_rec = t0 + n_transient * T
    rec = integrate.record(f, args, y, t_rec, T, n_steps, n_record, observe=model.output_values, samples=samples,
                           keep_series=True, keep_states=True, bound=jnp.asarray(model.output_bound()),
                           solver_name=solver, rate_factor=model.rate_factor(args))
    t = t_rec + (n_steps // samples) * h * jnp.arange(n_record * samples)
    return t, rec


@eqx.filter_jit
def _adaptive(model, args, y0, t0, *, n_transient, n_record, n_steps, samples, solver, rtol, atol, max_steps):
    s = integrate.sampled_solve(model.vector_field, args, y0, t0, model.period(args), n_transient=n_transient,
                                n_record=n_record, steps=n_steps, samples=samples, solver_name=solver, adaptive=True,
                                rtol=rtol, atol=atol, max_steps=max_steps)
    values, rates = jax.vmap(model.output_values, in_axes=(0, 0, None))(s.t, s.y, args)
    bound = jnp.asarray(model.output_bound())
    finite = jnp.all(jnp.isfinite(s.y)) & jnp.all(jnp.abs(values) < bound)
    status = jnp.where(s.successful, jnp.where(finite, 0, 1), jnp.where(finite, 2, 1))
    return s, values, rates, status


def simulate(model=None, *, gear: int | None = None, rpm=None, transient: int | None = None,
             periods: int | None = None, steps: int | None = None, samples_per_period: int = 32,
             solver: str = "rk4", adaptive: bool = False, rtol: float = 1e-8, atol: float = 1e-12,
             max_steps: int = 10_000_000, y0=None, t0: float = 0.0) -> Simulation:
    """Integrate a model at one operating point from its initial state (or `y0`) and sample it.

    Arguments:
        model: a `Model`, or parameters of a registered model (`Params` -> the twospeed model,
            `GearPairParams` -> the gear pair), or None (the twospeed model's defaults).
        gear, rpm: the twospeed model's engaged gear (1 or 2) and input speed (rev/min);
            `rpm` is required unless `model` is a model instance.
        transient: periods discarded before recording (default: the model's).
        periods: periods recorded (default: the model's).
        steps: steps per period N (fixed step h = T/N; default: the model's). With `adaptive`,
            only sets the first step and the sampling grid.
        samples_per_period: time-series samples per period (must divide `steps`).
        solver: 'rk4' (default), 'tsit5', 'dopri5', 'dopri8'.
        adaptive: PID step-size control with `rtol`, `atol` (scaled RMS norm) and `max_steps`.
        y0: initial state, e.g. the final state of a neighbouring operating point.
        t0: initial time; a continuation passes t0 = t_end w_old / w_new to keep the forcing
            phase continuous.

    Returns:
        `Simulation`; its `status` is 0 (ok), 1 (diverged) or 2 (max_steps): a failed run is
        flagged, never silently NaN.
    """
    model = as_model(model, gear=gear, rpm=rpm, need_speed=True)
    integrate.get_solver(solver, adaptive=adaptive)  # a clear error for an unknown name
    samples_per_period = check_integer("samples_per_period", samples_per_period, 1)
    model.check_steps()  # a speed of 1e-300 rpm is refused as itself, before its step count overflows
    n_steps = int(model.default_steps(multiple=samples_per_period)) if steps is None else check_integer("steps", steps, 1)
    n_transient = int(model.default_transient()) if transient is None else check_integer("transient", transient, 0)
    n_record = model.default_record() if periods is None else check_integer("periods", periods, 1)
    check_counts(n_steps, samples_per_period, n_transient, n_record)
    if adaptive:
        _check_tolerances(rtol, atol)
        max_steps = check_integer("max_steps", max_steps, 1)
    if not (isinstance(t0, (int, float)) and math.isfinite(t0)):
        raise ParameterError(f"t0 = {t0!r} is not allowed: must be a finite time")
    check_work(float(n_steps) * (n_transient + n_record), f"{n_transient} + {n_record} periods x {n_steps} steps",
               "fewer --steps, --transient-periods or --periods")
    n_values = 2 * len(model.outputs) + len(model.state_names)
    # series of values, rates and states, then the dataset built from them and the figure's copy
    check_fits(3 * 8.0 * n_record * samples_per_period * n_values,
               f"the series of {n_record} periods x {samples_per_period} samples",
               "record fewer --periods or fewer --samples-per-period")
    release_compiled_code()  # a long session near the kernel's mapping limit recompiles instead of aborting
    # assembled once, outside the jitted run: the arrays (and the initial state) are then its inputs
    args = model.prepare(model.arrays())
    if y0 is None:
        y0 = model.initial_state(args)
    else:
        y0 = jnp.asarray(y0, dtype=jnp.float64)
        shape = jax.eval_shape(model.initial_state, args).shape
        if y0.shape != shape or not bool(jnp.all(jnp.isfinite(y0))):
            raise ParameterError(f"y0 must be a finite state of shape {shape}, got shape {tuple(y0.shape)}")
    traced = model.float64()
    common = dict(model=model, arrays=args, steps_per_period=n_steps, samples_per_period=samples_per_period,
                  period=model.period(args))
    k = len(model.observables)
    if not adaptive:
        t, rec = _fixed(traced, args, y0, jnp.asarray(float(t0)), jnp.asarray(n_steps), jnp.asarray(n_transient),
                        n_record=n_record, samples=samples_per_period, solver=solver)
        return Simulation(
            **common, t=t, y=rec.series_state, X=rec.series[:, :k], Xdot=rec.series_rate[:, :k],
            poincare_y=rec.poincare_state, final_t=rec.final_time, final_y=rec.final_state,
            status=jnp.where(rec.finite, 0, 1), steps_taken=jnp.asarray((n_transient + n_record) * n_steps),
            moments=rec.moments,
        )
    s, values, rates, status = _adaptive(traced, args, y0, float(t0), n_transient=n_transient, n_record=n_record,
                                         n_steps=n_steps, samples=samples_per_period, solver=solver,
                                         rtol=float(rtol), atol=float(atol), max_steps=int(max_steps))
    v = values[:-1]
    # adaptive steps are not uniform in time: the moments come from the uniform samples
    moments = Moments(jnp.max(v, axis=0), jnp.min(v, axis=0), jnp.mean(v, axis=0), jnp.mean(v**2, axis=0),
                      status == 0)
    return Simulation(
        **common, t=s.t[:-1], y=s.y[:-1], X=values[:-1, :k], Xdot=rates[:-1, :k],
        poincare_y=s.y[:-1:samples_per_period], final_t=s.t[-1], final_y=s.y[-1], status=status,
        steps_taken=s.steps_taken, moments=moments,
    )
