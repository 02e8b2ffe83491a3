"""Gear-shift transients through the synchronizer (docs/model.md, specification S1.3): 1 -> 2 and 2 -> 1.

The run is one fixed-step RK4 loop over the three modes of `jaxgear.models.synchronized`
(`integrate.switched`: one vector field per step chosen by the mode, then a jump map at the
step's end), in absolute coordinates with angle-based mesh phase. The jumps, as `jnp.where`
selects (no Python control flow, so the whole shift is one differentiable program):

* release (t >= `release`): the stage change of the model (the new pair at mid-backlash);
* lock (t >= `engage` and |slip| <= `lock_speed`, the slip taken against the momentum-weighted
  speed of the pinion side, `side_speed`, since the unloaded pinion rattles in its backlash):
  the model's momentum-conserving lock. The lock time is interpolated inside the step (linear
  in |slip|), so the synchronisation time is a smooth function of the parameters.

Alongside: the impulse of T_m - rho_v T_load since the last stage change (Simpson's rule, RK4's
own quadrature: the momentum balance is checked against it), the peak mesh forces after the
release and after the lock, and the least output torque after the ramp-down, over every step.
`shift` reports the numbers an engineer asks about (synchronisation time against the rigid
closed form, torque dip and hole, peak forces, the balance); `shift_sensitivity` their
derivatives by forward mode and by secants.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxgear import integrate
from jaxgear.models import synchronized as sync
from jaxgear.models.synchronized import Schedule, ShiftModel
from jaxgear.models.twospeed import N_DOF, SLEEVE, VEHICLE
from jaxgear.params import ParameterError, Params
from jaxgear.placement.memory import check_fits
from jaxgear.physics.synchronizer import cone_torque

__all__ = ["shift", "ShiftResult", "shift_sensitivity", "STEP", "SAMPLE_EVERY"]

STEP = 1.0e-6  # s: the 2nd-gear RK4 default (docs/integration.md), kept for both gears through a shift
SAMPLE_EVERY = 20  # steps between stored samples (20 us)


class _Carry(eqx.Module):
    y: Float[Array, " 40"]
    mode: Int[Array, ""]
    t_lock: Float[Array, ""]
    impulse: Float[Array, ""]  # integral of T_m - rho_v T_load since the last stage change (N m s)
    peak_force: Float[Array, " 2"]  # max |F_m| after the release (N)
    peak_lock: Float[Array, " 2"]  # max |F_m| after the lock (N): the re-engagement
    min_output: Float[Array, ""]  # min output (half-shaft) torque after ramp_down (N m)


def _fields(m: ShiftModel):
    z = m.teeth

    def fields(c: _Carry):
        return [(sync.engaged_field, (m, m.old, z[0], c.t_lock)), (sync.slipping_field, (m, m.new, z[1], c.t_lock)),
                (sync.engaged_field, (m, m.new, z[1], c.t_lock))]

    return fields


def _jump(m: ShiftModel):
    def jump(c: _Carry, t, h, y1):
        rho_v = jnp.where(c.mode == 0, m.old.rho[VEHICLE], m.new.rho[VEHICLE])
        T = lambda s: sync.motor_torque(s, c.t_lock, m) - rho_v * m.load_torque  # noqa: E731
        impulse = c.impulse + h * (T(t) + 4 * T(t + h / 2) + T(t + h)) / 6  # Simpson: RK4's own quadrature
        release = (c.mode == 0) & (t + h >= m.times[1] - 1e-12)
        # Lock on the sleeve against the pinion side's momentum-weighted speed: the unloaded pinion
        # rattles in its backlash (several rad/s about that speed), which would make the lock time
        # hop between rattle cycles, a rough function of the parameters.
        slip0 = c.y[N_DOF + SLEEVE] - sync.side_speed(c.y, m)
        slip1 = y1[N_DOF + SLEEVE] - sync.side_speed(y1, m)
        locking = (c.mode == 1) & (t + h >= m.times[2]) & (jnp.abs(slip1) <= m.lock_speed)
        frac = jnp.clip((jnp.abs(slip0) - m.lock_speed) / jnp.maximum(jnp.abs(slip0) - jnp.abs(slip1), 1e-300),
                        0.0, 1.0)
        t_lock = jnp.where(locking, t + frac * h, c.t_lock)
        y2 = jnp.where(release, sync.stage_change(y1, m), jnp.where(locking, sync.lock(y1, m), y1))
        mode = jnp.where(release, 1, jnp.where(locking, 2, c.mode))
        impulse = jnp.where(release, 0.0, impulse)
        force = sync.new_mesh_force(y2, m)
        peak = jnp.where(mode > 0, jnp.maximum(c.peak_force, jnp.abs(force)), c.peak_force)
        peak_lock = jnp.where(mode == 2, jnp.maximum(c.peak_lock, jnp.abs(force)), c.peak_lock)
        out = sync.output_torque(y2, m)
        low = jnp.where(t + h >= m.times[0], jnp.minimum(c.min_output, out), c.min_output)
        return _Carry(y2, mode, t_lock, impulse, peak, peak_lock, low)

    return jump


def _sample(m: ShiftModel):
    def sample(c: _Carry, t):
        y, mode = c.y, c.mode
        qd = y[N_DOF:]
        x, f = sync.mesh_observables(y, mode, m)
        slip = qd[SLEEVE] - qd[4]
        T_S = jnp.where(mode == 1, cone_torque(slip, sync.cone_capacity(t, m), m.slip_width), 0.0)
        return dict(t=t, mode=mode, motor_speed=qd[0], sleeve_speed=qd[SLEEVE], pinion_speed=qd[4],
                    wheel_speed=qd[VEHICLE], cone_torque=T_S, motor_torque=sync.motor_torque(t, c.t_lock, m),
                    output_torque=sync.output_torque(y, m), x_m=x, mesh_force=f,
                    momentum=sync.chain_momentum(y, mode, m), impulse=c.impulse, t_lock=c.t_lock,
                    side_speed=sync.side_speed(y, m), peak_after_release=c.peak_force, peak_after_lock=c.peak_lock,
                    min_output=c.min_output, y=y)

    return sample


def _run(m: ShiftModel, y0, n_samples: int, every: int, h):
    """The shift as one switched run; `m` prepared (`sync.prepare_shift`)."""
    init = _Carry(y0, jnp.array(0), jnp.array(jnp.inf), jnp.array(0.0), jnp.zeros(2), jnp.zeros(2),
                  jnp.array(jnp.inf))
    return integrate.switched(_fields(m), init, h, n_samples, every, mode=lambda c: c.mode, state=lambda c: c.y,
                              jump=_jump(m), sample=_sample(m))


@eqx.filter_jit
def _shift_jit(m, y0, n_samples, every):
    return _run(m, y0, n_samples, every, STEP)


class ShiftResult(eqx.Module):
    """The transient and the numbers an engineer asks about a shift."""

    gear_from: int
    gear_to: int
    rpm: float
    schedule: Schedule
    series: dict  # name -> np.ndarray over `t` (sampled every 20 us)
    synchronised: bool
    sync_time: float  # s, from `engage` to the lock (interpolated)
    rigid_sync_time: float  # s, closed form for rigid bodies
    slip_at_engage: float  # rad/s, sleeve against the pinion side's momentum-weighted speed
    lock_time: float  # s
    output_torque_before: float  # N m, mean over the 5 ms before the ramp-down
    output_torque_after: float  # N m, mean over the last 5 ms
    output_torque_min: float  # N m, after the ramp-down
    torque_dip: float  # N m, before - min
    torque_hole: float  # s, time the output torque spends below half the lesser of its levels before and after
    peak_mesh_force: tuple  # N, (new stage, final drive), every step after the release
    peak_lock_force: tuple  # N, every step after the lock (the re-engagement under the torque ramp)
    steady_mesh_force: tuple  # N, mean over the last 5 ms
    momentum_error: float  # max |delta p_psi - impulse| / max |p_psi| within each gear

    def summary(self) -> str:
        s = self
        lines = [f"shift {s.gear_from} -> {s.gear_to} from {s.rpm:g} rpm (input), axial load schedule {s.schedule}",
                 f"  slip at engagement {s.slip_at_engage:.2f} rad/s; "
                 + (f"synchronised in {1e3 * s.sync_time:.2f} ms (rigid closed form {1e3 * s.rigid_sync_time:.2f} ms), "
                    f"locked at {s.lock_time:.4f} s" if s.synchronised else "NOT synchronised before the end"),
                 f"  output torque {s.output_torque_before:.1f} N m before, {s.output_torque_after:.1f} after, "
                 f"min {s.output_torque_min:.1f}: dip {s.torque_dip:.1f} N m, below half for {1e3 * s.torque_hole:.1f} ms",
                 f"  peak mesh force after release {s.peak_mesh_force[0]:.0f} N (stage {s.gear_to}), "
                 f"{s.peak_mesh_force[1]:.0f} N (final drive); after the lock {s.peak_lock_force[0]:.0f} / "
                 f"{s.peak_lock_force[1]:.0f} N; steady {s.steady_mesh_force[0]:.0f} / {s.steady_mesh_force[1]:.0f} N",
                 f"  angular momentum balance error {s.momentum_error:.1e} (relative)"]
        return "\n".join(lines)


def shift(params: Params | None = None, *, gear_from: int = 1, gear_to: int = 2, rpm: float = 3000.0,
          schedule: Schedule | None = None) -> ShiftResult:
    """Simulate a shift from `gear_from` to `gear_to` starting at input speed `rpm` (rev/min).

    `schedule` (times in s) defaults to `Schedule()` with `end` long enough for the rigid
    closed-form synchronisation time x 1.5 plus the ramp-up and 0.1 s of settling.
    """
    p = Params() if params is None else params
    if not isinstance(p, Params):
        raise ParameterError(f"a shift is of the twospeed transmission: it takes Params, got {type(p).__name__}")
    if schedule is not None and not isinstance(schedule, Schedule):
        raise ParameterError(f"schedule must be a Schedule (jaxgear.models.synchronized.Schedule), got "
                             f"{type(schedule).__name__}")
    a, b = sync.check_shift(p, gear_from, gear_to, rpm)
    given = schedule is not None
    schedule = Schedule() if schedule is None else schedule
    m = sync.prepare_shift(sync.assemble_shift(p, a, b, float(rpm), schedule))
    y0 = sync.initial_state(m)
    if not given:  # size the run from the closed form
        G = m.new.G[0]
        ratio = float(-G[8] / G[4] * m.old.rho[8])
        slip0 = float(m.speed) * (1.0 - ratio)
        t_est = float(sync.rigid_sync_time(m, slip0))
        end = schedule.engage + 1.5 * t_est + schedule.ramp_up + 0.1
        schedule = dataclasses.replace(schedule, end=round(end, 3))
        m = sync.prepare_shift(sync.assemble_shift(p, a, b, float(rpm), schedule))
    n_steps = int(round(schedule.end / STEP))
    n_samples = n_steps // SAMPLE_EVERY
    if n_samples < 1:
        raise ParameterError(f"schedule end = {schedule.end:g} s is too short: a shift runs at least "
                             f"{SAMPLE_EVERY * STEP * 1e6:g} us")
    # every sample keeps the state (40) and about 30 scalars of the transient; the dataset copies them
    check_fits(3 * 8.0 * n_samples * 70, f"a shift of {schedule.end:g} s sampled every {SAMPLE_EVERY * STEP * 1e6:g} us",
               "give a shorter end in --schedule")
    _, obs = _shift_jit(m, y0, n_samples, SAMPLE_EVERY)
    series = {k: np.asarray(v) for k, v in obs.items()}
    return _report(m, a, b, float(rpm), schedule, series)


def _report(m, a, b, rpm, schedule, s) -> ShiftResult:
    t = s["t"]
    mode = s["mode"]
    # the slip when the cone is loaded, from the sample at engage
    i_e = int(np.searchsorted(t, schedule.engage))
    slip = s["sleeve_speed"] - s["side_speed"]
    slip_e = float(slip[min(i_e, len(t) - 1)])
    locked = bool(np.any(mode == 2))
    t_lock = float(s["t_lock"][-1]) if locked else math.nan  # interpolated inside the locking step
    window = 0.005
    before = (t >= schedule.ramp_down - window) & (t < schedule.ramp_down)
    last = t >= t[-1] - window
    T_out = s["output_torque"]
    T_before = float(T_out[before].mean()) if before.any() else float(T_out[0])
    after_down = t >= schedule.ramp_down
    T_min = float(s["min_output"][-1])  # over every step after the ramp-down
    T_after = float(T_out[last].mean())
    # drive torque below half the lesser of its levels before and after; a negative (braking) output counts
    level = 0.5 * min(T_before, T_after)
    hole = float(np.sum(after_down & (T_out < level)) * (t[1] - t[0]))
    peak = tuple(float(v) for v in s["peak_after_release"][-1])
    peak_lock = tuple(float(v) for v in s["peak_after_lock"][-1])
    steady = tuple(float(v) for v in s["mesh_force"][last].mean(axis=0))
    # momentum balance within each gear (the stage change replaces the chain)
    err = 0.0
    p_mom, imp = s["momentum"], s["impulse"]
    for seg in (mode == 0, mode > 0):
        if seg.sum() > 1:
            i0 = int(np.argmax(seg))
            dp = p_mom[seg] - p_mom[i0]
            di = imp[seg] - imp[i0]
            err = max(err, float(np.max(np.abs(dp - di)) / np.max(np.abs(p_mom[seg]))))
    t_sync_rigid = float(sync.rigid_sync_time(m, slip_e))
    return ShiftResult(gear_from=a, gear_to=b, rpm=rpm, schedule=schedule, series=s, synchronised=locked,
                       sync_time=(t_lock - schedule.engage) if locked else math.nan, rigid_sync_time=t_sync_rigid,
                       slip_at_engage=slip_e, lock_time=t_lock, output_torque_before=T_before,
                       output_torque_after=T_after, output_torque_min=T_min,
                       torque_dip=T_before - T_min, torque_hole=hole, peak_mesh_force=peak, peak_lock_force=peak_lock,
                       steady_mesh_force=steady, momentum_error=err)


@eqx.filter_jit
def _shift_measures(p, theta, gear_from, gear_to, rpm, schedule, n_samples):
    """(sync time, torque dip) of one shift as a function of parameter values `theta` (for jax.jvp)."""
    q = eqx.tree_at(lambda r: [getattr(r, n) for n in theta], p, list(theta.values()))
    m = sync.prepare_shift(sync.assemble_shift(q, gear_from, gear_to, rpm, schedule))
    c, obs = _run(m, sync.initial_state(m), n_samples, SAMPLE_EVERY, STEP)
    t = obs["t"]
    window = (t >= schedule.ramp_down - 0.005) & (t < schedule.ramp_down)
    before = jnp.sum(jnp.where(window, obs["output_torque"], 0.0)) / jnp.maximum(jnp.sum(window), 1)
    return c.t_lock - m.times[2], before - c.min_output


def shift_sensitivity(params: Params | None = None, *, gear_from: int = 1, gear_to: int = 2, rpm: float = 3000.0,
                      schedule: Schedule | None = None,
                      names: tuple[str, ...] = ("axial_load", "cone_angle", "cone_friction"),
                      secant: float = 0.05) -> dict:
    """Sensitivities of the synchronisation time and the torque dip to `names`, two ways.

    * local: d ln t / d ln p by forward mode (`jax.jvp` through the whole shift, the lock time
      interpolated inside its step), exact for the computed shift (it equals central
      differences at steps of 1e-4 to 1e-6);
    * secant: the slope of ln t between p exp(-secant) and p exp(+secant) (two more shifts).

    They differ when the slip carries vibration at the lock instant (the sleeve oscillates on
    the input shaft's spring at ~185 Hz, so the local slip rate there is not the mean one): the
    local derivative is then that of a wiggle on the trend, the secant that of the trend, which
    the rigid closed form predicts: -1 for the axial load and the friction coefficient,
    alpha cot(alpha) = 0.995 for the cone angle at 7 deg.
    Returns {"sync_time", "torque_dip", name: {value, local_sync_time, secant_sync_time,
    local_torque_dip, secant_torque_dip, closed_form_sync_time}}.
    """
    p = Params() if params is None else params
    a, b = sync.check_shift(p, gear_from, gear_to, rpm)
    if schedule is None:
        schedule = shift(p, gear_from=a, gear_to=b, rpm=rpm).schedule
    n_samples = int(round(schedule.end / STEP)) // SAMPLE_EVERY
    theta = {n: jnp.asarray(float(getattr(p, n))) for n in names}
    arrays = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.float64), p)
    measures = lambda th: _shift_measures(arrays, th, a, b, float(rpm), schedule, n_samples)  # noqa: E731
    closed = dict(axial_load=-1.0, cone_friction=-1.0)
    out = {}
    for n in names:
        tangent = {k: jnp.asarray(1.0 if k == n else 0.0) for k in names}
        (t_sync, dip), (dt, ddip) = jax.jvp(measures, (theta,), (tangent,))
        v = float(theta[n])
        sides = [measures({**theta, n: jnp.asarray(v * math.exp(sgn * secant))}) for sgn in (1, -1)]
        sec_t = (math.log(float(sides[0][0])) - math.log(float(sides[1][0]))) / (2 * secant)
        sec_d = (math.log(float(sides[0][1])) - math.log(float(sides[1][1]))) / (2 * secant)
        form = closed.get(n, v / math.tan(v) if n == "cone_angle" else math.nan)
        out[n] = dict(value=v, local_sync_time=float(dt) * v / float(t_sync), secant_sync_time=sec_t,
                      local_torque_dip=float(ddip) * v / float(dip), secant_torque_dip=sec_d,
                      closed_form_sync_time=form)
        out["sync_time"], out["torque_dip"] = float(t_sync), float(dip)
    return out
