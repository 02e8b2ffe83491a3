"""The linearised model against an independent numpy assembly of M and K (the
specification, Secs. S2, S5 and S7 check 3; docs/model.md)."""

import jax
import numpy as np
import pytest
import scipy.linalg as sl

import jaxgear as jg
from jaxgear.models import twospeed

# specification S5 (docs/model.md), Hz (engaged, k_b = 3.5e7 N/m, mean mesh stiffness, teeth in contact).
MODEL_FREQUENCIES = {
    1: [6.46, 27.52, 179.04, 266.04, 336.87, 336.87, 392.72, 565.57, 565.57, 624.39, 895.87,
        1632.31, 1632.31, 1739.34, 1739.34, 6982.70, 8254.18, 79756.9],
    2: [15.05, 60.39, 146.72, 288.76, 336.87, 336.87, 439.19, 604.26, 604.26, 769.10, 1649.69,
        1739.34, 1739.34, 2425.40, 2425.40, 9068.40, 14424.34, 126046.2],
}  # fmt: skip


def numpy_assembly(gear):
    """M and K from Tables 1-2 and the specification's Sec. S2, written out by hand (19 coordinates, no theta_s)."""
    d = np.radians
    I = dict(m=0.04, s=0.0113, h=1.398, v=135.120)
    Ip, Ig, rp, rg = {1: (7.619e-5, 0.006, 0.0214, 0.0658), 2: (0.009, 8.711e-5, 0.0861, 0.0340)}[gear]
    Ip0, Ig0, rp0, rg0 = 1.372e-4, 0.036, 0.0306, 0.0960
    beta, phi, beta0, phi0 = d(21.25), d(18.5), d(16.65), d(16.5)
    k0 = {1: 4.676e8, 2: 5.256e8}[gear]
    k00, kb = 6.623e8, 3.5e7
    mass = lambda inertia, r: 2 * inertia / r**2  # noqa: E731
    # coordinates: m, h, v, p, xp, yp, zp, g, xg, yg, zg, p0, xp0.., g0, xg0..
    names = ["m", "h", "v", "p", "xp", "yp", "zp", "g", "xg", "yg", "zg", "p0", "xp0", "yp0", "zp0", "g0", "xg0", "yg0", "zg0"]
    ix = {n: i for i, n in enumerate(names)}
    M = np.zeros(19)
    M[ix["m"]], M[ix["h"]], M[ix["v"]] = I["m"], I["h"], I["v"]
    M[ix["p"]], M[ix["g"]], M[ix["p0"]], M[ix["g0"]] = Ip + I["s"], Ig, Ip0, Ig0
    for b, (inertia, r) in {"p": (Ip, rp), "g": (Ig, rg), "p0": (Ip0, rp0), "g0": (Ig0, rg0)}.items():
        for ax in "xyz":
            M[ix[ax + b]] = mass(inertia, r)
    K = np.zeros((19, 19))

    def spring(i, j, k):
        K[i, i] += k
        K[j, j] += k
        K[i, j] -= k
        K[j, i] -= k

    spring(ix["m"], ix["p"], 1.0e4 + 1920.8)
    spring(ix["g"], ix["p0"], 3.3134e7)
    spring(ix["g0"], ix["h"], 3.0e4)
    spring(ix["h"], ix["v"], 1.36e4)
    for b in ("p", "g", "p0", "g0"):
        for ax in "xyz":
            K[ix[ax + b], ix[ax + b]] += kb
    n = np.array([np.sin(phi) * np.cos(beta), np.cos(phi) * np.cos(beta), np.sin(beta)])
    n0 = np.array([np.sin(phi0) * np.cos(beta0), -np.cos(phi0) * np.cos(beta0), np.sin(beta0)])
    G = np.zeros(19)
    G[ix["p"]], G[ix["g"]] = rp * np.cos(beta), rg * np.cos(beta)
    G[[ix["xp"], ix["yp"], ix["zp"]]], G[[ix["xg"], ix["yg"], ix["zg"]]] = n, -n
    G0 = np.zeros(19)
    G0[ix["p0"]], G0[ix["g0"]] = -rp0 * np.cos(beta0), -rg0 * np.cos(beta0)
    G0[[ix["xp0"], ix["yp0"], ix["zp0"]]], G0[[ix["xg0"], ix["yg0"], ix["zg0"]]] = n0, -n0
    K += k0 * np.outer(G, G) + k00 * np.outer(G0, G0)
    return M, K


def linear_params():
    zero = dict(motor_shaft_damping=0.0, motor_damping=0.0, intermediate_shaft_damping=0.0, half_shaft_damping=0.0,
                differential_damping=0.0, tyre_damping=0.0, bearing_damping=0.0, mesh_damping_ratio=0.0)
    return jg.Params(tvms_ratio=np.inf, ste_amplitude=0.0, **zero)


def frequencies(K, M):
    w2 = sl.eigh(K, np.diag(M), eigvals_only=True)
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)


@pytest.mark.parametrize("gear", [1, 2])
def test_jacobian_eigenfrequencies_match_independent_assembly(gear):
    m = twospeed.assemble(linear_params(), gear, 3000.0)
    y = twospeed.static_equilibrium(m)
    # Backlash only offsets the equilibrium: with both meshes loaded (x > s, f' = 1) the
    # Jacobian is the linear system's.
    A = np.asarray(jax.jacfwd(twospeed.vector_field, argnums=1)(0.0, y, m))
    keep = [i for i in range(20) if i != twospeed.SLEEVE]
    M = np.asarray(m.mass)[keep]
    K_jax = -M[:, None] * A[20:, :20][np.ix_(keep, keep)]
    np.testing.assert_allclose(A[20:, 20:], 0.0, atol=1e-9)  # undamped
    np.testing.assert_allclose(A[:20, 20:][np.ix_(keep, keep)], np.eye(19))
    M_np, K_np = numpy_assembly(gear)
    np.testing.assert_allclose(M, M_np, rtol=1e-14)
    np.testing.assert_allclose(K_jax, K_jax.T, rtol=1e-12, atol=1e-6)
    f_jax, f_np = frequencies(0.5 * (K_jax + K_jax.T), M), frequencies(K_np, M_np)
    assert f_jax[0] < 1e-3 and f_np[0] < 1e-3  # the rigid-body mode
    np.testing.assert_allclose(f_jax[1:], f_np[1:], rtol=1e-8)
    np.testing.assert_allclose(f_jax[1:], MODEL_FREQUENCIES[gear], rtol=6e-6, atol=0.006)


@pytest.mark.parametrize("gear", [1, 2])
def test_bearing_modes_orthogonal_to_the_line_of_action(gear):
    p = jg.Params()
    m = twospeed.assemble(p, gear, 3000.0)
    M = np.asarray(m.mass)
    keep = [i for i in range(20) if i != twospeed.SLEEVE]
    f = frequencies(np.asarray(twospeed.stiffness_matrix(m))[np.ix_(keep, keep)], M[keep])
    for mass in (M[5], M[9], M[13], M[17]):
        fb = np.sqrt(p.bearing_stiffness / mass) / (2 * np.pi)
        assert np.sum(np.isclose(f, fb, rtol=1e-9)) == 2  # the two directions orthogonal to n_j


def test_slaved_sleeve_follows_the_pinion():
    m = twospeed.assemble(jg.Params(), 2, 5000.0)
    y = twospeed.static_equilibrium(m) + 1e-4 * np.random.default_rng(0).standard_normal(40)
    dy = np.asarray(twospeed.vector_field(1e-3, y, m))
    assert dy[1] == y[24] and dy[21] == dy[24]
