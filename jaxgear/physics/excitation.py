"""Parametric mesh excitation: time-varying mesh stiffness (TVMS) and static transmission error (STE).

Both are Fourier series in the mesh phase Phi (rad), docs/model.md, specification S2.2 / Eqs. 2, 4:

    k(Phi) = k0 [1 + cos(Phi + phi_k)/R_k + sum_{h>=2} (a_h cos h Phi + b_h sin h Phi)]
    e(Phi) = e0 + E cos(Phi + phi_e)   + sum_{h>=2} (c_h cos h Phi + d_h sin h Phi)

with `R_k = tvms_ratio` (k0/A_k, dimensionless) and `E = ste_amplitude` (m). The
time derivatives follow from the chain rule with the phase rate Phidot (rad/s).
Functions return values and rates together because the mesh damping needs edot
and the power balance needs kdot.
"""

import jax.numpy as jnp


def _series(phase, coeffs):
    """sum_h (a_h cos h Phi + b_h sin h Phi) and its Phi-derivative, h = 2, 3, ...; coeffs (H, 2).

    `phase` may be an array (one entry per mesh); the sum runs over h only.
    """
    h = jnp.arange(2, coeffs.shape[0] + 2, dtype=jnp.float64)
    hp = jnp.asarray(phase)[..., None] * h
    c, s = jnp.cos(hp), jnp.sin(hp)
    value = jnp.sum(coeffs[:, 0] * c + coeffs[:, 1] * s, axis=-1)
    slope = jnp.sum(h * (coeffs[:, 1] * c - coeffs[:, 0] * s), axis=-1)
    return value, slope


def tvms(phase, phase_rate, mean_stiffness, ratio, offset, harmonics):
    """Mesh stiffness k (N/m) and its rate kdot (N/(m s)) at mesh phase `phase` (rad).

    `ratio` may be inf: the stiffness is then constant (1/inf = 0 exactly).
    """
    extra, extra_slope = _series(phase, harmonics)
    k = mean_stiffness * (1.0 + jnp.cos(phase + offset) / ratio + extra)
    kdot = mean_stiffness * phase_rate * (-jnp.sin(phase + offset) / ratio + extra_slope)
    return k, kdot


def ste(phase, phase_rate, mean, amplitude, offset, harmonics):
    """Static transmission error e (m) and its rate edot (m/s) at mesh phase `phase` (rad)."""
    extra, extra_slope = _series(phase, harmonics)
    e = mean + amplitude * jnp.cos(phase + offset) + extra
    edot = phase_rate * (-amplitude * jnp.sin(phase + offset) + extra_slope)
    return e, edot
