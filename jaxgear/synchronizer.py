"""The two-way synchronizer: cone-clutch friction torque (Eq. 1) and the shift schedule as data.

Cone torque (MODEL.md Sec. 1.3):

    T_S = T_max tanh(slip / w_eps),   slip = thetadot_s - thetadot_p (rad/s),
    T_max = mu_D R_c max(F_axial, 0) / sin(alpha_c)   (N m),

applied as -T_S on the sleeve and +T_S on the pinion of the engaging gear: it always opposes
the slip (T_S slip >= 0) and never exceeds T_max. The tanh makes the law smooth (no sign
function, no stick state), so the shift is differentiable. F_axial = +P engages the target
cone; 0 (neutral) and -P (the sleeve withdrawn) load no cone.

A shift is described by a `Schedule` of times (s), data rather than control flow: the torque
ramp-down, the release of the old gear, the engagement of the new cone with load P, and the
torque ramp-up after the sleeve has locked.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from jaxgear.params import ParameterError

__all__ = ["cone_torque_capacity", "cone_torque", "Schedule", "parse_schedule"]


def cone_torque_capacity(friction, radius, angle, axial_force):
    """T_max = mu_D R_c max(F_axial, 0) / sin(alpha_c) (N m); 40.925 N m for the paper's data."""
    return friction * radius * jnp.maximum(axial_force, 0.0) / jnp.sin(angle)


def cone_torque(slip, capacity, slip_width):
    """T_S = T_max tanh(slip / w_eps) (N m): odd in the slip, |T_S| <= T_max, T_S slip >= 0."""
    return capacity * jnp.tanh(slip / slip_width)


@dataclasses.dataclass(frozen=True)
class Schedule:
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

    def __post_init__(self):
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
        try:
            values[key] = float(raw)
        except ValueError:
            raise ParameterError(f"--schedule {key} = {raw!r} is not a number of seconds") from None
    return Schedule(**values)
