"""The two-way synchronizer's cone clutch: its friction torque (Eq. 1).

Cone torque (docs/model.md, specification S1.3):

    T_S = T_max tanh(slip / w_eps),   slip = thetadot_s - thetadot_p (rad/s),
    T_max = mu_D R_c max(F_axial, 0) / sin(alpha_c)   (N m),

applied as -T_S on the sleeve and +T_S on the pinion of the engaging gear: it always opposes
the slip (T_S slip >= 0) and never exceeds T_max. The tanh makes the law smooth (no sign
function, no stick state), so the shift is differentiable. F_axial = +P engages the target
cone; 0 (neutral) and -P (the sleeve withdrawn) load no cone.

The shift that uses it (modes, schedule, lock) is `jaxgear.models.synchronized`.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["cone_torque_capacity", "cone_torque"]


def cone_torque_capacity(friction, radius, angle, axial_force):
    """T_max = mu_D R_c max(F_axial, 0) / sin(alpha_c) (N m); 40.925 N m for the paper's data."""
    return friction * radius * jnp.maximum(axial_force, 0.0) / jnp.sin(angle)


def cone_torque(slip, capacity, slip_width):
    """T_S = T_max tanh(slip / w_eps) (N m): odd in the slip, |T_S| <= T_max, T_S slip >= 0."""
    return capacity * jnp.tanh(slip / slip_width)
