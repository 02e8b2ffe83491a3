"""The linearised drivetrain for the engineer: natural frequencies, the bodies each mode moves, resonance speeds.

Undamped, contact kept, mean mesh stiffness: K = K_L + sum_j k_0j G_j G_j^T, M diagonal,

    K phi = omega^2 M phi,     f = omega / (2 pi),

the rigid rotation (omega = 0) left out. A mode's dominant bodies are those holding the largest
shares of its kinetic energy (phi_k^2 M_k summed over each body's coordinates). The Campbell
diagram crosses these frequencies with the mesh orders: mesh j excites at h f_hj(N),
f_hj = z_pj |rho_pj| N / 60 (rho through the teeth), so order h of mesh j meets mode f_n at

    N = 60 f_n / (h z_pj |rho_pj|)   rev/min.

Host-side NumPy (`numpy.linalg.eigh`, once per call): this is a description's summary, not a
step inside a batched program.
"""

from __future__ import annotations

import numpy as np

from jaxgear.drivetrain import assembly
from jaxgear.drivetrain.components import Drivetrain

__all__ = ["mesh_orders", "mass_scaled_modes", "natural_frequencies", "resonance_speeds", "summary"]


def mass_scaled_modes(dt: Drivetrain, lay: assembly.Layout | None = None):
    """(omega^2 ascending, mass-weighted mode shapes V, the diagonal of M) of M^-1/2 K M^-1/2, K = K_L + sum k_0 G G^T.

    Its null space is M^1/2 times K's: the rigid rotation, and any motion left without stiffness.
    Raises `numpy.linalg.LinAlgError` (or gives non-finite values) only for matrices out of range."""
    lay = lay or assembly.Layout(dt)
    K = assembly.stiffness_in_contact(dt, lay)
    m = np.asarray(assembly.mass_matrix(dt, lay))
    d = 1.0 / np.sqrt(m)
    scaled = d[:, None] * K * d[None, :]
    if not np.isfinite(scaled).all():
        raise np.linalg.LinAlgError("M^-1/2 K M^-1/2 is not finite")
    w2, V = np.linalg.eigh(scaled)
    return w2, V, m


def natural_frequencies(dt: Drivetrain, shares: int = 3) -> list[dict]:
    """Ascending undamped natural frequencies (Hz), the rigid mode left out, each with its dominant bodies.

    Returns [{"frequency_hz", "bodies": [(body, share of the kinetic energy), ...]}] (at most `shares` bodies,
    largest first)."""
    lay = assembly.Layout(dt)
    w2, V, _ = mass_scaled_modes(dt, lay)
    body_of = [c.partition(".")[0] for c in lay.coordinates]
    out = []
    for k in np.argsort(w2)[1:]:  # the first is the rigid rotation (the description check keeps it alone)
        energy = V[:, k] ** 2  # mass-weighted: each coordinate's share of the mode's kinetic energy
        per_body: dict[str, float] = {}
        for b, e in zip(body_of, energy):
            per_body[b] = per_body.get(b, 0.0) + float(e)
        top = sorted(per_body.items(), key=lambda kv: -kv[1])[:shares]
        out.append({"frequency_hz": float(np.sqrt(max(w2[k], 0.0)) / (2 * np.pi)),
                    "bodies": [(b, round(e, 4)) for b, e in top]})
    return out


def mesh_orders(dt: Drivetrain) -> list[tuple[str, float]]:
    """(meshes, Hz of order 1 per rev/min of the motor) of each distinct mesh frequency, z_p |rho_p - rho_a| / 60
    (a the mesh's arm: a planet's carrier); meshes of one frequency (a planetary stage's) share one entry, their
    names joined by commas."""
    lay = assembly.Layout(dt)
    rho = np.asarray(assembly.rigid_mode(dt, lay, by="teeth"))
    groups: list[tuple[list[str], float]] = []
    for mesh in dt.meshes:
        per_rpm = mesh.pinion_teeth * abs(assembly.relative_turn(dt, lay, mesh, rho)) / 60.0
        same = next((g for g in groups if abs(g[1] - per_rpm) <= 1e-12 * per_rpm), None)
        if same is None:
            groups.append(([mesh.name], per_rpm))
        else:
            same[0].append(mesh.name)
    return [(", ".join(names), per_rpm) for names, per_rpm in groups]


def resonance_speeds(dt: Drivetrain, rpm_range: tuple[float, float], orders=(1, 2, 3)) -> list[dict]:
    """Every crossing of a mesh order with a natural frequency inside `rpm_range` (rev/min of the motor); meshes of
    one frequency and modes of one frequency (a degenerate pair) cross once.

    Returns [{"rpm", "mesh", "order", "frequency_hz"}] sorted by speed."""
    lo, hi = sorted(float(r) for r in rpm_range)
    frequencies: list[float] = []
    for mode in natural_frequencies(dt):
        f = mode["frequency_hz"]
        if not frequencies or f - frequencies[-1] > 1e-9 * f:
            frequencies.append(f)
    found = []
    orders_of_meshes = mesh_orders(dt)
    for f in frequencies:
        for names, per_rpm in orders_of_meshes:
            for h in orders:
                n = f / (h * per_rpm)
                if lo <= n <= hi:
                    found.append({"rpm": float(n), "mesh": names, "order": int(h), "frequency_hz": f})
    return sorted(found, key=lambda r: r["rpm"])


def summary(dt: Drivetrain, rpm: float, rpm_range: tuple[float, float], orders=(1, 2, 3)) -> dict:
    """What `jaxgear describe` prints and writes: coordinates, modes, mesh frequencies at `rpm`, resonance speeds.

    Keys: `drivetrain`, `coordinates`, `n_dof`, `natural_frequencies_hz` (ascending), `modes` (each with its
    dominant bodies and their shares of the kinetic energy), `meshes`, `mesh_frequencies_hz` (at `rpm`, in
    the order of `meshes`), `rpm`, `rpm_range`, `orders`, `resonance_speeds`."""
    lay = assembly.Layout(dt)
    found = natural_frequencies(dt)
    w = np.asarray(assembly.mesh_frequencies(dt, float(rpm), lay))
    return {
        "drivetrain": dt.name, "coordinates": list(lay.coordinates), "n_dof": lay.n,
        "natural_frequencies_hz": [m["frequency_hz"] for m in found],
        "modes": [{"frequency_hz": m["frequency_hz"], "bodies": [[b, e] for b, e in m["bodies"]]} for m in found],
        "meshes": [m.name for m in dt.meshes], "mesh_frequencies_hz": [float(x) / (2 * np.pi) for x in w],
        "rpm": float(rpm), "rpm_range": [float(r) for r in rpm_range], "orders": [int(h) for h in orders],
        "resonance_speeds": resonance_speeds(dt, rpm_range, orders),
    }
