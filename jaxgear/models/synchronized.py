"""The transmission through a gear shift: three modes of the 20-DOF model joined by the synchronizer.

In absolute coordinates with angle-based mesh phase (Phi_n = z_pn theta_p, Phi_0 = -z_p0
theta_p0: the speeds change, so time-based phase would be wrong), docs/model.md, specification S1.3:

    mode 0  E_from: old gear engaged (sleeve locked to its pinion);
    mode 1  S_to:   sleeve free, the new gear's pinion in slots 4-11, cone torque
                    T_S = T_max(F_axial(t)) tanh(slip / w_eps) between sleeve (-T_S) and pinion (+T_S);
    mode 2  E_to:   new gear engaged.

The modes are the engaged model's mesh state and matrices (`jaxgear.models.twospeed`) with the
input coupling moved onto the sleeve while it slips. The jumps between them are maps of the
state:

* release (`stage_change`): the new pair starts unloaded at mid-backlash:
  theta_g := theta_p0, u_g = u_p = 0, theta_p := -r_g theta_g / r_p (x_mn = 0), rates likewise;
  the sleeve keeps the old pinion's angle and speed. The old stage's elastic energy is dropped
  (the release is under a torque cut).
* lock (`lock`): theta_m += theta_p - theta_s, theta_s := theta_p (the free motor + sleeve pair
  moves rigidly, so the input twist stays continuous) and both rates := (I_s thetadot_s +
  I_p thetadot_p)/(I_s + I_p), which conserves angular momentum.

A `Schedule` of times is the shift's forcing, as data: the motor torque T_m until `ramp_down`,
linearly to 0 at `release`, 0 until the lock, back to T_m over `ramp_up`; the cone loaded with
the axial load P from `engage`. The road load T_load is constant: by default the balanced load
of the target gear, T_m / rho_v(to), so the end state is steady.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxgear.models import twospeed
from jaxgear.models.twospeed import GEAR, GEAR0, HUB, MOTOR, N_DOF, PINION, PINION0, SLEEVE, VEHICLE
from jaxgear.params import ParameterError, Params
from jaxgear.physics import synchronizer

__all__ = ["Schedule", "parse_schedule", "ShiftModel", "assemble_shift", "prepare_shift", "check_shift",
           "engaged_field", "slipping_field", "stage_change", "lock", "motor_torque", "cone_capacity",
           "chain_momentum", "side_speed", "output_torque", "initial_state", "rigid_sync_time", "MODES"]

MODES = ("engaged_from", "slipping", "engaged_to")


class Schedule(eqx.Module):
    """Times of a shift (s, from the start of the run), in the order they happen.

    * 0 .. `ramp_down`: engaged in the old gear, motor torque T_m;
    * `ramp_down` .. `release`: T_m ramps linearly to 0; at `release` the old gear lets go
      (sleeve free, F_axial = 0: neutral);
    * `engage`: the shift fork pushes the sleeve onto the new gear's cone with `axial_load`;
      friction brakes (or drives) sleeve and motor toward the new pinion's speed until the
      slip falls below `lock_speed` and the sleeve locks;
    * after the lock, T_m ramps back over `ramp_up` seconds;
    * `end`: the run stops (it must leave time for the synchronisation: a shift that has not
      locked by then is reported as not synchronised).
    """

    ramp_down: float = 0.02
    release: float = 0.04
    engage: float = 0.05
    ramp_up: float = 0.02
    end: float = 0.6

    def __check_init__(self):
        names = ("ramp_down", "release", "engage", "ramp_up", "end")
        for n in names:
            v = getattr(self, n)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"schedule {n} = {v!r} is not allowed: must be a finite time >= 0 s")
        if not self.ramp_down <= self.release:
            raise ParameterError(f"schedule overlaps: ramp_down = {self.ramp_down:g} s must not come after "
                                 f"release = {self.release:g} s")
        if not self.release <= self.engage:
            raise ParameterError(f"schedule overlaps: engage = {self.engage:g} s must not come before "
                                 f"release = {self.release:g} s (the old gear must let go first)")
        if not self.engage < self.end:
            raise ParameterError(f"schedule: end = {self.end:g} s must come after engage = {self.engage:g} s")


def parse_schedule(text: str | None) -> Schedule:
    """'ramp_down=0.02,release=0.04,engage=0.05,ramp_up=0.02,end=0.6' (any subset) -> Schedule."""
    if not text:
        return Schedule()
    known = {f.name for f in dataclasses.fields(Schedule)}
    values = {}
    for item in text.split(","):
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or key not in known:
            raise ParameterError(f"--schedule item {item!r} is not NAME=SECONDS with NAME one of {', '.join(sorted(known))}")
        if key in values:
            raise ParameterError(f"--schedule {key} is given twice: give each time once")
        try:
            values[key] = float(raw)
        except ValueError:
            raise ParameterError(f"--schedule {key} = {raw!r} is not a number of seconds") from None
    return Schedule(**values)


class SlipOperators(eqx.Module):
    """The slipping mode's M^-1 [K_L, C_L] (input coupling on the sleeve) and M^-1 G^T, derived once per run."""

    linear: Float[Array, "20 40"]
    mesh: Float[Array, "20 2"]


class ShiftModel(eqx.Module):
    """Everything a shift needs, as arrays: both gears' engaged arrays and what the slipping mode adds.

    `slipping` is None unless `prepare_shift` derived the slipping mode's operators (and
    prepared `old` and `new`), once, before the loop.
    """

    old: twospeed.TwoSpeedArrays  # gear `from`, engaged (its motor torque and the constant road load)
    new: twospeed.TwoSpeedArrays  # gear `to`, engaged
    sleeve_inertia: Float[Array, ""]  # I_s (kg m^2): the sleeve alone while it slips
    teeth: Float[Array, " 3"]  # z_p(from), z_p(to), z_p0
    capacity: Float[Array, ""]  # T_max at F_axial = +P (N m)
    slip_width: Float[Array, ""]  # rad/s
    lock_speed: Float[Array, ""]  # rad/s
    times: Float[Array, " 5"]  # ramp_down, release, engage, ramp_up, end (s)
    speed: Float[Array, ""]  # initial input speed Omega_p (rad/s)
    slipping: SlipOperators | None = None

    @property
    def slip_mass(self):
        """(20,) inertias with sleeve and pinion apart: I_s in row 1, I_p alone in row 4."""
        return self.new.mass.at[SLEEVE].set(self.sleeve_inertia).at[PINION].add(-self.sleeve_inertia)

    @property
    def slip_inv_mass(self):
        return 1.0 / self.slip_mass

    @property
    def motor_torque(self):
        return self.new.motor_torque

    @property
    def load_torque(self):
        return self.new.load_torque


def check_shift(p: Params, gear_from: int, gear_to: int, rpm):
    """The two gears of a shift (different, each 1 or 2) and its start speed, or a one-line error."""
    a, b = twospeed.check_gear(gear_from), twospeed.check_gear(gear_to)
    if a == b:
        raise ParameterError(f"--from {a} --to {b}: a shift needs two different gears (1 -> 2 or 2 -> 1)")
    twospeed.check_speed(rpm)
    if not float(p.cone_angle) > 0:
        raise ParameterError(f"cone_angle = {float(p.cone_angle)!r} rad is not allowed: must be in (0, pi/2) rad")
    return a, b


def assemble_shift(p: Params, gear_from: int, gear_to: int, rpm, schedule: Schedule) -> ShiftModel:
    """The shift model for input speed `rpm` at the start (pure in every numeric field of `p`)."""
    a, b = gear_from, gear_to
    f64 = lambda v: jnp.asarray(v, dtype=jnp.float64)  # noqa: E731
    to_balanced = twospeed.assemble(p, b, rpm).load_torque
    T_load = to_balanced if p.load_torque_model == "balanced" else f64(p.load_torque)
    fixed = p.replace(load_torque_model="given", load_torque=T_load)
    return ShiftModel(
        old=twospeed.assemble(fixed, a, rpm), new=twospeed.assemble(fixed, b, rpm),
        sleeve_inertia=f64(p.sleeve_inertia),
        teeth=f64([getattr(p, f"pinion_teeth_{a}"), getattr(p, f"pinion_teeth_{b}"), p.pinion_teeth_0]),
        capacity=synchronizer.cone_torque_capacity(f64(p.cone_friction), f64(p.cone_radius), f64(p.cone_angle),
                                                   f64(p.axial_load)),
        slip_width=f64(p.slip_width), lock_speed=f64(p.lock_speed),
        times=f64([schedule.ramp_down, schedule.release, schedule.engage, schedule.ramp_up, schedule.end]),
        speed=2 * jnp.pi * f64(rpm) / 60.0,
    )


def prepare_shift(m: ShiftModel) -> ShiftModel:
    """`m` with the engaged operators of both gears and the slipping mode's derived once (before the loop)."""
    new = m.new
    K, C = twospeed.linear_matrices(new.coupling_stiffness, new.coupling_damping, new.bearing_stiffness,
                                    new.bearing_damping, incidence=twospeed.SLIPPING_INCIDENCE)
    inv = m.slip_inv_mass
    slipping = SlipOperators(linear=inv[:, None] * jnp.concatenate([K, C], axis=1), mesh=inv[:, None] * new.G.T)
    m = eqx.tree_at(lambda s: (s.old, s.new), m, (twospeed.prepare(m.old), twospeed.prepare(new)))
    return eqx.tree_at(lambda s: s.slipping, m, slipping, is_leaf=lambda x: x is None)


def motor_torque(t, t_lock, m: ShiftModel):
    """T_m(t): constant, linear ramp to 0 at release, 0 until the lock, linear ramp back over ramp_up (N m)."""
    down, release, _, up, _ = m.times
    before = jnp.clip((release - t) / jnp.maximum(release - down, 1e-12), 0.0, 1.0)
    after = jnp.clip((t - t_lock) / jnp.maximum(up, 1e-12), 0.0, 1.0)
    return m.motor_torque * jnp.where(t < release, before, after)


def cone_capacity(t, m: ShiftModel):
    """T_max(t): the cone is loaded (F_axial = +P) from `engage` on."""
    return jnp.where(t >= m.times[2], m.capacity, 0.0)


def _mesh(y, e: twospeed.TwoSpeedArrays, z_p, z_p0) -> twospeed.MeshState:
    q, qd = y[:N_DOF], y[N_DOF:]
    phase, rate = twospeed.angle_phase(q, qd, z_p, z_p0)
    return twospeed.mesh_forces(phase, rate, q, qd, e)


def _external(t, t_lock, inv_mass, m: ShiftModel):
    return jnp.zeros(N_DOF).at[MOTOR].set(motor_torque(t, t_lock, m) * inv_mass[MOTOR]).at[VEHICLE].set(
        -m.load_torque * inv_mass[VEHICLE])


def engaged_field(t, y, args):
    """dy/dt engaged (old or new gear per `args` = (shift model, engaged arrays, z_p, t_lock)), absolute angles."""
    m, e, z_p, t_lock = args
    force = _mesh(y, e, z_p, m.teeth[2]).force
    inv = e.inv_mass.at[SLEEVE].set(e.inv_mass[PINION])
    acc = _external(t, t_lock, inv, m) - e.linear_acceleration @ y - e.mesh_acceleration @ force
    qd = y[N_DOF:]
    return jnp.concatenate([qd.at[SLEEVE].set(qd[PINION]), acc])


def slipping_field(t, y, args):
    """dy/dt with the sleeve free: the input coupling on the sleeve, cone torque between sleeve and pinion."""
    m, _, _, t_lock = args
    force = _mesh(y, m.new, m.teeth[1], m.teeth[2]).force
    qd = y[N_DOF:]
    inv = m.slip_inv_mass
    T_S = synchronizer.cone_torque(qd[SLEEVE] - qd[PINION], cone_capacity(t, m), m.slip_width)
    cone = jnp.zeros(N_DOF).at[SLEEVE].set(-T_S).at[PINION].set(T_S) * inv
    acc = _external(t, t_lock, inv, m) - m.slipping.linear @ y - m.slipping.mesh @ force + cone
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
    mass = m.slip_mass
    I_s, I_p = mass[SLEEVE], mass[PINION]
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


def output_torque(y, m: ShiftModel):
    """Half-shaft torque delivered to the wheels, T_2 = K_2 (theta_g0 - theta_h) + C_2 (rates) (N m)."""
    q, qd = y[:N_DOF], y[N_DOF:]
    return m.new.coupling_stiffness[2] * (q[GEAR0] - q[HUB]) + m.new.coupling_damping[2] * (qd[GEAR0] - qd[HUB])


def mesh_observables(y, mode, m: ShiftModel):
    """(x_m (2,), F_m (2,)) of the gear in use: the old pair before the release, the new one after."""
    old = _mesh(y, m.old, m.teeth[0], m.teeth[2])
    new = _mesh(y, m.new, m.teeth[1], m.teeth[2])
    return jnp.where(mode == 0, old.x, new.x), jnp.where(mode == 0, old.force, new.force)


def new_mesh_force(y, m: ShiftModel):
    """F_m (2,) of the new gear (the re-engagement peaks are taken on it)."""
    return _mesh(y, m.new, m.teeth[1], m.teeth[2]).force


def initial_state(m: ShiftModel):
    """Absolute state at t = 0: the quasi-static equilibrium of the old gear at the initial speed."""
    y = twospeed.static_equilibrium(m.old)
    q, qd = y[:N_DOF], y[N_DOF:]
    return jnp.concatenate([q, qd + m.old.rho * m.speed])


def _pinion_side():
    side = np.zeros(N_DOF)
    side[[PINION, GEAR, PINION0, GEAR0, HUB, VEHICLE]] = 1.0
    return jnp.asarray(side)


def side_speed(y, m: ShiftModel):
    """Momentum-weighted speed of the new gear's pinion side, sum I rho qdot / sum I rho^2 (rad/s at the pinion).

    What the cone sees as the target speed: the pinion itself rattles in its backlash while
    unloaded, the chain behind it does not.
    """
    w = _pinion_side() * m.slip_mass * m.new.rho
    return (w @ y[N_DOF:]) / (w @ m.new.rho)


def rigid_sync_time(m: ShiftModel, slip0):
    """Closed form for rigid bodies: t = |slip0| / (T_max (1/J_1 + 1/J_2) - sign(slip0) rho_v T_load / J_2) (s).

    J_1 = I_m + I_s (motor and sleeve, T_m = 0 while synchronising), J_2 = sum_k I_k rho_k^2 of the
    pinion side of the new gear (pinion to vehicle), the load acting on it throughout.
    """
    rho, mass = m.new.rho, m.slip_mass
    J1 = mass[MOTOR] + mass[SLEEVE]
    J2 = jnp.sum(_pinion_side() * mass * rho**2)
    # the load slows the closing of a positive slip (upshift) and speeds that of a negative one
    sign = jnp.sign(slip0)
    return jnp.abs(slip0) / (m.capacity * (1 / J1 + 1 / J2) - sign * m.new.rho[VEHICLE] * m.load_torque / J2)
