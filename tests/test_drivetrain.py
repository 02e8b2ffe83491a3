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
        "support": [{"name": "bp", "body": "pinion", "stiffness": [1e8, 2e8], "damping": 100.0},
                    {"name": "bw", "body": "wheel", "stiffness": 1e8}],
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


# --- drivetrains generated at random: what the equations promise for any train ------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def drivetrains(draw, damped=True, excited=True):
    """A reducer of 1-3 stages between a motor and a load body: random teeth, radii (one module per mesh),
    angles, sides, hands, axes, supports (isotropic, per axis or a full SPD matrix), stiffnesses, backlash."""
    stages = draw(st.integers(1, 3))
    rnd = lambda lo, hi: draw(st.floats(lo, hi))  # noqa: E731
    loguni = lambda lo, hi: float(10 ** draw(st.floats(np.log10(lo), np.log10(hi))))  # noqa: E731
    axes = st.sampled_from(["", "x", "y", "z", "xy", "yz", "xz", "xyz"])
    bodies = [{"name": "motor", "inertia": loguni(1e-3, 1e-1)}]
    couplings, supports, meshes = [], [], []
    previous = "motor"
    for k in range(stages):
        p, g = f"p{k}", f"g{k}"
        zp, zg = draw(st.integers(12, 40)), draw(st.integers(12, 90))
        module = rnd(1e-3, 4e-3)
        for name, z in ((p, zp), (g, zg)):
            ax = draw(axes)
            inertia = loguni(1e-5, 1e-2)
            bodies.append({"name": name, "inertia": inertia, "axes": ax, "mass": "disc"})
            if ax:
                kind = draw(st.sampled_from(["iso", "axes", "full"]))
                if kind == "iso":
                    stiff = loguni(1e6, 1e9)
                elif kind == "axes":
                    stiff = [loguni(1e6, 1e9) for _ in ax]
                else:
                    A = np.array([[rnd(-1, 1) for _ in range(3)] for _ in range(3)])
                    stiff = (loguni(1e6, 1e9) * (A @ A.T + 0.1 * np.eye(3))).tolist()
                supports.append({"name": f"b_{name}", "body": name, "stiffness": stiff,
                                 "damping": rnd(10, 1000) if damped else 0.0})
        couplings.append({"name": f"shaft{k}", "between": [previous, p], "stiffness": loguni(1e3, 1e7),
                          "damping": rnd(0.1, 10) if damped else 0.0})
        meshes.append({"name": f"m{k}", "pinion": p, "gear": g, "teeth": [zp, zg],
                       "radii": [module * zp / 2, module * zg / 2], "pressure_angle": rnd(0.25, 0.45),
                       "helix_angle": rnd(0.0, 0.5), "side": draw(st.sampled_from([1, -1])),
                       "hand": draw(st.sampled_from([1, -1])), "stiffness": loguni(1e8, 1e9),
                       "damping_ratio": rnd(0.01, 0.1) if damped else 0.0, "backlash": loguni(1e-5, 1e-4),
                       "tvms_ratio": rnd(3, 20) if excited else float("inf"),
                       "ste_amplitude": loguni(1e-6, 3e-5) if excited else 0.0})
        previous = g
    bodies.append({"name": "load", "inertia": loguni(0.1, 100)})
    couplings.append({"name": "output", "between": [previous, "load"], "stiffness": loguni(1e3, 1e5),
                      "damping": rnd(0.1, 10) if damped else 0.0})
    return from_dict({"name": "generated", "motor": "motor", "load": "load", "body": bodies, "coupling": couplings,
                      "support": supports, "mesh": meshes}), draw(st.floats(-300.0, 300.0)), draw(st.integers(0, 2**31))


def _random_state(dt, lay, seed, scale=3.0):
    rng = np.random.default_rng(seed)
    s = float(np.max([float(m.backlash) for m in dt.meshes]))
    q = rng.normal(size=lay.n) * scale * s * np.where(["theta" in c for c in lay.coordinates], 30.0, 1.0)
    return np.concatenate([q, rng.normal(size=lay.n)])


@settings(max_examples=8)
@given(drivetrains())
def test_generated_trains_agree_with_an_independent_eigen_solve_and_have_one_rigid_mode(case):
    dt, _, _ = case
    lay = A.Layout(dt)
    M0, K0, coords = _simple_matrices(dt)
    K_L, _ = A.linear_matrices(dt, lay)
    G = np.asarray(A.mesh_gradients(dt, lay))
    k0 = np.array([float(m.stiffness) for m in dt.meshes])
    K1 = np.asarray(K_L) + G.T @ (k0[:, None] * G)
    w0 = scipy.linalg.eigh(K0, M0, eigvals_only=True)
    w1 = scipy.linalg.eigh(K1, np.diag(np.asarray(A.mass_matrix(dt, lay))), eigvals_only=True)
    np.testing.assert_allclose(w1[1:], w0[1:], rtol=1e-8)
    assert abs(w1[0]) < 1e-7 * w1[1] and w1[1] > 0  # one rigid mode, the rest positive
    rho = np.asarray(A.rigid_mode(dt, lay))
    assert rho[lay.rotation["motor"]] == 1.0
    assert np.abs(K1 @ rho).max() <= 1e-9 * np.abs(K1).max() * np.abs(rho).max()
    assert np.abs(G @ rho).max() <= 1e-12 * np.abs(G).max() * np.abs(rho).max()


@settings(max_examples=8)
@given(drivetrains())
def test_newtons_third_law_holds_at_every_mesh(case):
    """The mesh force on the pinion is -F n and on the gear +F n, component by component on the axes they have;
    its torques are -F side r cos(beta) on each: no net work in the rigid rotation (G . rho = 0)."""
    dt, _, _ = case
    lay = A.Layout(dt)
    G = np.asarray(A.mesh_gradients(dt, lay))
    for j, m in enumerate(dt.meshes):
        n = np.asarray(m.line_of_action())
        assert abs(np.linalg.norm(n) - 1.0) < 1e-14
        Q = -1.0 * G[j]  # the generalised force of a unit mesh force
        for body, sign in ((m.pinion, -1.0), (m.gear, 1.0)):
            for a in dt.body(body).axes:
                assert Q[lay.translation[(body, a)]] == pytest.approx(sign * n["xyz".index(a)], abs=1e-15)
        cb = np.cos(float(m.helix_angle))
        assert Q[lay.rotation[m.pinion]] == pytest.approx(-m.side * float(m.pinion_radius) * cb, rel=1e-14)
        assert Q[lay.rotation[m.gear]] == pytest.approx(-m.side * float(m.gear_radius) * cb, rel=1e-14)


def _dH_dt(t, y, a):
    import jax

    from jaxgear.drivetrain import dynamics

    f = dynamics.vector_field(t, y, a)
    return float(jax.jvp(lambda tt, yy: dynamics.energy(tt, yy, a), (t, y), (1.0, f))[1])


@settings(max_examples=8)
@given(drivetrains(damped=False, excited=False))
def test_energy_is_conserved_without_damping_and_excitation_through_contact_loss(case):
    """dH/dt = 0 at random states, teeth in the gap, on the drive flank or the back flank (impacts conserve H)."""
    from jaxgear.drivetrain import dynamics

    dt, T_m, seed = case
    lay = A.Layout(dt)
    a = dynamics.assemble(dt, 3000.0, T_m)
    y = _random_state(dt, lay, seed)
    n = lay.n
    q, v = y[:n], y[n:]
    f = np.asarray(dynamics.vector_field(0.0, y, a))
    scale = np.abs(v * np.asarray(a.mass) * f[n:]).sum() + abs(float(np.asarray(a.external_force) @ v)) + 1e-30
    assert abs(_dH_dt(0.0, y, a)) <= 1e-9 * scale


@settings(max_examples=8)
@given(drivetrains())
def test_power_balances_with_damping_and_excitation(case):
    """dH/dt along the motion equals the parametric work less the dissipation (`dynamics.power`)."""
    from jaxgear.drivetrain import dynamics

    dt, T_m, seed = case
    lay = A.Layout(dt)
    a = dynamics.assemble(dt, 2500.0, T_m)
    y = _random_state(dt, lay, seed)
    t = 1e-3 * (seed % 97)
    got, want = _dH_dt(t, y, a), float(dynamics.power(t, y, a))
    n = lay.n
    f = np.asarray(dynamics.vector_field(t, y, a))
    scale = np.abs(y[n:] * np.asarray(a.mass) * f[n:]).sum() + abs(want) + 1e-30
    assert abs(got - want) <= 1e-9 * scale


@settings(max_examples=8)
@given(drivetrains(excited=False))
def test_the_static_equilibrium_is_one_and_has_no_rigid_component(case):
    """With constant stiffness and STE, y* is at rest (qddot = 0, teeth on the loaded flank) and rho . q* = 0."""
    from jaxgear.drivetrain import dynamics

    dt, T_m, _ = case
    if abs(T_m) < 1.0:
        T_m = 100.0
    lay = A.Layout(dt)
    a = dynamics.assemble(dt, 3000.0, T_m)
    y = np.asarray(dynamics.static_equilibrium(a))
    n = lay.n
    acc = np.asarray(dynamics.vector_field(0.0, y, a))[n:]
    force_scale = np.abs(np.asarray(a.external_force)).max() + np.abs(np.asarray(a.stiffness) @ y[:n]).max()
    assert np.abs(np.asarray(a.mass) * acc).max() <= 1e-8 * force_scale
    x = np.asarray(a.G) @ y[:n]
    flank = np.array([m.side * np.sign(float(a.rho[lay.rotation[m.pinion]])) for m in dt.meshes])
    assert np.all(np.sign(T_m) * flank * x > np.asarray(a.backlash))  # in contact on the flank the torque loads
    rho = np.asarray(a.rho)
    assert abs(rho @ y[:n]) <= 1e-10 * np.linalg.norm(rho) * np.linalg.norm(y[:n])


def test_the_spur_pair_on_rigid_bearings_is_kahraman_and_singhs_pair():
    """One law: the shipped spur pair with its bearings made rigid (no translations) gives, at random states and
    times, the gear_pair model's x'' for x = x_m / s, tau = omega_n t, zeta, kappa_1 = 1/R, F_m = T_m/(r_p k_0 s),
    the STE's F_a = E / s at Omega = w_h / omega_n."""
    import tomllib

    from jaxgear.drivetrain import GEARBOXES, dynamics
    from jaxgear.models import gear_pair as GP

    data = tomllib.loads((GEARBOXES / "spur_pair.toml").read_text())
    on_bearings = from_dict(data)
    assert [c for c in A.Layout(on_bearings).coordinates] == ["pinion.theta", "pinion.x", "pinion.y", "wheel.theta",
                                                             "wheel.x", "wheel.y"]
    for body in data["body"]:
        body["axes"] = ""
    data["support"] = []
    dt = from_dict(data)
    (m,) = dt.meshes
    T_m, rpm = 120.0, 4000.0
    a = dynamics.assemble(dt, rpm, T_m)
    k0, s, r_p = float(m.stiffness), float(m.backlash), float(m.pinion_radius)
    m_e = float(A.equivalent_masses(dt)[0])
    w_n = np.sqrt(k0 / m_e)
    w_h = float(a.mesh_frequency[0])
    E = float(m.ste_amplitude)
    pair = GP.assemble(GP.GearPairParams(damping_ratio=float(m.damping_ratio), mean_force=T_m / (r_p * k0 * s),
                                         force_amplitude=E / s, frequency=w_h / w_n,
                                         stiffness_variation=[[1.0 / float(m.tvms_ratio)]], excitation="ste"))
    G = np.asarray(a.G)[0]
    rng = np.random.default_rng(7)
    for _ in range(6):
        t = rng.uniform(0.0, 1e-2)
        y = np.concatenate([rng.normal(size=2) * 3 * s / r_p, rng.normal(size=2) * 2.0])
        e = E * np.cos(w_h * t)
        edot, eddot = -E * w_h * np.sin(w_h * t), -E * w_h**2 * np.cos(w_h * t)
        x, xdot = G @ y[:2] - e, G @ y[2:] - edot
        xddot = G @ np.asarray(dynamics.vector_field(t, y, a))[2:] - eddot
        want = np.asarray(GP.vector_field(w_n * t, np.array([x / s, xdot / (s * w_n)]), pair))[1]
        assert xddot / (s * w_n**2) == pytest.approx(float(want), rel=1e-9, abs=1e-9 * (abs(x) / s + 1))


@pytest.mark.parametrize("change, said", [
    (lambda d: d["support"].clear(), "has no stiffness: give its support a stiffness along x, or drop x from its "
                                     "axes (the train has 4 free motion(s) beside its rigid rotation)"),
    (lambda d: d["support"][0].update(stiffness=[1e8, 0.0]), "pinion.y has no stiffness"),
    (lambda d: (d["body"][1].update(axes="xyz"), d["support"][1].update(stiffness=[1e8, 1e8, 0.0])),
     "wheel.z has no stiffness: give its support a stiffness along z, or drop z"),
])
def test_a_degree_of_freedom_without_stiffness_is_named_with_its_mend(change, said):
    import copy

    d = copy.deepcopy(PAIR)
    from_dict(d)  # sound as given
    change(d)
    with pytest.raises(ParameterError) as err:
        from_dict(d)
    assert said in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("gear", [1, 2])
def test_the_described_transmissions_natural_frequencies_are_the_specifications(gear):
    """`modes.natural_frequencies` of the shipped description against the specification's S5 list (Hz)."""
    from test_linear import MODEL_FREQUENCIES

    from jaxgear.drivetrain import modes

    got = [m["frequency_hz"] for m in modes.natural_frequencies(shipped("twospeed").engage(f"gear_{gear}"))]
    np.testing.assert_allclose(got, MODEL_FREQUENCIES[gear], rtol=1e-3, atol=0.01)


def test_the_three_stage_reducer_turns_at_its_tooth_ratio_and_its_resonance_speeds_are_the_crossings():
    from jaxgear.drivetrain import dynamics, modes

    dt = shipped("three_stage")
    lay = A.Layout(dt)
    rho = np.asarray(A.rigid_mode(dt, lay, by="teeth"))
    assert rho[lay.rotation["machine"]] == pytest.approx(-(20 / 60) * (25 / 70) * (28 / 70), rel=1e-14)
    a = dynamics.assemble(dt, 1500.0, 80.0)
    y = np.asarray(dynamics.static_equilibrium(a))
    x = np.asarray(a.G) @ y[:lay.n]
    assert np.all(np.asarray(a.flank) * x > np.asarray(a.backlash))  # every mesh pressed on its loaded flank
    assert list(np.asarray(a.flank)) == [1.0, 1.0, 1.0]  # sides +1, -1, +1 under rho_p = 1, < 0, > 0
    freqs = modes.natural_frequencies(dt)
    assert len(freqs) == lay.n - 1 and all(f["frequency_hz"] > 0 for f in freqs)
    assert all(abs(sum(s for _, s in f["bodies"])) <= 1.0 + 1e-12 for f in freqs)
    found = modes.resonance_speeds(dt, (500.0, 3000.0), orders=(1, 2))
    want = 0
    distinct = [f for k, f in enumerate(freqs)  # a degenerate pair (x and y alike) is one resonance, listed once
                if k == 0 or f["frequency_hz"] - freqs[k - 1]["frequency_hz"] > 1e-9 * f["frequency_hz"]]
    assert len(distinct) < len(freqs)
    for f in distinct:
        for m in dt.meshes:
            per_rpm = m.pinion_teeth * abs(rho[lay.rotation[m.pinion]]) / 60.0
            want += sum(500.0 <= f["frequency_hz"] / (h * per_rpm) <= 3000.0 for h in (1, 2))
    assert len(found) == want > 0
    for r in found:
        m = next(x for x in dt.meshes if x.name == r["mesh"])
        excitation_hz = r["order"] * m.pinion_teeth * abs(rho[lay.rotation[m.pinion]]) * r["rpm"] / 60.0
        assert excitation_hz == pytest.approx(r["frequency_hz"], rel=1e-12) and 500.0 <= r["rpm"] <= 3000.0
    assert [r["rpm"] for r in found] == sorted(r["rpm"] for r in found)


def _planetary(damped=True, excited=True):
    """The shipped planetary stage, its damping and excitation kept or set to zero."""
    import tomllib

    from jaxgear.drivetrain import GEARBOXES

    data = tomllib.loads((GEARBOXES / "planetary.toml").read_text())
    for table in ("coupling", "support", "mesh"):
        for entry in data[table]:
            if not damped:
                entry.pop("damping", None)
                entry.pop("damping_ratio", None)
            if not excited and table == "mesh":
                entry.update(tvms_ratio=float("inf"), ste_amplitude=0.0)
    return from_dict(data)


@pytest.mark.parametrize("seed", [3, 11])
def test_a_planetary_stage_keeps_newtons_third_law_conserves_energy_and_balances_power(seed):
    """The planetary stage's ring meshes (internal teeth) and pins (bearings to the carrier) under the same laws as
    any train: Q = -F G with -F n on the planet, +F n on the ring and the ring's torque of the planet's sense;
    dH/dt = 0 without damping and excitation at states across the gap; dH/dt = the power with both."""
    from jaxgear.drivetrain import dynamics

    dt = _planetary(damped=False, excited=False)
    lay = A.Layout(dt)
    G = np.asarray(A.mesh_gradients(dt, lay))
    for j, m in enumerate(dt.meshes):
        n = np.asarray(m.line_of_action())
        Q = -G[j]
        for body, sign in ((m.pinion, -1.0), (m.gear, 1.0)):
            for a in dt.body(body).axes:
                assert Q[lay.translation[(body, a)]] == pytest.approx(sign * n["xyz".index(a)], abs=1e-15)
        assert Q[lay.rotation[m.gear]] == pytest.approx((1.0 if m.internal else -1.0) * m.side * float(m.gear_radius),
                                                        rel=1e-14)
    a = dynamics.assemble(dt, 3000.0, 100.0)
    y = _random_state(dt, lay, seed)
    f = np.asarray(dynamics.vector_field(0.0, y, a))
    n = lay.n
    scale = np.abs(y[n:] * np.asarray(a.mass) * f[n:]).sum() + abs(float(np.asarray(a.external_force) @ y[n:]))
    assert abs(_dH_dt(0.0, y, a)) <= 1e-9 * scale
    dt = _planetary()
    a = dynamics.assemble(dt, 2500.0, 100.0)
    t = 1e-3 * seed
    got, want = _dH_dt(t, y, a), float(dynamics.power(t, y, a))
    f = np.asarray(dynamics.vector_field(t, y, a))
    scale = np.abs(y[n:] * np.asarray(a.mass) * f[n:]).sum() + abs(want)
    assert abs(got - want) <= 1e-9 * scale
