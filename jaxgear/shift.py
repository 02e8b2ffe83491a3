"""Gear-shift transients through the synchronizer (MODEL.md Sec. 1.3): 1 -> 2 and 2 -> 1.

The run is one fixed-step RK4 loop (`lax.scan`) over three modes of the same 20-DOF model,
in absolute coordinates with angle-based mesh phase (Phi_n = z_pn theta_p, Phi_0 = -z_p0
theta_p0: the speeds change, so time-based phase would be wrong):

    mode 0  E_from: old gear engaged (sleeve locked to its pinion);
    mode 1  S_to:   sleeve free, the new gear's pinion in slots 4-11, cone torque
                    T_S = T_max(F_axial(t)) tanh(slip / w_eps) between sleeve (-T_S) and pinion (+T_S);
    mode 2  E_to:   new gear engaged.

Transitions happen at step ends, as maps of the state selected with `jnp.where` (no Python
control flow, so the whole shift is one differentiable program):

* release (t >= `release`): stage change. The new pair starts unloaded at mid-backlash:
  theta_g := theta_p0, u_g = u_p = 0, theta_p := -r_g theta_g / r_p (x_mn = 0), rates likewise;
  the sleeve keeps the old pinion's angle and speed. The old stage's elastic energy is dropped
  (the release is under a torque cut).
* lock (t >= `engage` and |slip| <= `lock_speed`, the slip taken against the momentum-weighted
  speed of the pinion side, `side_speed`, since the unloaded pinion rattles in its backlash):
  theta_m += theta_p - theta_s, theta_s := theta_p
  (the free motor + sleeve pair moves rigidly, so the input twist stays continuous) and both
  rates := (I_s thetadot_s + I_p thetadot_p)/(I_s + I_p), which conserves angular momentum. The
  lock time is interpolated inside the step (linear in |slip|), so the synchronisation time is a
  smooth function of the parameters.

The motor torque follows the schedule: T_m until `ramp_down`, linearly to 0 at `release`, 0
until the lock, back to T_m over `ramp_up`. The road load T_load is constant: by default the
balanced load of the target gear, T_m / rho_v(to), so the end state is steady (before a 1 -> 2
shift the vehicle then accelerates in first gear, as it would before an upshift).
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxgear import excitation, mesh, solvers, synchronizer
from jaxgear.models import twospeed
from jaxgear.models.twospeed import GEAR, GEAR0, HUB, MOTOR, N_DOF, PINION, PINION0, SLEEVE, VEHICLE
from jaxgear.params import ParameterError, Params

__all__ = ["ShiftModel", "assemble_shift", "shift", "ShiftResult", "rigid_sync_time", "MODES"]

MODES = ("engaged_from", "slipping", "engaged_to")
STEP = 1.0e-6  # s: the 2nd-gear RK4 default (docs/integration.md), kept for both gears through a shift
SAMPLE_EVERY = 20  # steps between stored samples (20 us)


class ShiftModel(eqx.Module):
    """Everything a shift needs, as arrays: both gears' engaged models and the slipping mode's matrices."""

    old: twospeed.TwoSpeed  # gear `from`, engaged
    new: twospeed.TwoSpeed  # gear `to`, engaged
    slip_linear: jax.Array  # (20, 40) M^-1 [K_L, C_L] with the input coupling on the sleeve (0-1)
    slip_inv_mass: jax.Array  # (20,) separate sleeve and pinion
    slip_mesh: jax.Array  # (20, 2) M^-1 G^T of the new gear
    slip_mass: jax.Array  # (20,)
    teeth: jax.Array  # (3,) z_p(from), z_p(to), z_p0
    capacity: jax.Array  # T_max at F_axial = +P (N m)
    slip_width: jax.Array  # rad/s
    lock_speed: jax.Array  # rad/s
    motor_torque: jax.Array  # N m, before and after the shift
    load_torque: jax.Array  # N m, constant
    times: jax.Array  # (5,) ramp_down, release, engage, ramp_up, end (s)
    speed: jax.Array  # initial input speed Omega_p (rad/s)


def _check(p: Params, gear_from: int, gear_to: int, rpm):
    a, b = twospeed.check_gear(gear_from), twospeed.check_gear(gear_to)
    if a == b:
        raise ParameterError(f"--from {a} --to {b}: a shift needs two different gears (1 -> 2 or 2 -> 1)")
    twospeed.check_speed(rpm)
    if not float(p.cone_angle) > 0:
        raise ParameterError(f"cone_angle = {float(p.cone_angle)!r} rad is not allowed: must be in (0, pi/2) rad")
    return a, b


def assemble_shift(p: Params, gear_from: int, gear_to: int, rpm, schedule: synchronizer.Schedule) -> ShiftModel:
    """The shift model for input speed `rpm` at the start (pure in every numeric field of `p`)."""
    a, b = gear_from, gear_to
    f64 = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    to_balanced = twospeed.assemble(p, b, rpm).load_torque
    T_load = to_balanced if p.load_torque_model == "balanced" else f64(p.load_torque)
    fixed = p.replace(load_torque_model="given", load_torque=T_load)
    old, new = twospeed.assemble(fixed, a, rpm), twospeed.assemble(fixed, b, rpm)
    # slipping: the input coupling acts on the sleeve (0-1), sleeve and pinion are separate bodies
    D = jnp.asarray(twospeed.INCIDENCE).at[0, PINION].set(0.0).at[0, SLEEVE].set(-1.0)
    mask = jnp.asarray(twospeed.TRANSLATION_MASK)
    K = D.T @ (new.coupling_stiffness[:, None] * D) + jnp.diag(mask * new.bearing_stiffness)
    C = D.T @ (new.coupling_damping[:, None] * D) + jnp.diag(mask * new.bearing_damping)
    mass = new.mass.at[SLEEVE].set(f64(p.sleeve_inertia)).at[PINION].add(-f64(p.sleeve_inertia))
    inv = 1.0 / mass
    return ShiftModel(
        old=old, new=new, slip_linear=inv[:, None] * jnp.concatenate([K, C], axis=1), slip_inv_mass=inv,
        slip_mesh=inv[:, None] * new.G.T, slip_mass=mass,
        teeth=f64([getattr(p, f"pinion_teeth_{a}"), getattr(p, f"pinion_teeth_{b}"), p.pinion_teeth_0]),
        capacity=synchronizer.cone_torque_capacity(f64(p.cone_friction), f64(p.cone_radius), f64(p.cone_angle),
                                                   f64(p.axial_load)),
        slip_width=f64(p.slip_width), lock_speed=f64(p.lock_speed), motor_torque=f64(p.motor_torque),
        load_torque=f64(T_load),
        times=f64([schedule.ramp_down, schedule.release, schedule.engage, schedule.ramp_up, schedule.end]),
        speed=2 * jnp.pi * f64(rpm) / 60.0,
    )


def motor_torque(t, t_lock, m: ShiftModel):
    """T_m(t): constant, linear ramp to 0 at release, 0 until the lock, linear ramp back over ramp_up (N m)."""
    down, release, _, up, _ = m.times
    before = jnp.clip((release - t) / jnp.maximum(release - down, 1e-12), 0.0, 1.0)
    after = jnp.clip((t - t_lock) / jnp.maximum(up, 1e-12), 0.0, 1.0)
    return m.motor_torque * jnp.where(t < release, before, after)


def axial_force_capacity(t, m: ShiftModel):
    """T_max(t): the cone is loaded (F_axial = +P) from `engage` on."""
    return jnp.where(t >= m.times[2], m.capacity, 0.0)


def _mesh(y, e: twospeed.TwoSpeed, z_p, z_p0):
    """Mesh state with angle-based phase (absolute angles): Phi_n = z_pn theta_p, Phi_0 = -z_p0 theta_p0."""
    q, qd = y[:N_DOF], y[N_DOF:]
    phase = jnp.stack([z_p * q[PINION], -z_p0 * q[PINION0]])
    rate = jnp.stack([z_p * qd[PINION], -z_p0 * qd[PINION0]])
    k, kdot = excitation.tvms(phase, rate, e.mesh_stiffness, e.tvms_ratio, e.tvms_phase, e.tvms_harmonics)
    s, sdot = excitation.ste(phase, rate, e.ste_mean, e.ste_amplitude, e.ste_phase, e.ste_harmonics)
    x, xdot = e.G @ q - s, e.G @ qd - sdot
    force = mesh.mesh_force(x, xdot, k, e.mesh_damping, e.backlash, smooth=e.smooth, width=e.deadzone_width,
                            gate=e.gate_damping)
    return x, force


def _external(t, t_lock, inv_mass, m: ShiftModel):
    return jnp.zeros(N_DOF).at[MOTOR].set(motor_torque(t, t_lock, m) * inv_mass[MOTOR]).at[VEHICLE].set(
        -m.load_torque * inv_mass[VEHICLE])


def engaged_field(t, y, args):
    """dy/dt engaged (old or new gear per `args`), absolute coordinates, angle-based phase."""
    m, e, z_p, t_lock = args
    _, force = _mesh(y, e, z_p, m.teeth[2])
    inv = e.inv_mass.at[SLEEVE].set(e.inv_mass[PINION])
    acc = _external(t, t_lock, inv, m) - e.linear_acceleration @ y - e.mesh_acceleration @ force
    qd = y[N_DOF:]
    return jnp.concatenate([qd.at[SLEEVE].set(qd[PINION]), acc])


def slipping_field(t, y, args):
    """dy/dt with the sleeve free: the input coupling on the sleeve, cone torque between sleeve and pinion."""
    m, _, _, t_lock = args
    _, force = _mesh(y, m.new, m.teeth[1], m.teeth[2])
    qd = y[N_DOF:]
    T_S = synchronizer.cone_torque(qd[SLEEVE] - qd[PINION], axial_force_capacity(t, m), m.slip_width)
    cone = jnp.zeros(N_DOF).at[SLEEVE].set(-T_S).at[PINION].set(T_S) * m.slip_inv_mass
    acc = _external(t, t_lock, m.slip_inv_mass, m) - m.slip_linear @ y - m.slip_mesh @ force + cone
    return jnp.concatenate([qd, acc])


def stage_change(y, m: ShiftModel):
    """Slots 4-11 re-initialised for the new pair at mid-backlash; the sleeve keeps the old pinion's motion."""
    q, qd = y[:N_DOF], y[N_DOF:]
    G = m.new.G[0]
    r_ratio = G[GEAR] / G[PINION]  # r_g / r_p of the new pair (cos beta cancels)
    q = q.at[SLEEVE].set(q[PINION]).at[GEAR].set(q[PINION0]).at[PINION + 1:PINION + 4].set(0.0)
    q = q.at[GEAR + 1:GEAR + 4].set(0.0).at[PINION].set(-r_ratio * q[PINION0])
    qd = qd.at[SLEEVE].set(qd[PINION]).at[GEAR].set(qd[PINION0]).at[PINION + 1:PINION + 4].set(0.0)
    qd = qd.at[GEAR + 1:GEAR + 4].set(0.0).at[PINION].set(-r_ratio * qd[PINION0])
    return jnp.concatenate([q, qd])


def lock(y, m: ShiftModel):
    """Sleeve locks to the new pinion: angles shifted rigidly, rates merged conserving momentum."""
    q, qd = y[:N_DOF], y[N_DOF:]
    d = q[PINION] - q[SLEEVE]
    I_s, I_p = m.slip_mass[SLEEVE], m.slip_mass[PINION]
    w = (I_s * qd[SLEEVE] + I_p * qd[PINION]) / (I_s + I_p)
    q = q.at[MOTOR].add(d).at[SLEEVE].set(q[PINION])
    qd = qd.at[SLEEVE].set(w).at[PINION].set(w)
    return jnp.concatenate([q, qd])


def chain_momentum(y, mode, m: ShiftModel):
    """p_psi = sum_k I_k rho_k qdot_k of the gear in use (kg m^2 rad/s); dp/dt = T_m - rho_v T_load."""
    qd = y[N_DOF:]
    rho = jnp.where(mode == 0, m.old.rho, m.new.rho)
    engaged_mass = jnp.where(mode == 0, m.old.mass, m.new.mass)
    mass = jnp.where(mode == 1, m.slip_mass, engaged_mass)
    return jnp.sum(mass * rho * qd)


class _Carry(eqx.Module):
    y: jax.Array
    mode: jax.Array
    t_lock: jax.Array
    impulse: jax.Array  # integral of T_m - rho_v T_load since the last stage change (N m s)
    peak_force: jax.Array  # (2,) max |F_m| after the release (N)
    peak_lock: jax.Array  # (2,) max |F_m| after the lock (N): the re-engagement
    min_output: jax.Array  # min output (half-shaft) torque after ramp_down (N m)


def _run(m: ShiftModel, y0, n_samples: int, every: int, h):
    solver = solvers.RK4()
    terms = [diffrax.ODETerm(engaged_field), diffrax.ODETerm(slipping_field), diffrax.ODETerm(engaged_field)]
    z = m.teeth

    def step(c: _Carry, i):
        t = i * h
        args = [(m, m.old, z[0], c.t_lock), (m, m.new, z[1], c.t_lock), (m, m.new, z[1], c.t_lock)]
        branches = [lambda y, k=k: solver.step(terms[k], t, t + h, y, args[k], None, False)[0] for k in range(3)]
        y1 = jax.lax.switch(c.mode, branches, c.y)
        rho_v = jnp.where(c.mode == 0, m.old.rho[VEHICLE], m.new.rho[VEHICLE])
        T = lambda s: motor_torque(s, c.t_lock, m) - rho_v * m.load_torque  # noqa: E731
        impulse = c.impulse + h * (T(t) + 4 * T(t + h / 2) + T(t + h)) / 6  # Simpson: RK4's own quadrature
        # transitions at the step end
        release = (c.mode == 0) & (t + h >= m.times[1] - 1e-12)
        # Lock on the sleeve against the pinion side's momentum-weighted speed: the unloaded pinion
        # rattles in its backlash (several rad/s about that speed), which would make the lock time
        # hop between rattle cycles, a rough function of the parameters.
        slip0 = c.y[N_DOF + SLEEVE] - side_speed(c.y, m)
        slip1 = y1[N_DOF + SLEEVE] - side_speed(y1, m)
        locking = (c.mode == 1) & (t + h >= m.times[2]) & (jnp.abs(slip1) <= m.lock_speed)
        frac = jnp.clip((jnp.abs(slip0) - m.lock_speed) / jnp.maximum(jnp.abs(slip0) - jnp.abs(slip1), 1e-300),
                        0.0, 1.0)
        t_lock = jnp.where(locking, t + frac * h, c.t_lock)
        y2 = jnp.where(release, stage_change(y1, m), jnp.where(locking, lock(y1, m), y1))
        mode = jnp.where(release, 1, jnp.where(locking, 2, c.mode))
        impulse = jnp.where(release, 0.0, impulse)
        _, force = _mesh(y2, m.new, z[1], z[2])
        after_release = mode > 0
        peak = jnp.where(after_release, jnp.maximum(c.peak_force, jnp.abs(force)), c.peak_force)
        peak_lock = jnp.where(mode == 2, jnp.maximum(c.peak_lock, jnp.abs(force)), c.peak_lock)
        out = _output_torque(y2, m)
        low = jnp.where(t + h >= m.times[0], jnp.minimum(c.min_output, out), c.min_output)
        return _Carry(y2, mode, t_lock, impulse, peak, peak_lock, low), None

    def sample(c: _Carry, k):
        c, _ = jax.lax.scan(step, c, k * every + jnp.arange(every))
        return c, _observe(c, (k + 1) * every * h, m)

    init = _Carry(y0, jnp.array(0), jnp.array(jnp.inf), jnp.array(0.0), jnp.zeros(2), jnp.zeros(2), jnp.array(jnp.inf))
    return jax.lax.scan(sample, init, jnp.arange(n_samples))


def _output_torque(y, m: ShiftModel):
    """Half-shaft torque delivered to the wheels, T_2 = K_2 (theta_g0 - theta_h) + C_2 (rates) (N m)."""
    q, qd = y[:N_DOF], y[N_DOF:]
    return m.new.coupling_stiffness[2] * (q[GEAR0] - q[HUB]) + m.new.coupling_damping[2] * (qd[GEAR0] - qd[HUB])


def _observe(c: _Carry, t, m: ShiftModel):
    y, mode = c.y, c.mode
    qd = y[N_DOF:]
    x_old, f_old = _mesh(y, m.old, m.teeth[0], m.teeth[2])
    x_new, f_new = _mesh(y, m.new, m.teeth[1], m.teeth[2])
    x = jnp.where(mode == 0, x_old, x_new)
    f = jnp.where(mode == 0, f_old, f_new)
    slip = qd[SLEEVE] - qd[PINION]
    T_S = jnp.where(mode == 1, synchronizer.cone_torque(slip, axial_force_capacity(t, m), m.slip_width), 0.0)
    return dict(t=t, mode=mode, motor_speed=qd[MOTOR], sleeve_speed=qd[SLEEVE], pinion_speed=qd[PINION],
                wheel_speed=qd[VEHICLE], cone_torque=T_S, motor_torque=motor_torque(t, c.t_lock, m),
                output_torque=_output_torque(y, m), x_m=x, mesh_force=f, momentum=chain_momentum(y, mode, m),
                impulse=c.impulse, t_lock=c.t_lock, side_speed=side_speed(y, m), peak_after_release=c.peak_force,
                peak_after_lock=c.peak_lock, min_output=c.min_output, y=y)


@eqx.filter_jit
def _shift_jit(m, y0, n_samples, every):
    return _run(m, y0, n_samples, every, STEP)


def initial_state(p: Params, m: ShiftModel):
    """Absolute state at t = 0: the quasi-static equilibrium of the old gear at the initial speed."""
    y = twospeed.static_equilibrium(m.old)
    q, qd = y[:N_DOF], y[N_DOF:]
    return jnp.concatenate([q, qd + m.old.rho * m.speed])


def _pinion_side(m: ShiftModel):
    side = np.zeros(N_DOF)
    side[[PINION, GEAR, PINION0, GEAR0, HUB, VEHICLE]] = 1.0
    return jnp.asarray(side)


def side_speed(y, m: ShiftModel):
    """Momentum-weighted speed of the new gear's pinion side, sum I rho qdot / sum I rho^2 (rad/s at the pinion).

    What the cone sees as the target speed: the pinion itself rattles in its backlash while
    unloaded, the chain behind it does not.
    """
    side = _pinion_side(m)
    w = side * m.slip_mass * m.new.rho
    return (w @ y[N_DOF:]) / (w @ m.new.rho)


def rigid_sync_time(m: ShiftModel, slip0):
    """Closed form for rigid bodies: t = |slip0| / (T_max (1/J_1 + 1/J_2) - sign(slip0) rho_v T_load / J_2) (s).

    J_1 = I_m + I_s (motor and sleeve, T_m = 0 while synchronising), J_2 = sum_k I_k rho_k^2 of the
    pinion side of the new gear (pinion to vehicle), the load acting on it throughout.
    """
    rho, mass = m.new.rho, m.slip_mass
    side = _pinion_side(m)
    J1 = mass[MOTOR] + mass[SLEEVE]
    J2 = jnp.sum(side * mass * rho**2)
    # the load slows the closing of a positive slip (upshift) and speeds that of a negative one
    sign = jnp.sign(slip0)
    return jnp.abs(slip0) / (m.capacity * (1 / J1 + 1 / J2) - sign * m.new.rho[VEHICLE] * m.load_torque / J2)


@dataclasses.dataclass
class ShiftResult:
    """The transient and the numbers an engineer asks about a shift."""

    gear_from: int
    gear_to: int
    rpm: float
    schedule: synchronizer.Schedule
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
          schedule: synchronizer.Schedule | None = None) -> ShiftResult:
    """Simulate a shift from `gear_from` to `gear_to` starting at input speed `rpm` (rev/min).

    `schedule` (times in s) defaults to `Schedule()` with `end` long enough for the rigid
    closed-form synchronisation time x 1.5 plus the ramp-up and 0.1 s of settling.
    """
    p = Params() if params is None else params
    a, b = _check(p, gear_from, gear_to, rpm)
    given = schedule is not None
    schedule = synchronizer.Schedule() if schedule is None else schedule
    m = assemble_shift(p, a, b, float(rpm), schedule)
    y0 = initial_state(p, m)
    if not given:  # size the run from the closed form
        ratio = float(-m.new.G[0][GEAR] / m.new.G[0][PINION] * m.old.rho[GEAR])
        slip0 = float(m.speed) * (1.0 - ratio)
        t_est = float(rigid_sync_time(m, slip0))
        end = schedule.engage + 1.5 * t_est + schedule.ramp_up + 0.1
        schedule = dataclasses.replace(schedule, end=round(end, 3))
        m = assemble_shift(p, a, b, float(rpm), schedule)
    n_steps = int(round(schedule.end / STEP))
    n_samples = n_steps // SAMPLE_EVERY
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
    t_sync_rigid = float(rigid_sync_time(m, slip_e))
    return ShiftResult(gear_from=a, gear_to=b, rpm=rpm, schedule=schedule, series=s, synchronised=locked,
                       sync_time=(t_lock - schedule.engage) if locked else math.nan, rigid_sync_time=t_sync_rigid,
                       slip_at_engage=slip_e, lock_time=t_lock, output_torque_before=T_before,
                       output_torque_after=T_after, output_torque_min=T_min,
                       torque_dip=T_before - T_min, torque_hole=hole, peak_mesh_force=peak, peak_lock_force=peak_lock,
                       steady_mesh_force=steady, momentum_error=err)


def shift_dataset(res: ShiftResult, params: Params):
    """The transient as an xarray Dataset (time series; the shift's numbers and all parameters as attributes)."""
    import xarray as xr

    s = res.series
    units = dict(motor_speed="rad/s", sleeve_speed="rad/s", pinion_speed="rad/s", side_speed="rad/s",
                 wheel_speed="rad/s", cone_torque="N m", motor_torque="N m", output_torque="N m")
    names = dict(motor_speed="motor speed", sleeve_speed="synchronizer sleeve speed",
                 pinion_speed="pinion speed (slot of the engaged or engaging gear)",
                 side_speed="momentum-weighted speed of the new gear's pinion side",
                 wheel_speed="vehicle (wheel) speed", cone_torque="cone friction torque T_S on the pinion",
                 motor_torque="motor torque T_m", output_torque="half-shaft (output) torque")
    data = {k: ("time", s[k], {"units": units[k], "long_name": names[k]}) for k in units}
    backlash = float(params.backlash)
    data["X_stage"] = ("time", s["x_m"][:, 0] / backlash, {"units": "1", "long_name": "x_m / s of the engaged stage"})
    data["X_final"] = ("time", s["x_m"][:, 1] / backlash, {"units": "1", "long_name": "x_m0 / s, final drive"})
    data["force_stage"] = ("time", s["mesh_force"][:, 0], {"units": "N", "long_name": "mesh force, engaged stage"})
    data["force_final"] = ("time", s["mesh_force"][:, 1], {"units": "N", "long_name": "mesh force, final drive"})
    data["mode"] = ("time", s["mode"].astype(np.int32), {"long_name": "0 old gear engaged, 1 sleeve slipping, 2 new gear engaged"})
    attrs = dict(model="twospeed shift", gear_from=res.gear_from, gear_to=res.gear_to, rpm=res.rpm,
                 synchronised=int(res.synchronised))
    for f in dataclasses.fields(synchronizer.Schedule):
        attrs[f"schedule_{f.name}_s"] = float(getattr(res.schedule, f.name))
    for key in ("sync_time", "rigid_sync_time", "slip_at_engage", "lock_time", "output_torque_before",
                "output_torque_after", "output_torque_min", "torque_dip", "torque_hole", "momentum_error"):
        v = getattr(res, key)
        attrs[key] = float(v) if math.isfinite(v) else -1.0
    for key in ("peak_mesh_force", "peak_lock_force", "steady_mesh_force"):
        attrs[key + "_stage"], attrs[key + "_final"] = (float(v) for v in getattr(res, key))
    for name, value in params.to_dict().items():
        attrs["param_" + name] = value if not isinstance(value, (list, bool)) else str(value)
    return xr.Dataset(data, coords={"time": ("time", s["t"], {"units": "s"})}, attrs=attrs)


@eqx.filter_jit
def _shift_measures(p, theta, gear_from, gear_to, rpm, schedule, n_samples):
    """(sync time, torque dip) of one shift as a function of parameter values `theta` (for jax.jvp)."""
    from jaxgear.objectives import with_values

    q = with_values(p, theta)
    m = assemble_shift(q, gear_from, gear_to, rpm, schedule)
    c, obs = _run(m, initial_state(q, m), n_samples, SAMPLE_EVERY, STEP)
    t = obs["t"]
    window = (t >= schedule.ramp_down - 0.005) & (t < schedule.ramp_down)
    before = jnp.sum(jnp.where(window, obs["output_torque"], 0.0)) / jnp.maximum(jnp.sum(window), 1)
    return c.t_lock - m.times[2], before - c.min_output


def shift_sensitivity(params: Params | None = None, *, gear_from: int = 1, gear_to: int = 2, rpm: float = 3000.0,
                      schedule: synchronizer.Schedule | None = None,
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
    a, b = _check(p, gear_from, gear_to, rpm)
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
