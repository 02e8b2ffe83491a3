"""Vibration measures of a sampled response: peak-to-peak value and RMS (MODEL.md Sec. 6).

All reduce over `axis` (time by default), so they apply to one record or a batch.
"""

import jax.numpy as jnp


def ppv(x, axis=0):
    """Peak-to-peak value max(x) - min(x) over the record (units of x)."""
    return jnp.max(x, axis=axis) - jnp.min(x, axis=axis)


def rms(x, axis=0):
    """Root mean square sqrt(mean(x^2)), mean included (units of x)."""
    return jnp.sqrt(jnp.mean(x**2, axis=axis))


def rms_ac(x, axis=0):
    """RMS of the fluctuation x - mean(x) (units of x)."""
    return jnp.std(x, axis=axis)
