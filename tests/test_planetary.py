"""A planetary stage described as data: Lin and Parker's (1999) stiffness matrix and structure of modes.

The shipped `planetary.toml` (sun input, ring held, carrier output) with 3, 4 or 5 equally spaced planets:

* its linearised eigenvalues equal those of Lin and Parker's own matrices, built here from their mesh and
  bearing deflections in (x, y, u = r theta) coordinates (J. Vib. Acoust. 121:316-321, eqs. of the model
  without gyroscopic terms), an independent reading of the geometry;
* its modes fall into their three families: rotational (central members do not translate, every planet
  moves alike: 6 modes of multiplicity 1, the rigid rotation one of them), translational (central members
  do not rotate: 6 pairs of multiplicity 2) and planet modes (central members at rest: 3 frequencies of
  multiplicity N - 3);
* its rigid rotation is the train's tooth kinematics (carrier at z_s / (z_s + z_r), planets at
  -z_s (1 - that) / z_p + that), its mesh frequency z_s |w_s - w_c|, and the static load is shared equally.
"""

import functools
import math
import tomllib

import numpy as np
import pytest
import scipy.linalg

from jaxgear.drivetrain import GEARBOXES, assembly, dynamics, from_dict
from jaxgear.params import ParameterError

Z_SUN, Z_PLANET, Z_RING = 28, 26, 80


def _description(planets: int) -> dict:
    """The shipped stage's tables with `planets` equally spaced planets in place of its four."""
    data = tomllib.loads((GEARBOXES / "planetary.toml").read_text())
    one = {t: next(e for e in data[t] if "1" in e["name"]) for t in ("body", "support", "mesh")}
    data["body"] = [b for b in data["body"] if not b["name"].startswith("planet_")]
    data["support"] = [s for s in data["support"] if not s["name"].startswith("pin_")]
    sun_mesh = next(m for m in data["mesh"] if m["name"] == "sun_1")
    ring_mesh = next(m for m in data["mesh"] if m["name"] == "ring_1")
    data["mesh"] = []
    for n in range(1, planets + 1):
        psi = 360.0 * (n - 1) / planets
        data["body"].append(dict(one["body"], name=f"planet_{n}"))
        data["support"].append(dict(one["support"], name=f"pin_{n}", body=f"planet_{n}", angle=f"{psi}deg"))
        data["mesh"].append(dict(sun_mesh, name=f"sun_{n}", gear=f"planet_{n}", angle=f"{psi}deg"))
        data["mesh"].append(dict(ring_mesh, name=f"ring_{n}", pinion=f"planet_{n}", angle=f"{psi + 180.0}deg"))
    return data


@functools.cache
def _stage(planets: int):
    return from_dict(_description(planets))


def _ours(dt):
    """(K, M) of the assembly with every mesh in contact at its mean stiffness, and the layout."""
    lay = assembly.Layout(dt)
    K, _ = assembly.linear_matrices(dt, lay)
    G = np.asarray(assembly.mesh_gradients(dt, lay))
    k0 = np.array([float(m.stiffness) for m in dt.meshes])
    return np.asarray(K) + G.T @ (k0[:, None] * G), np.diag(np.asarray(assembly.mass_matrix(dt, lay))), lay


def _lin_parker(dt, planets: int):
    """Lin and Parker's K and M in their coordinates: (x, y, u) of carrier, ring, sun, then (zeta, eta, u) of each
    planet in its own radial and tangential directions; u = r theta (r the base radius, the pin radius for the
    carrier). Their deflections: delta_sn = -x_s sin(psi_sn) + y_s cos(psi_sn) - zeta_n sin(a) - eta_n cos(a) + u_s
    + u_n, psi_sn = psi_n - a; delta_rn = -x_r sin(psi_rn) + y_r cos(psi_rn) + zeta_n sin(a) - eta_n cos(a) + u_r - u_n,
    psi_rn = psi_n + a; the pin's delta = (x_c cos psi_n + y_c sin psi_n - zeta_n, -x_c sin psi_n + y_c cos psi_n
    - eta_n + u_c)."""
    body = {b.name: b for b in dt.bodies}
    sun_mesh = next(m for m in dt.meshes if m.name == "sun_1")
    ring_mesh = next(m for m in dt.meshes if m.name == "ring_1")
    pin = next(s for s in dt.supports if s.name == "pin_1")
    r = {"sun": float(sun_mesh.pinion_radius), "ring": float(ring_mesh.gear_radius), "carrier": float(pin.radius),
         "planet": float(sun_mesh.gear_radius)}
    alpha = float(sun_mesh.pressure_angle)
    k_sp, k_rp = float(sun_mesh.stiffness), float(ring_mesh.stiffness)
    n = 3 * (3 + planets)
    K = np.zeros((n, n))
    index = {"carrier": 0, "ring": 3, "sun": 6}

    def add(k, delta):
        nonlocal K
        K = K + k * np.outer(delta, delta)

    for name in ("carrier", "ring", "sun"):
        bearing = next(s for s in dt.supports if s.body == name and s.carrier is None)
        for axis in (0, 1):
            e = np.zeros(n)
            e[index[name] + axis] = 1.0
            add(float(bearing.stiffness[axis, axis]), e)
    mount = next(c for c in dt.couplings if c.a == "ring")
    e = np.zeros(n)
    e[index["ring"] + 2] = 1.0
    add(float(mount.stiffness) / r["ring"] ** 2, e)  # a torsional stiffness on u = r theta
    k_pin = float(pin.stiffness[0, 0])
    for p in range(planets):
        psi = 2 * math.pi * p / planets
        z, eta, u = 9 + 3 * p, 10 + 3 * p, 11 + 3 * p
        d = np.zeros(n)
        ps = psi - alpha
        d[6], d[7], d[8] = -math.sin(ps), math.cos(ps), 1.0
        d[z], d[eta], d[u] = -math.sin(alpha), -math.cos(alpha), 1.0
        add(k_sp, d)
        d = np.zeros(n)
        pr = psi + alpha
        d[3], d[4], d[5] = -math.sin(pr), math.cos(pr), 1.0
        d[z], d[eta], d[u] = math.sin(alpha), -math.cos(alpha), -1.0
        add(k_rp, d)
        radial, tangential = np.zeros(n), np.zeros(n)
        radial[0], radial[1], radial[z] = math.cos(psi), math.sin(psi), -1.0
        tangential[0], tangential[1], tangential[eta], tangential[2] = -math.sin(psi), math.cos(psi), -1.0, 1.0
        add(k_pin, radial)
        add(k_pin, tangential)
    masses = []
    for name in ("carrier", "ring", "sun"):
        b = body[name]
        masses += [float(b.mass), float(b.mass), float(b.inertia) / r[name] ** 2]
    for p in range(planets):
        b = body[f"planet_{p + 1}"]
        masses += [float(b.mass), float(b.mass), float(b.inertia) / r["planet"] ** 2]
    return K, np.diag(masses)


@pytest.mark.parametrize("planets", [3, 4, 5])
def test_the_eigenvalues_are_lin_and_parkers(planets):
    dt = _stage(planets)
    K, M, lay = _ours(dt)
    assert lay.n == 3 * (3 + planets)
    ours = scipy.linalg.eigh(K, M, eigvals_only=True)
    theirs = scipy.linalg.eigh(*_lin_parker(dt, planets), eigvals_only=True)
    scale = ours.max()
    assert np.all(np.abs(ours - theirs) <= 1e-9 * np.maximum(np.abs(theirs), 1e-6 * scale))
    assert abs(ours[0]) < 1e-10 * scale and ours[1] > 1e-6 * scale  # one rigid rotation (sun and carrier free)


def _families(dt, planets):
    """[(family, multiplicity)] of the modes in ascending frequency, groups of equal frequency (1e-7) classified."""
    K, M, lay = _ours(dt)
    w, V = scipy.linalg.eigh(K, M)
    central = ("sun", "ring", "carrier")
    moves = [i for b in central for i in (lay.translation[(b, "x")], lay.translation[(b, "y")])]
    turns = [lay.rotation[b] for b in central]

    def planet_local(v, p):  # (zeta, eta, theta) of planet p: its translation turned into its radial frame
        psi = 2 * math.pi * p / planets
        x, y = v[lay.translation[(f"planet_{p + 1}", "x")]], v[lay.translation[(f"planet_{p + 1}", "y")]]
        return np.array([x * math.cos(psi) + y * math.sin(psi), -x * math.sin(psi) + y * math.cos(psi),
                         v[lay.rotation[f"planet_{p + 1}"]]])

    out, k = [], 0
    scale = w.max()
    while k < len(w):
        group = [k]
        while group[-1] + 1 < len(w) and abs(w[group[-1] + 1] - w[k]) <= 1e-7 * max(w[k], 1e-6 * scale):
            group.append(group[-1] + 1)
        family = set()
        for j in group:
            v = V[:, j] / np.abs(V[:, j]).max()
            local = np.array([planet_local(v, p) for p in range(planets)])
            if np.abs(v[moves]).max() < 1e-8 and np.abs(local - local[0]).max() < 1e-8:
                family.add("rotational")
            elif np.abs(v[moves + turns]).max() < 1e-8:
                family.add("planet")
            elif np.abs(v[turns]).max() < 1e-8:
                family.add("translational")
            else:
                family.add("other")
        out.append(("/".join(sorted(family)), len(group)))
        k = group[-1] + 1
    return out


@pytest.mark.parametrize("planets", [3, 4, 5])
def test_the_modes_are_rotational_translational_or_planet_modes_with_their_multiplicities(planets):
    found = _families(_stage(planets), planets)
    count = {f: [m for g, m in found if g == f] for f in ("rotational", "translational", "planet")}
    assert sum(m for _, m in found) == 3 * (3 + planets)
    assert count["rotational"] == [1] * 6, found
    assert count["translational"] == [2] * 6, found
    assert count["planet"] == ([planets - 3] * 3 if planets > 3 else []), found
    assert all(g in count for g, _ in found), found  # nothing else


def test_the_rigid_rotation_and_mesh_frequency_are_the_tooth_kinematics_and_the_load_is_shared():
    dt = _stage(4)
    lay = assembly.Layout(dt)
    carrier = Z_SUN / (Z_SUN + Z_RING)
    planet = carrier - Z_SUN * (1.0 - carrier) / Z_PLANET
    for by in ("teeth", "radii"):
        rho = np.asarray(assembly.rigid_mode(dt, lay, by=by))
        tol = 1e-12 if by == "teeth" else 1e-4  # the base radii are the teeth's to 5 digits
        assert rho[lay.rotation["carrier"]] == pytest.approx(carrier, rel=tol)
        assert rho[lay.rotation["ring"]] == pytest.approx(0.0, abs=tol)
        for p in range(1, 5):
            assert rho[lay.rotation[f"planet_{p}"]] == pytest.approx(planet, rel=tol)
    rho = np.asarray(assembly.rigid_mode(dt, lay))
    K, _, _ = _ours(dt)
    assert np.abs(K @ rho).max() <= 1e-12 * np.abs(K).max()  # the whole train turns with no spring deflected
    w = np.asarray(assembly.mesh_frequencies(dt, 3000.0, lay))
    assert np.allclose(w, 2 * np.pi * Z_SUN * (1.0 - carrier) * 3000.0 / 60.0, rtol=1e-12)
    a = dynamics.assemble(dt, 3000.0, 100.0)
    x = np.asarray(a.G) @ np.asarray(dynamics.static_equilibrium(a))[:lay.n]
    assert np.all(np.asarray(a.flank) * x > np.asarray(a.backlash))  # every mesh on its loaded flank
    force = np.asarray(a.mesh_stiffness) * (np.abs(x) - np.asarray(a.backlash))
    assert np.allclose(force, force[0], rtol=1e-9)  # four planets, each sun and ring mesh alike
    # the sun's torque balance: the motor's 100 N m over the four sun meshes' base radius
    assert force[0] * 4 * float(dt.meshes[0].pinion_radius) == pytest.approx(100.0, rel=1e-9)


def test_an_overdrive_a_held_sun_and_a_train_that_cannot_turn():
    """The loaded flanks come from the train's statics, whichever member drives: with the motor on the carrier and
    the sun as the load (an overdrive) the sun meshes press on -1 and the ring meshes on +1, and the initial state is
    at rest in contact; both ring and carrier held, the train cannot turn; without the ring's mount it turns two ways."""
    data = _description(4)
    data.update(motor="carrier", load="sun")
    for m in data["mesh"]:  # at rest needs constant stiffness and no STE
        m.update(tvms_ratio=float("inf"), ste_amplitude=0.0)
    dt = from_dict(data)
    a = dynamics.assemble(dt, 3000.0, 100.0)
    assert list(np.asarray(a.flank)) == [-1.0, 1.0] * 4  # sun_1, ring_1, sun_2, ...: the sun driven, the ring held
    lay = assembly.Layout(dt)
    y = np.asarray(dynamics.static_equilibrium(a))
    x = np.asarray(a.G) @ y[:lay.n]
    assert np.all(np.asarray(a.flank) * x > np.asarray(a.backlash))
    acc = np.asarray(dynamics.vector_field(0.0, y, a))[lay.n:]
    assert np.abs(np.asarray(a.mass) * acc).max() <= 1e-8 * np.abs(np.asarray(a.external_force)).max()
    held = _description(4)
    held["coupling"].append({"name": "carrier_mount", "between": ["carrier", "ground"], "stiffness": 1e6})
    with pytest.raises(ParameterError, match="cannot turn as one: coupling '(ring|carrier)_mount' holds"):
        from_dict(held)
    free = _description(4)
    free["coupling"] = []
    with pytest.raises(ParameterError, match="it turns in more than one way"):
        from_dict(free)


def test_numbers_changed_after_the_file_are_held_to_its_geometry(tmp_path):
    """`--set` and `--param` build the parameters anew: a pin moved off its place, or an axis of such values, is
    refused as the file would be; a stiff damped mount on a small inertia shortens the default step."""
    from jaxgear.drivetrain.model import load

    with pytest.raises(ParameterError, match="cannot turn as one"):
        load("planetary", rpm=3000.0, **{"support.pin_1.radius": 0.045})
    m = load("planetary", rpm=3000.0)
    with pytest.raises(ParameterError, match="cannot turn as one"):
        m.check_values("mesh.ring_1.angle", [math.pi, 0.0])
    m.check_values("support.pin_1.stiffness_x", [5e7, 2e8])  # what does not move the geometry passes
    text = (GEARBOXES / "planetary.toml").read_text()  # the sun held by the ring's mount, the ring driven
    text = text.replace('motor = "sun"', 'motor = "ring"').replace('["ring", "ground"]', '["sun", "ground"]')
    (tmp_path / "ring_in.toml").write_text(text)
    m = load(tmp_path / "ring_in.toml", rpm=3000.0)
    K, M, _ = _ours(m.structure())
    undamped = 1.0 / math.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True).max())
    # the mount's real eigenvalue, c / I_sun = 50 / 4.8e-5 = 1.04e6 1/s, sets it inside RK4's real limit 2.79
    assert m.max_step() < undamped and m.max_step() * 50.0 / 4.8e-5 < 2.79


def _changed(edit):
    data = _description(4)
    edit(data)
    return data


@pytest.mark.parametrize("edit, said", [
    (lambda d: d["support"][3].update(carrier="arm"), "support 'pin_1': carrier = 'arm' is not a body"),
    (lambda d: d["support"][3].pop("radius"), "support 'pin_1': radius is missing"),
    (lambda d: d["support"][0].update(radius="40 mm"), "support 'sun_bearing': radius places a pin on a carrier"),
    (lambda d: d["support"][3].update(carrier="planet_1"), "support 'pin_1': carrier = 'planet_1' is the body itself"),
    (lambda d: d["body"].append(dict(d["body"][0], name="ground")), "body 'ground': the name is the housing's"),
    (lambda d: d["mesh"][1].update(teeth=[80, 26], radii=["54.5545 mm", "17.7302 mm"]),
     "mesh 'ring_1': internal = true with teeth [80, 26]: the ring (the gear) needs more teeth"),
    (lambda d: d["mesh"][1].update(internal="yes"), "mesh 'ring_1': internal = 'yes' is not allowed"),
    (lambda d: d["coupling"][0].update(between=["ground", "ground"]),
     "coupling 'ring_mount': between = ['ground', 'ground'] joins the ground to itself"),
    (lambda d: [s.update(radius="45 mm") for s in d["support"] if s["name"].startswith("pin_")],
     "body 'carrier': the base radii turn it"),
])
def test_a_mistake_in_a_planetary_stage_is_one_line(edit, said):
    with pytest.raises(ParameterError) as err:
        from_dict(_changed(edit))
    assert said in str(err.value) and "\n" not in str(err.value), str(err.value)
