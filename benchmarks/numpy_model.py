"""The engaged 20-DOF vector field in plain NumPy, from jaxgear's assembled arrays: the baseline users would write.

`arrays(model)` takes a `twospeed.TwoSpeed` (assembled by jaxgear, so both sides use the same
parameters) to a flat tuple of NumPy arrays and floats; `rhs(t, y, *arrays)` is the vector field
written with NumPy only (no JAX), in a form numba compiles as is (`numba.njit(rhs)`); `rk4` is a
fixed-step RK4 loop over it, also numba-compilable. `tests/test_numpy_model.py` holds `rhs` equal
to `twospeed.vector_field` to 1e-12. Exact dead zone, ungated or gated damping, any number of
TVMS/STE harmonics.
"""

from __future__ import annotations

import numpy as np

N = 20
SLEEVE, PINION = 1, 4


def arrays(m):
    """The model's arrays as NumPy: (lin (20,40), ext (20,), macc (20,2), G (2,20), k0 (2,), c (2,), w (2,),
    tvms (ratio, phase), tvms_h (H,2), ste (mean, amplitude, phase), ste_h (H,2), s, gate)."""
    a = lambda x: np.ascontiguousarray(np.asarray(x, dtype=np.float64))  # noqa: E731
    if m.smooth:
        raise ValueError("the NumPy baseline implements the exact dead zone only")
    return (a(m.linear_acceleration), a(m.external_acceleration), a(m.mesh_acceleration), a(m.G),
            a(m.mesh_stiffness), a(m.mesh_damping), a(m.mesh_frequency),
            a([float(m.tvms_ratio), float(m.tvms_phase)]), a(m.tvms_harmonics).reshape(-1, 2),
            a([float(m.ste_mean), float(m.ste_amplitude), float(m.ste_phase)]), a(m.ste_harmonics).reshape(-1, 2),
            float(m.backlash), 1.0 if m.gate_damping else 0.0)


def rhs(t, y, lin, ext, macc, G, k0, c, w, tvms, tvms_h, ste, ste_h, s, gate):
    """dy/dt = [qdot (theta_s slaved), M^-1 (F_ext - K_L q - C_L qdot - sum_j F_mj G_j)] (SI units)."""
    q = y[:N]
    qd = y[N:]
    force = np.empty(2)
    for j in range(2):
        phase = w[j] * t
        k = 1.0 + np.cos(phase + tvms[1]) / tvms[0]
        e = ste[0] + ste[1] * np.cos(phase + ste[2])
        edot = -ste[1] * w[j] * np.sin(phase + ste[2])
        for h in range(tvms_h.shape[0]):
            k += tvms_h[h, 0] * np.cos((h + 2) * phase) + tvms_h[h, 1] * np.sin((h + 2) * phase)
        for h in range(ste_h.shape[0]):
            hp = (h + 2) * phase
            e += ste_h[h, 0] * np.cos(hp) + ste_h[h, 1] * np.sin(hp)
            edot += w[j] * (h + 2) * (ste_h[h, 1] * np.cos(hp) - ste_h[h, 0] * np.sin(hp))
        x = np.dot(G[j], q) - e
        xdot = np.dot(G[j], qd) - edot
        f = x - min(max(x, -s), s)
        viscous = c[j] * xdot
        if gate > 0.0 and abs(x) <= s:
            viscous = 0.0
        force[j] = k0[j] * k * f + viscous
    acc = ext - np.dot(lin, y) - np.dot(macc, force)
    out = np.empty(2 * N)
    out[:N] = qd
    out[SLEEVE] = qd[PINION]
    out[N:] = acc
    return out


def rk4(y, t0, h, n, record_every, lin, ext, macc, G, k0, c, w, tvms, tvms_h, ste, ste_h, s, gate):
    """n fixed RK4 steps from (t0, y); the state every `record_every` steps, shape (n // record_every, 40)."""
    out = np.empty((n // record_every, 2 * N))
    args = (lin, ext, macc, G, k0, c, w, tvms, tvms_h, ste, ste_h, s, gate)
    for i in range(n):
        t = t0 + i * h
        k1 = rhs(t, y, *args)
        k2 = rhs(t + 0.5 * h, y + 0.5 * h * k1, *args)
        k3 = rhs(t + 0.5 * h, y + 0.5 * h * k2, *args)
        k4 = rhs(t + h, y + h * k3, *args)
        y = y + h * (k1 + 2.0 * (k2 + k3) + k4) / 6.0
        if (i + 1) % record_every == 0:
            out[(i + 1) // record_every - 1] = y
    return out
