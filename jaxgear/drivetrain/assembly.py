"""A `Drivetrain` assembled: its coordinates, M, K_L, C_L, the mesh gradients G and the rigid-body mode.

Coordinates, body by body in the description's order: the body's rotation `<body>.theta` (rad;
a body locked to another shares that one's), then its translations `<body>.<axis>` (m) in
"xyz" order of its `axes`. Every function is pure in the components' numbers (it vmaps and
differentiates); which entry goes where depends on names only.

    M     = diag(I of each rotation (locked bodies' inertias summed), m of each translation)
    K_L   = sum_couplings k d d^T + sum_supports B^T S B
    C_L   likewise with the dampings
    G_j   = d x_mj / d q:  s r_p cos(beta) at theta_p, +-s r_g cos(beta) at theta_g (- for a ring), n at u_p,
            -n at u_g
    rho   : the rigid rotation, K_L rho = 0 and G_j . rho = 0 for every mesh, rho = 1 at the motor
            (couplings: equal rotations; a mesh: r_p rho_p + r_g rho_g = 0)

d is the coupling's incidence vector (+1 at theta_a, -1 at theta_b; a coupling to the ground has only
the +1). B (`support_incidence`) maps q to the support's deflection over its body's axes: u_b for a
bearing to the ground, u_b - u_c - r theta_c (-sin psi, cos psi, 0) for a pin at (r, psi) on a carrier c;
S is the support's 3 x 3 block on those axes. The nominal motion is rho Omega t (Omega the motor's speed);
q holds the vibration about it.

A train of fixed axes (no carrier, no ring, nothing held to the ground) has its rigid rotation by
propagation from the motor through couplings and meshes. A planetary stage's rigid motion also moves
the planets' centres with the carrier and may hold a ring still: rho is then the null vector of
K_L + sum_j k_0j G_j G_j^T, found by one linear solve with rho = 1 at the motor (the same vector, the
whole train turning without a spring deflected); its tooth-kinematic twin (`by="teeth"`) solves the
Willis relations z_p (rho_p - rho_a) +- z_g (rho_g - rho_a) = 0 about each mesh's arm a (the carrier of
its planet, none for fixed axes) in the same way.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxgear.drivetrain.components import AXES, GROUND, Drivetrain, Mesh, Support
from jaxgear.integrate.linalg import cholesky_solve
from jaxgear.params import ParameterError

__all__ = ["Layout", "layout", "mass_matrix", "linear_matrices", "mesh_gradients", "stiffness_in_contact", "rigid_mode",
           "mesh_frequencies", "relative_turn", "equivalent_masses", "mesh_damping", "support_incidence",
           "coupling_incidence", "arm", "fixed_axes"]


class Layout:
    """Where each body's rotation and translations sit in q (names only: static)."""

    def __init__(self, dt: Drivetrain):
        host = {b.name: b.name for b in dt.bodies}
        for lock in dt.locks:
            if lock.a not in host or lock.b not in host:
                raise ParameterError(f"lock {lock.a} - {lock.b}: {lock.b if lock.a in host else lock.a} is no body")
            host[lock.b] = host[lock.a]
        for name in host:  # chains of locks end at one host
            while host[host[name]] != host[name]:
                host[name] = host[host[name]]
        self.coordinates: list[str] = []
        self.rotation: dict[str, int] = {}
        self.translation: dict[tuple[str, str], int] = {}
        for b in dt.bodies:
            if host[b.name] == b.name:
                self.rotation[b.name] = len(self.coordinates)
                self.coordinates.append(f"{b.name}.theta")
            for a in b.axes:
                self.translation[(b.name, a)] = len(self.coordinates)
                self.coordinates.append(f"{b.name}.{a}")
        for b in dt.bodies:
            self.rotation[b.name] = self.rotation[host[b.name]]
        self.n = len(self.coordinates)


def layout(dt: Drivetrain) -> Layout:
    return Layout(dt)


def mass_matrix(dt: Drivetrain, lay: Layout | None = None) -> jnp.ndarray:
    """The diagonal of M: summed inertias of each rotation (kg m^2), the masses of the translations (kg)."""
    lay = lay or Layout(dt)
    m = jnp.zeros(lay.n)
    for b in dt.bodies:
        m = m.at[lay.rotation[b.name]].add(b.inertia)
        for a in b.axes:
            m = m.at[lay.translation[(b.name, a)]].set(b.mass)
    return m


def coupling_incidence(c, lay: Layout) -> np.ndarray:
    """d (n,): +1 at theta_a, -1 at theta_b (none for the ground); 0 for a coupling inside a lock."""
    d = np.zeros(lay.n)
    d[lay.rotation[c.a]] += 1.0
    if c.b != GROUND:
        d[lay.rotation[c.b]] -= 1.0
    return d


def support_incidence(dt: Drivetrain, s: Support, lay: Layout, array=jnp):
    """B (len(axes) x n): the support's deflection over its body's axes from q (1; m/rad for a carrier's turn).

    `array=np` gives it as numbers (the lane form's unit patterns, from a concrete description)."""
    axes = dt.body(s.body).axes
    B = array.zeros((len(axes), lay.n))
    for k, a in enumerate(axes):
        B = _put(B, k, lay.translation[(s.body, a)], 1.0, array)
        if s.carrier is not None:
            if (s.carrier, a) in lay.translation:
                B = _put(B, k, lay.translation[(s.carrier, a)], -1.0, array)
            arm = {"x": s.radius * array.sin(s.angle), "y": -s.radius * array.cos(s.angle)}.get(a)
            if arm is not None:  # the pin moves r theta_c (-sin psi, cos psi) as the carrier turns
                B = _put(B, k, lay.rotation[s.carrier], arm, array)
    return B


def _put(B, i, j, value, array):
    if array is np:
        B[i, j] += value
        return B
    return B.at[i, j].add(value)


def linear_matrices(dt: Drivetrain, lay: Layout | None = None) -> tuple[jnp.ndarray, jnp.ndarray]:
    """K_L and C_L (n x n) from the couplings and the supports."""
    lay = lay or Layout(dt)
    K = jnp.zeros((lay.n, lay.n))
    C = jnp.zeros((lay.n, lay.n))
    for c in dt.couplings:
        dd = jnp.asarray(np.outer(*(2 * [coupling_incidence(c, lay)])))
        K, C = K + c.stiffness * dd, C + c.damping * dd
    for s in dt.supports:
        body = dt.body(s.body)
        cols = [AXES.index(a) for a in body.axes]
        if s.carrier is None:  # a bearing to the ground: its block on the body's own axes
            rows = [lay.translation[(s.body, a)] for a in body.axes]
            ix = np.ix_(rows, rows)
            K = K.at[ix].add(s.stiffness[np.ix_(cols, cols)])
            C = C.at[ix].add(s.damping[np.ix_(cols, cols)])
            continue
        B = support_incidence(dt, s, lay)
        K = K + B.T @ s.stiffness[np.ix_(cols, cols)] @ B
        C = C + B.T @ s.damping[np.ix_(cols, cols)] @ B
    return K, C


def mesh_gradients(dt: Drivetrain, lay: Layout | None = None) -> jnp.ndarray:
    """G (meshes x n): the gradient of each mesh's deflection x_m with respect to q (m/rad, 1)."""
    lay = lay or Layout(dt)
    rows = []
    for mesh in dt.meshes:
        g = jnp.zeros(lay.n)
        cb = jnp.cos(mesh.helix_angle)
        g = g.at[lay.rotation[mesh.pinion]].add(mesh.side * mesh.pinion_radius * cb)
        g = g.at[lay.rotation[mesh.gear]].add(mesh.gear_arm_sign() * mesh.side * mesh.gear_radius * cb)
        n = mesh.line_of_action()
        for body, sign in ((mesh.pinion, 1.0), (mesh.gear, -1.0)):
            for a in dt.body(body).axes:
                g = g.at[lay.translation[(body, a)]].add(sign * n[AXES.index(a)])
        rows.append(g)
    return jnp.stack(rows) if rows else jnp.zeros((0, lay.n))


def stiffness_in_contact(dt: Drivetrain, lay: Layout | None = None) -> np.ndarray:
    """K_L + sum_j k_0j G_j G_j^T (host side, numbers): the linearised stiffness with every mesh in contact."""
    lay = lay or Layout(dt)
    K = np.asarray(linear_matrices(dt, lay)[0])
    G = np.asarray(mesh_gradients(dt, lay))
    k0 = np.array([float(m.stiffness) for m in dt.meshes])
    return K + G.T @ (k0[:, None] * G) if len(k0) else K


def rigid_mode(dt: Drivetrain, lay: Layout | None = None, by: str = "radii") -> jnp.ndarray:
    """rho: the rigid rotation of the train, 1 at the motor, through couplings (equal) and meshes.

    `by="radii"`: r_p rho_p + r_g rho_g = 0 at each mesh, so that G_j . rho = 0 exactly (the
    null vector of K_L + sum k_0 G G^T); `by="teeth"`: z_p rho_p + z_g rho_g = 0, the exact tooth
    kinematics that set the mesh frequencies. A body the motor cannot reach is refused. A train that is not of
    `fixed_axes` (a planetary stage) has its rho by a solve (the module's docstring)."""
    lay = lay or Layout(dt)
    if not fixed_axes(dt):
        return _rigid_motion_by_solve(dt, lay, by)
    links: dict[int, list] = {}

    def link(i, j, ratio):  # rho_j = ratio * rho_i
        links.setdefault(i, []).append((j, ratio))
        links.setdefault(j, []).append((i, None if ratio is None else 1.0 / ratio))

    for c in dt.couplings:
        link(lay.rotation[c.a], lay.rotation[c.b], 1.0)
    for mesh in dt.meshes:
        i, j = lay.rotation[mesh.pinion], lay.rotation[mesh.gear]
        a, b = (mesh.pinion_radius, mesh.gear_radius) if by == "radii" else (mesh.pinion_teeth, mesh.gear_teeth)
        links.setdefault(i, []).append((j, -a / b))
        links.setdefault(j, []).append((i, -b / a))
    start = lay.rotation[dt.motor]
    value = {start: jnp.asarray(1.0)}
    order = [start]
    for i in order:  # breadth first: the first path found sets each rotation
        for j, ratio in links.get(i, []):
            if j not in value:
                value[j] = ratio * value[i]
                order.append(j)
    missing = [name for name, idx in lay.rotation.items() if idx not in value]
    if missing:
        raise ParameterError(f"body {missing[0]} is connected to nothing that turns with the motor "
                             f"({dt.motor}): join it by a coupling or a mesh")
    rho = jnp.zeros(lay.n)
    for i, v in value.items():
        rho = rho.at[i].set(v)
    return rho


def fixed_axes(dt: Drivetrain) -> bool:
    """Whether every gear turns about a fixed axis: no carrier, no ring gear, no rotation held to the ground."""
    return (all(s.carrier is None for s in dt.supports) and not any(m.internal for m in dt.meshes)
            and all(c.b != GROUND for c in dt.couplings))


def arm(dt: Drivetrain, mesh: Mesh) -> str | None:
    """The carrier that turns the mesh's line of centres (the carrier of its planet), or None for fixed axes."""
    carriers = {s.carrier for s in dt.supports if s.carrier is not None and s.body in (mesh.pinion, mesh.gear)}
    if len(carriers) > 1:
        raise ParameterError(f"mesh {mesh.name}: its two gears ride on different carriers ({', '.join(sorted(carriers))}):"
                             " a mesh's line of centres turns with one carrier at most")
    return carriers.pop() if carriers else None


def _rigid_motion_by_solve(dt: Drivetrain, lay: Layout, by: str) -> jnp.ndarray:
    """rho with rho_motor = 1 from R rho_r = 0 over the rotations rho_r, the translations following them.

    A rigid motion deflects no spring: a body on a pin moves with the pin, u_b = r rho_c (-sin psi, cos psi, 0)
    (P maps the rotations to every coordinate), any other body does not translate. R holds a row per mesh
    (radii: G_j P; teeth: the Willis relation about its arm) and per coupling (equal rotations; the ground's: a
    held rotation); rows scaled to one size, R^T R solved with the motor's column moved to the right."""
    keep = np.array(sorted(set(lay.rotation.values())))
    P = jnp.zeros((lay.n, keep.size)).at[keep, np.arange(keep.size)].set(1.0)
    column = {int(i): k for k, i in enumerate(keep)}
    for s in dt.supports:
        if s.carrier is None:
            continue
        pin = -support_incidence(dt, s, lay)[:, lay.rotation[s.carrier]]  # the pin's displacement per unit turn
        rows = [lay.translation[(s.body, a)] for a in dt.body(s.body).axes]
        P = P.at[np.asarray(rows, dtype=int), column[lay.rotation[s.carrier]]].add(pin)
    rows = [jnp.asarray(coupling_incidence(c, lay)[keep]) for c in dt.couplings]
    if by == "radii":
        rows += list(mesh_gradients(dt, lay) @ P)
    else:
        for mesh in dt.meshes:
            r = np.zeros(lay.n)
            r[lay.rotation[mesh.pinion]] += mesh.pinion_teeth
            r[lay.rotation[mesh.gear]] += mesh.gear_arm_sign() * mesh.gear_teeth
            a = arm(dt, mesh)
            if a is not None:
                r[lay.rotation[a]] -= mesh.pinion_teeth + mesh.gear_arm_sign() * mesh.gear_teeth
            rows.append(jnp.asarray(r[keep]))
    R = jnp.stack(rows)
    R = R / jnp.maximum(jnp.abs(R).max(axis=1, keepdims=True), 1e-300)
    A = R.T @ R
    motor = column[lay.rotation[dt.motor]]
    rest = np.array([k for k in range(keep.size) if k != motor])
    solved = cholesky_solve(A[np.ix_(rest, rest)], -A[rest, motor])
    return P @ jnp.zeros(keep.size).at[motor].set(1.0).at[rest].set(solved)


def mesh_frequencies(dt: Drivetrain, rpm, lay: Layout | None = None) -> jnp.ndarray:
    """w_h = 2 pi z_p |rho_p - rho_a| N / 60 of each mesh (rad/s) at motor speed N (rev/min), rho through the
    teeth, a the mesh's arm (`arm`: the carrier of its planet; rho_a = 0 for fixed axes)."""
    lay = lay or Layout(dt)
    rho = rigid_mode(dt, lay, by="teeth")
    return jnp.stack([2.0 * jnp.pi * mesh.pinion_teeth * jnp.abs(relative_turn(dt, lay, mesh, rho)) * rpm / 60.0
                      for mesh in dt.meshes])


def relative_turn(dt: Drivetrain, lay: Layout, mesh: Mesh, rho):
    """rho_p - rho_a: the mesh's pinion's turn about its arm (`arm`; rho_a = 0 on fixed axes), per turn of the motor."""
    a = arm(dt, mesh)
    return rho[lay.rotation[mesh.pinion]] - (rho[lay.rotation[a]] if a is not None else 0.0)


def equivalent_masses(dt: Drivetrain, lay: Layout | None = None) -> jnp.ndarray:
    """m_e = I_p I_g / (I_p r_g^2 + I_g r_p^2) of each mesh (kg), with each gear body's own inertia."""
    out = []
    for mesh in dt.meshes:
        I_p, I_g = dt.body(mesh.pinion).inertia, dt.body(mesh.gear).inertia
        r_p, r_g = mesh.pinion_radius, mesh.gear_radius
        out.append(I_p * I_g / (I_p * r_g**2 + I_g * r_p**2))
    return jnp.stack(out) if out else jnp.zeros(0)


def mesh_damping(dt: Drivetrain, lay: Layout | None = None) -> jnp.ndarray:
    """c_m = 2 zeta sqrt(k_0 m_e) of each mesh (N s/m), or the value a mesh gives (`Mesh.damping_given`)."""
    if not dt.meshes:
        return jnp.zeros(0)
    zeta = jnp.stack([m.damping_ratio for m in dt.meshes])
    k0 = jnp.stack([m.stiffness for m in dt.meshes])
    from_ratio = 2.0 * zeta * jnp.sqrt(k0 * equivalent_masses(dt, lay))
    given = jnp.stack([m.damping for m in dt.meshes])
    return jnp.where(jnp.asarray([m.damping_given for m in dt.meshes]), given, from_ratio)
