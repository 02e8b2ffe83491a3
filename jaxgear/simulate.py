"""Single-speed simulation: integrate the engaged-gear model with diffrax and sample it.

Fixed steps (the default) run on `jaxgear.integrate`, the engine shared with the
sweeps, so a point of a batched sweep is the same computation as `simulate`.
The adaptive option runs `diffrax.diffeqsolve` in step-time tau = (t - t0)/h,
h = T_hn/N, so that every sample time is an exact number.

Defaults (MODEL.md Sec. 5, docs/integration.md): classical RK4 with
N = steps_per_period(...) steps per mesh period; a transient of
max(0.1 s, 300 T_hn) discarded; a record of max(300, 4 z_gn) mesh periods
rounded up to whole intermediate-shaft periods z_gn T_hn.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from jaxgear import integrate, solvers
from jaxgear.models import twospeed
from jaxgear.params import ParameterError, Params
from jaxgear.spectrum import amplitude_spectrum

__all__ = ["Simulation", "simulate", "steps_per_period", "transient_periods", "record_periods", "STATUS"]

# Largest RK4 step kept by default (s), per gear: the accuracy/cost study of
# docs/integration.md; RK4 is unstable above 5.7 us (1st) / 3.6 us (2nd).
MAX_STEP = {1: 2.0e-6, 2: 1.0e-6}
MIN_STEPS_PER_PERIOD = 128
STATUS = {0: "ok", 1: "diverged", 2: "max_steps"}
# |X| beyond this is a numerical blow-up, not a vibration (the gap is |X| <= 1).
DIVERGENCE_BOUND = 1e4


def mesh_period(params: Params, gear: int, rpm: float) -> float:
    """T_hn = 60 / (z_pn N_p) (s)."""
    z = getattr(params, f"pinion_teeth_{twospeed.check_gear(gear)}")
    return 60.0 / (z * float(rpm))


def steps_per_period(params: Params, gear: int, rpm: float, samples_per_period: int = 32) -> int:
    """Default N = max(128, ceil(T_hn / h_max)), rounded up to a multiple of `samples_per_period`."""
    T = mesh_period(params, gear, rpm)
    n = max(MIN_STEPS_PER_PERIOD, math.ceil(T / MAX_STEP[gear] - 1e-9))
    return samples_per_period * math.ceil(n / samples_per_period)


def transient_periods(params: Params, gear: int, rpm: float) -> int:
    """Default discarded transient: max(0.1 s, 300 T_hn), in whole mesh periods."""
    T = mesh_period(params, gear, rpm)
    return max(300, math.ceil(0.1 / T - 1e-9))


def record_periods(params: Params, gear: int) -> int:
    """Default record: max(300, 4 z_gn) mesh periods, rounded up to whole shaft periods z_gn."""
    z_g = getattr(params, f"gear_teeth_{twospeed.check_gear(gear)}")
    return z_g * math.ceil(max(300, 4 * z_g) / z_g)


class Simulation(eqx.Module):
    """A sampled trajectory of the engaged transmission at one input speed.

    Time series cover the record (after the transient) at `samples_per_period`
    points per mesh period; Poincare samples are taken once per active-stage mesh
    period, t_k = t_record + k T_hn. Mesh quantities have a last axis of 2:
    (active stage n, final drive 0). X = x_m / s, Xdot = xdot_m / (s omega_c).
    """

    gear: int = eqx.field(static=True)
    steps_per_period: int = eqx.field(static=True)
    samples_per_period: int = eqx.field(static=True)
    rpm: jax.Array
    mesh_frequency: jax.Array  # (2,) rad/s
    omega_c: jax.Array  # rad/s
    backlash: jax.Array  # m
    t: jax.Array  # (n,) s
    y: jax.Array  # (n, 40) state [q, qdot]
    x_m: jax.Array  # (n, 2) m
    xdot_m: jax.Array  # (n, 2) m/s
    poincare_y: jax.Array  # (P, 40)
    final_t: jax.Array
    final_y: jax.Array  # (40,) state at the end, for continuation
    status: jax.Array  # int, see STATUS
    steps_taken: jax.Array  # accepted + rejected steps of the solver
    x_max: jax.Array  # (2,) extrema and moments of x_m over every step of the record (m, m^2)
    x_min: jax.Array
    x_mean: jax.Array
    x_mean_square: jax.Array
    acc_mean: jax.Array  # (12,) mean and mean square of the body accelerations (x, y, z of p_n, g_n, p0, g0;
    acc_mean_square: jax.Array  # m/s^2, (m/s^2)^2) over every step of the record (the Fig. 6 quantity)

    @property
    def X(self):
        return self.x_m / self.backlash

    @property
    def Xdot(self):
        return self.xdot_m / (self.backlash * self.omega_c)

    @property
    def ppv(self):
        """Peak-to-peak X over every step of the record, (2,) = (stage n, final drive)."""
        return (self.x_max - self.x_min) / self.backlash

    @property
    def rms(self):
        """RMS of X (mean included) over every step of the record, (2,)."""
        return jnp.sqrt(self.x_mean_square) / self.backlash

    @property
    def rms_ac(self):
        """RMS of X - mean(X) over every step of the record, (2,)."""
        return jnp.sqrt(jnp.maximum(self.x_mean_square - self.x_mean**2, 0.0)) / self.backlash

    @property
    def rms_acceleration(self):
        """RMS translational accelerations (4, 3) m/s^2: rows p_n, g_n, p0, g0; columns x, y, z."""
        return jnp.sqrt(self.acc_mean_square).reshape(4, 3)

    @property
    def poincare_X(self):
        return self.X[:: self.samples_per_period]

    @property
    def poincare_Xdot(self):
        return self.Xdot[:: self.samples_per_period]

    @property
    def mesh_period(self):
        return 2 * jnp.pi / self.mesh_frequency[0]

    @property
    def ok(self) -> bool:
        return int(self.status) == 0

    def spectrum(self, *, window: bool = False):
        """Amplitude spectra of X over the record: (f / f_hn of shape (m,), amplitudes (m, 2))."""
        dt = self.t[1] - self.t[0]
        f_h = self.mesh_frequency[0] / (2 * jnp.pi)
        order, amp_n = amplitude_spectrum(self.X[:, 0], dt, f_h, window=window)
        _, amp_0 = amplitude_spectrum(self.X[:, 1], dt, f_h, window=window)
        return order, jnp.stack([amp_n, amp_0], axis=1)


def _solve(model, y0, t0, *, n_transient, n_record, n_steps, samples, solver, adaptive, rtol, atol, max_steps):
    h = model.mesh_period / n_steps

    def f(tau, y, args):
        m, h_ = args
        return h_ * twospeed.vector_field(t0 + tau * h_, y, m)

    stride = n_steps // samples
    start = n_transient * n_steps
    n_save = n_record * samples + 1
    ts = start + stride * jnp.arange(n_save, dtype=jnp.float64)
    t1 = float((n_transient + n_record) * n_steps)
    if adaptive:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        steps = max_steps
    else:
        controller = diffrax.ConstantStepSize()
        steps = (n_transient + n_record) * n_steps + 1
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(f),
        solvers.get_solver(solver, adaptive),
        t0=0.0,
        t1=t1,
        dt0=1.0,
        y0=y0,
        args=(model, h),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=steps,
        throw=False,
    )
    ys = sol.ys
    t = t0 + ts * h
    q, qdot = ys[:, : twospeed.N_DOF], ys[:, twospeed.N_DOF :]
    ms = jax.vmap(twospeed.mesh_state, in_axes=(0, 0, 0, None))(t, q, qdot, model)
    finite = jnp.all(jnp.isfinite(ys)) & jnp.all(jnp.abs(ms.x) < DIVERGENCE_BOUND * model.backlash)
    status = jnp.where(
        sol.result == diffrax.RESULTS.successful, jnp.where(finite, 0, 1), jnp.where(finite, 2, 1)
    )
    taken = sol.stats["num_steps"] + sol.stats.get("num_rejected_steps", 0)
    acc = jax.vmap(twospeed.body_accelerations, in_axes=(0, 0, None))(t[:-1], ys[:-1], model)
    return t, ys, ms.x, ms.xdot, status, taken, acc


_solve_jit = eqx.filter_jit(_solve)


def observe_vibration(t, y, m: twospeed.TwoSpeed):
    """Observable [x_mn, x_m0 (m), body accelerations (12, m/s^2)] and its rate (mesh rates; zeros for the rest)."""
    ms = twospeed.mesh_state(t, y[: twospeed.N_DOF], y[twospeed.N_DOF :], m)
    acc = twospeed._acceleration(y, ms, m)[twospeed.TRANSLATIONS]
    return jnp.concatenate([ms.x, acc]), jnp.concatenate([ms.xdot, jnp.zeros_like(acc)])


def vibration_bound(m: twospeed.TwoSpeed):
    """Divergence bound per observable: |X| < 1e4 on the meshes (as `simulate`); accelerations unbounded."""
    return jnp.concatenate([jnp.full(2, DIVERGENCE_BOUND) * m.backlash, jnp.full(12, jnp.inf)])


@eqx.filter_jit
def _fixed(model, y0, t0, n_steps, n_transient, *, n_record, samples, solver):
    T = model.mesh_period
    h = T / n_steps
    y = integrate.advance(twospeed.vector_field, model, y0, t0, h, n_transient * n_steps, solver)
    t_rec = t0 + n_transient * T
    rec = integrate.record(twospeed.vector_field, observe_vibration, model, y, t_rec, T, n_steps, n_record, samples,
                           keep_series=True, keep_states=True, bound=vibration_bound(model), solver_name=solver)
    t = t_rec + (n_steps // samples) * h * jnp.arange(n_record * samples)
    return t, rec


def simulate(
    params: Params | None = None,
    *,
    gear: int = 2,
    rpm: float,
    transient: int | None = None,
    periods: int | None = None,
    steps: int | None = None,
    samples_per_period: int = 32,
    solver: str = "rk4",
    adaptive: bool = False,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    max_steps: int = 10_000_000,
    y0=None,
    t0: float = 0.0,
) -> Simulation:
    """Integrate gear `gear` at input speed `rpm` from the static equilibrium (or `y0`) and sample it.

    Arguments:
        params: model parameters (defaults: the paper's, MODEL.md).
        gear: engaged gear, 1 or 2 (static).
        rpm: input (pinion) speed, rev/min.
        transient: mesh periods discarded before recording (default `transient_periods`).
        periods: mesh periods recorded (default `record_periods`).
        steps: steps per mesh period N (fixed step h = T_hn/N; default `steps_per_period`).
            With `adaptive`, only sets the first step and the sampling grid.
        samples_per_period: time-series samples per mesh period (must divide `steps`).
        solver: 'rk4' (default), 'tsit5', 'dopri5', 'dopri8'.
        adaptive: PID step-size control with `rtol`, `atol` (scaled RMS norm) and `max_steps`.
        y0: initial state (40,), e.g. the final state of a neighbouring speed.
        t0: initial time (s); the mesh phase is w_h t, so a continuation passes
            t0 = t_end w_old / w_new to keep the phase continuous.

    Returns:
        `Simulation`; its `status` is 0 (ok), 1 (diverged) or 2 (max_steps): a failed run
        is flagged, never silently NaN.
    """
    params = Params() if params is None else params
    gear = twospeed.check_gear(gear)
    twospeed.check_speed(rpm)
    rpm = float(rpm)
    n_steps = steps_per_period(params, gear, rpm, samples_per_period) if steps is None else int(steps)
    n_transient = transient_periods(params, gear, rpm) if transient is None else int(transient)
    n_record = record_periods(params, gear) if periods is None else int(periods)
    _check_counts(n_steps, samples_per_period, n_transient, n_record)
    model = twospeed.assemble(params, gear, rpm)
    if y0 is None:
        y0 = twospeed.static_equilibrium(model)
    else:
        y0 = jnp.asarray(y0, dtype=jnp.float64)
        if y0.shape != (2 * twospeed.N_DOF,) or not bool(jnp.all(jnp.isfinite(y0))):
            raise ParameterError(f"y0 must be a finite state of shape (40,), got shape {tuple(y0.shape)}")
    common = dict(gear=gear, steps_per_period=n_steps, samples_per_period=samples_per_period, rpm=jnp.asarray(rpm),
                  mesh_frequency=model.mesh_frequency, omega_c=model.omega_c, backlash=model.backlash)
    if not adaptive:
        solvers.get_solver(solver, adaptive=False)  # a clear error for an unknown name
        t, rec = _fixed(model, y0, jnp.asarray(float(t0)), jnp.asarray(n_steps), jnp.asarray(n_transient),
                        n_record=n_record, samples=samples_per_period, solver=solver)
        return Simulation(
            **common,
            t=t,
            y=rec.series_state,
            x_m=rec.series[:, :2],
            xdot_m=rec.series_rate[:, :2],
            poincare_y=rec.poincare_state,
            final_t=rec.final_time,
            final_y=rec.final_state,
            status=jnp.where(rec.finite, 0, 1),
            steps_taken=jnp.asarray((n_transient + n_record) * n_steps),
            x_max=rec.maximum[:2],
            x_min=rec.minimum[:2],
            x_mean=rec.mean[:2],
            x_mean_square=rec.mean_square[:2],
            acc_mean=rec.mean[2:],
            acc_mean_square=rec.mean_square[2:],
        )
    t, ys, x, xdot, status, taken, acc = _solve_jit(
        model, y0, float(t0),
        n_transient=n_transient, n_record=n_record, n_steps=n_steps, samples=samples_per_period,
        solver=solver, adaptive=True, rtol=float(rtol), atol=float(atol), max_steps=int(max_steps),
    )  # fmt: skip
    return Simulation(
        **common,
        t=t[:-1],
        y=ys[:-1],
        x_m=x[:-1],
        xdot_m=xdot[:-1],
        poincare_y=ys[:-1:samples_per_period],
        final_t=t[-1],
        final_y=ys[-1],
        status=status,
        steps_taken=taken,
        # adaptive steps are not uniform in time: the moments come from the uniform samples
        x_max=jnp.max(x[:-1], axis=0),
        x_min=jnp.min(x[:-1], axis=0),
        x_mean=jnp.mean(x[:-1], axis=0),
        x_mean_square=jnp.mean(x[:-1] ** 2, axis=0),
        acc_mean=jnp.mean(acc, axis=0),
        acc_mean_square=jnp.mean(acc**2, axis=0),
    )


def _check_counts(n_steps, samples, n_transient, n_record):
    if samples < 1:
        raise ParameterError(f"samples_per_period = {samples} is not allowed: must be an integer >= 1")
    if n_steps < 1 or n_steps % samples:
        raise ParameterError(
            f"steps = {n_steps} is not allowed: steps per mesh period must be a positive multiple of "
            f"samples_per_period = {samples}"
        )
    if n_transient < 0:
        raise ParameterError(f"transient = {n_transient} is not allowed: must be >= 0 mesh periods")
    if n_record < 1:
        raise ParameterError(f"periods = {n_record} is not allowed: must be >= 1 mesh period")
