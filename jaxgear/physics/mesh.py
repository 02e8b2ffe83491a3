"""Gear mesh: line of action, backlash dead zone and mesh force (docs/model.md, specification S2.1-S2.2).

The relative mesh displacement along the line of action is `x_m = G . q - e(t)`
(m), with `G` a constant 20-vector; every mesh generalised force is `-F_m G`,
which is what makes the model obey Newton's third law and conserve energy.
"""

import jax.numpy as jnp


def line_of_action(pressure_angle, helix_angle, sign_y):
    """Unit line-of-action vector n = (sin phi cos beta, sign_y cos phi cos beta, sin beta).

    `sign_y` is +1 for the gear-ratio stage and -1 for the final drive (Eq. 8).
    """
    cb = jnp.cos(helix_angle)
    return jnp.stack([jnp.sin(pressure_angle) * cb, sign_y * jnp.cos(pressure_angle) * cb, jnp.sin(helix_angle)])


def backlash(x, s):
    """Exact dead zone f(x; s) = x - s (x > s), 0 (|x| <= s), x + s (x < -s), in m.

    Continuous and odd; f' is 0 inside the gap and 1 outside. Written with
    `clip` so there is no Python branch and the derivative is the exact one.
    """
    return x - jnp.clip(x, -s, s)


def smooth_backlash(x, s, width):
    """Smooth dead zone f_d(x) = [x-s+sqrt((x-s)^2+d^2)]/2 + [x+s-sqrt((x+s)^2+d^2)]/2, d = width*s.

    C-infinity and odd; tends to `backlash` as width -> 0, with |f_d - f| <= d/2.
    For gradients that must not see the kink at |x| = s.
    """
    d = width * s
    return 0.5 * (x - s + jnp.sqrt((x - s) ** 2 + d**2)) + 0.5 * (x + s - jnp.sqrt((x + s) ** 2 + d**2))


def backlash_energy(x, s):
    """Potential of the exact dead zone per unit stiffness, V(x) = f(x)^2/2 (m^2), so dV/dx = f."""
    return 0.5 * backlash(x, s) ** 2


def smooth_backlash_energy(x, s, width):
    """Potential of the smooth dead zone per unit stiffness, V with dV/dx = f_d and V(0) = 0 (m^2)."""
    d = width * s

    def half(u):
        # integral of (u + sqrt(u^2 + d^2))/2 du
        r = jnp.sqrt(u**2 + d**2)
        return 0.25 * (u**2 + u * r + d**2 * jnp.arcsinh(u / d))

    def primitive(x_):
        return half(x_ - s) + half(-(x_ + s))

    return primitive(x) - primitive(jnp.zeros_like(x))


def deadzone(x, s, *, smooth=False, width=1e-3):
    """The dead zone in use: `smooth_backlash` if `smooth` (a static choice), else the exact `backlash`."""
    return smooth_backlash(x, s, width) if smooth else backlash(x, s)


def deadzone_energy(x, s, *, smooth=False, width=1e-3):
    """Potential of the dead zone in use, dV/dx = `deadzone(x, ...)` (m^2)."""
    return smooth_backlash_energy(x, s, width) if smooth else backlash_energy(x, s)


def contact(x, s, *, smooth=False, width=1e-3):
    """Contact indicator f'(x): 1 with teeth touching (|x| > s), 0 inside the gap; smooth variant's slope."""
    if smooth:
        d = width * s
        return 1.0 + 0.5 * ((x - s) / jnp.sqrt((x - s) ** 2 + d**2) - (x + s) / jnp.sqrt((x + s) ** 2 + d**2))
    return (jnp.abs(x) > s).astype(x.dtype)


def mesh_force(x, xdot, stiffness, damping, s, *, smooth=False, width=1e-3, gate=False):
    """Mesh force along the line of action F = k(t) f(x) + c xdot (N), Eq. 6.

    Damping acts also inside the gap (as the paper writes it) unless `gate`,
    which multiplies it by the contact indicator f'(x).
    """
    elastic = deadzone(x, s, smooth=smooth, width=width)
    viscous = damping * xdot
    if gate:
        viscous = viscous * contact(x, s, smooth=smooth, width=width)
    return stiffness * elastic + viscous
