"""Drivetrains as data (issue 25, first layer): the paper's transmission as a description equals the hand-written
assembly in both gears, any described train has the linear properties the equations promise, and mistakes in a
description are one line naming the component and its field."""

import numpy as np
import pytest
import scipy.linalg

from jaxgear.drivetrain import assembly as A
from jaxgear.drivetrain import from_dict, shipped
from jaxgear.models import twospeed as T
from jaxgear.params import ParameterError, Params

# twospeed.COORDINATES -> the description's coordinate, n the engaged stage (theta_s is slaved: merged with theta_p)
NAMES = {"theta_m": "motor.theta", "theta_h": "hub.theta", "theta_v": "vehicle.theta", "theta_p": "pinion_{n}.theta",
         "theta_g": "gear_{n}.theta", "theta_p0": "pinion_0.theta", "theta_g0": "gear_0.theta"}
for _b, _d in (("p", "pinion_{n}"), ("g", "gear_{n}"), ("p0", "pinion_0"), ("g0", "gear_0")):
    for _a in "xyz":
        NAMES[f"{_a}_{_b}"] = f"{_d}.{_a}"


def _paired(gear):
    dt = shipped("twospeed").engage(f"gear_{gear}")
    lay = A.Layout(dt)
    ours = [lay.coordinates.index(NAMES[c].format(n=gear)) for c in T.COORDINATES if c != "theta_s"]
    theirs = [i for i, c in enumerate(T.COORDINATES) if c != "theta_s"]
    return dt, lay, np.array(ours), np.array(theirs)


@pytest.mark.parametrize("gear", [1, 2])
def test_the_papers_transmission_as_a_description_is_the_hand_written_assembly(gear):
    dt, lay, ours, theirs = _paired(gear)
    assert lay.n == 19 and len(ours) == 19
    arrays = T.assemble(Params(), gear, 3000.0)
    K, C = T.linear_matrices(arrays.coupling_stiffness, arrays.coupling_damping, arrays.bearing_stiffness,
                             arrays.bearing_damping)
    K, C = np.asarray(K), np.asarray(C)
    assert not K[T.SLEEVE].any() and not K[:, T.SLEEVE].any()  # engaged: nothing acts on the slaved sleeve row
    tight = dict(rtol=1e-13, atol=0)
    np.testing.assert_allclose(np.asarray(A.mass_matrix(dt, lay))[ours], np.asarray(arrays.mass)[theirs], **tight)
    K_d, C_d = (np.asarray(x) for x in A.linear_matrices(dt, lay))
    np.testing.assert_allclose(K_d[np.ix_(ours, ours)], K[np.ix_(theirs, theirs)], **tight)
    np.testing.assert_allclose(C_d[np.ix_(ours, ours)], C[np.ix_(theirs, theirs)], **tight)
    np.testing.assert_allclose(np.asarray(A.mesh_gradients(dt, lay))[:, ours], np.asarray(arrays.G)[:, theirs],
                               rtol=1e-13, atol=1e-17)
    np.testing.assert_allclose(np.asarray(A.rigid_mode(dt, lay))[ours], np.asarray(arrays.rho)[theirs], **tight)
    np.testing.assert_allclose(np.asarray(A.mesh_damping(dt, lay)), np.asarray(arrays.mesh_damping), **tight)
    np.testing.assert_allclose(np.asarray(A.mesh_frequencies(dt, 3000.0, lay)), np.asarray(arrays.mesh_frequency),
                               **tight)


def _simple_matrices(dt):
    """K_tot and M by a second, deliberately plain reading of the description: loops over the components, numpy."""
    coords = []
    host = {b.name: b.name for b in dt.bodies}
    for lock in dt.locks:
        host[lock.b] = lock.a
    for b in dt.bodies:
        if host[b.name] == b.name:
            coords.append((b.name, "theta"))
        coords += [(b.name, a) for a in b.axes]
    at = {c: i for i, c in enumerate(coords)}
    rot = lambda name: at[(host[name], "theta")]  # noqa: E731
    n = len(coords)
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for b in dt.bodies:
        M[rot(b.name), rot(b.name)] += float(b.inertia)
        for a in b.axes:
            M[at[(b.name, a)], at[(b.name, a)]] = float(b.mass)
    for c in dt.couplings:
        i, j = rot(c.a), rot(c.b)
        k = float(c.stiffness)
        K[i, i] += k
        K[j, j] += k
        K[i, j] -= k
        K[j, i] -= k
    for s in dt.supports:
        for p, a in enumerate(dt.body(s.body).axes):
            for q, b in enumerate(dt.body(s.body).axes):
                K[at[(s.body, a)], at[(s.body, b)]] += float(np.asarray(s.stiffness)["xyz".index(a), "xyz".index(b)])
    for m in dt.meshes:
        g = np.zeros(n)
        cb = np.cos(float(m.helix_angle))
        g[rot(m.pinion)] += m.side * float(m.pinion_radius) * cb
        g[rot(m.gear)] += m.side * float(m.gear_radius) * cb
        phi, beta = float(m.pressure_angle), float(m.helix_angle)
        line = {"x": np.sin(phi) * cb, "y": m.side * np.cos(phi) * cb, "z": m.hand * np.sin(beta)}
        for a in dt.body(m.pinion).axes:
            g[at[(m.pinion, a)]] += line[a]
        for a in dt.body(m.gear).axes:
            g[at[(m.gear, a)]] -= line[a]
        K += float(m.stiffness) * np.outer(g, g)
    return M, K, coords


@pytest.mark.parametrize("gear", [1, 2])
def test_natural_frequencies_agree_with_an_independent_eigen_solve(gear):
    """scipy.linalg.eigh(K, M) of the plain reading against the assembly's: the same frequencies, one rigid mode."""
    dt, lay, _, _ = _paired(gear)
    M0, K0, coords = _simple_matrices(dt)
    assert [f"{b}.{a}" for b, a in coords] == lay.coordinates
    K_L, _ = A.linear_matrices(dt, lay)
    G = np.asarray(A.mesh_gradients(dt, lay))
    k0 = np.array([float(m.stiffness) for m in dt.meshes])
    K1 = np.asarray(K_L) + G.T @ (k0[:, None] * G)
    M1 = np.diag(np.asarray(A.mass_matrix(dt, lay)))
    w0 = scipy.linalg.eigh(K0, M0, eigvals_only=True)
    w1 = scipy.linalg.eigh(K1, M1, eigvals_only=True)
    np.testing.assert_allclose(w1[1:], w0[1:], rtol=1e-9)
    assert abs(w0[0]) < 1e-6 * w0[1] and abs(w1[0]) < 1e-6 * w1[1]  # the rigid mode
    rho = np.asarray(A.rigid_mode(dt, lay))
    assert np.abs(K1 @ rho).max() < 1e-9 * np.abs(K1).max()  # rho spans it: K_L rho = 0 and G rho = 0


PAIR = {"name": "pair", "motor": "pinion", "load": "wheel",
        "body": [{"name": "pinion", "inertia": 1e-4, "mass": 1.0, "axes": "xy"},
                 {"name": "wheel", "inertia": 1e-3, "mass": 2.0, "axes": "xy"}],
        "support": [{"name": "bp", "body": "pinion", "stiffness": [1e8, 2e8], "damping": 100.0}],
        "mesh": [{"name": "m", "pinion": "pinion", "gear": "wheel", "teeth": [20, 40], "radii": ["20 mm", "40 mm"],
                  "pressure_angle": "20deg", "stiffness": 3e8}]}


def _with(table, k, **changes):
    import copy

    d = copy.deepcopy(PAIR)
    if table is None:
        d.update(changes)
    else:
        d[table][k].update(changes)
    return d


@pytest.mark.parametrize("data, said", [
    (_with("mesh", 0, gear="whee"), "mesh 'm': gear = 'whee' is not a body (did you mean 'wheel'?)"),
    (_with("mesh", 0, gear="pinion"), "mesh 'm': pinion and gear are both pinion"),
    (_with("mesh", 0, stiffness=-1.0), "mesh 'm': stiffness = -1 N/m is not allowed: must be > 0"),
    (_with("mesh", 0, teeth=[20, 41.5]), "mesh 'm': teeth = [20, 41.5] must be two whole numbers"),
    (_with("mesh", 0, teeth=[20, 60]), "the radii give a ratio 2 that the teeth 60/20 = 3 do not"),
    (_with("mesh", 0, pressure_angle="20 mm"), "mesh 'm': pressure_angle = '20 mm': 'mm' is not a unit of rad"),
    (_with("mesh", 0, side=0), "mesh 'm': side = 0 is not allowed: must be 1 or -1"),
    (_with("body", 1, name="pinion"), "the name is already a body's"),
    (_with("body", 0, axes="xq"), "body 'pinion': axes = 'xq' is not allowed"),
    (_with("body", 0, inertia=0.0), "body 'pinion': inertia = 0 kg m^2 is not allowed: must be > 0"),
    (_with("body", 0, inerta=1.0), "body 'pinion': unknown field 'inerta' (did you mean 'inertia'?)"),
    (_with("support", 0, stiffness=[1e8, -2e8]), "support 'bp': stiffness has a negative direction"),
    (_with(None, 0, load="wheels"), "load = 'wheels' is not a body (did you mean 'wheel'?)"),
    ({**PAIR, "body": PAIR["body"] + [{"name": "loose", "inertia": 1.0}]}, "body 'loose' is connected to nothing"),
])
def test_a_mistake_in_a_description_is_one_line_naming_the_component_and_field(data, said):
    with pytest.raises(ParameterError) as err:
        from_dict(data)
    assert said in str(err.value) and "\n" not in str(err.value)


def test_a_support_matrix_is_per_axis_or_full_and_lands_on_the_bodys_axes():
    dt = from_dict(PAIR)
    lay = A.Layout(dt)
    K, C = (np.asarray(x) for x in A.linear_matrices(dt, lay))
    x, y = lay.coordinates.index("pinion.x"), lay.coordinates.index("pinion.y")
    assert (K[x, x], K[y, y], K[x, y]) == (1e8, 2e8, 0.0) and C[x, x] == C[y, y] == 100.0
    full = from_dict(_with("support", 0, stiffness=[[1e8, 3e7, 0], [3e7, 2e8, 0], [0, 0, 5e7]]))
    K2 = np.asarray(A.linear_matrices(full)[0])
    assert K2[x, y] == K2[y, x] == 3e7  # z is not an axis of the pinion: its 5e7 has nowhere to go


@pytest.mark.parametrize("gear", [1, 2])
def test_the_described_transmission_has_the_hand_written_vector_field_and_equilibrium(gear):
    """At random states (deflections of a few backlashes, rates of a few m/s), both gears, at two instants."""
    import jax

    from jaxgear.drivetrain import dynamics

    dt, lay, ours, theirs = _paired(gear)
    p = Params()
    a_t = T.assemble(p, gear, 4246.0)
    a_d = dynamics.assemble(dt, 4246.0, p.motor_torque)
    n_t, n_d = T.N_DOF, lay.n
    pinion = lay.coordinates.index(f"pinion_{gear}.theta")
    rng = np.random.default_rng(gear)
    for k in range(4):
        q = rng.normal(size=n_d) * np.where(["theta" in c for c in lay.coordinates], 2e-3, 1e-4)
        v = rng.normal(size=n_d) * 3.0
        y_d = np.concatenate([q, v])
        y_t = np.zeros(2 * n_t)
        for half in (0, 1):
            y_t[half * n_t + theirs] = y_d[half * n_d + ours]
            y_t[half * n_t + T.SLEEVE] = y_d[half * n_d + pinion]
        t = 1.234e-3 * k
        f_t = np.asarray(jax.jit(T.vector_field)(t, y_t, a_t))
        f_d = np.asarray(jax.jit(dynamics.vector_field)(t, y_d, a_d))
        for half in (0, 1):
            got, want = f_d[half * n_d + ours], f_t[half * n_t + theirs]
            assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
    y_t = np.asarray(T.static_equilibrium(a_t))
    y_d = np.asarray(dynamics.static_equilibrium(a_d))
    np.testing.assert_allclose(y_d[:n_d][ours], y_t[:n_t][theirs], rtol=1e-10, atol=1e-12 * np.abs(y_t).max())
    x_t = np.asarray(a_t.G) @ y_t[:n_t]
    x_d = np.asarray(a_d.G) @ y_d[:n_d]
    np.testing.assert_allclose(x_d, x_t, rtol=1e-12)  # the static mesh deflections, m
