"""Linear forced response to the STE against the frequency-domain solution of the specification's
Sec. S7 check 8 (docs/model.md).

The response is linear while the teeth stay in contact, whatever the mean load, so
the motor torque is raised until the dynamic mesh deflection never opens the gap;
then the harmonic amplitudes of x_mj = G_j.q - e_j at f_hn and f_h0 must equal
|(K - w^2 M + i w C)^-1 G_j (k_0j + i w c_mj) E_j| (computed independently there).
"""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.analysis.spectrum import amplitude_spectrum

# gear, rpm, motor torque, {(mesh, order): amplitude in um}
CASES = [
    (1, 10000.0, 250.0, {(0, "n"): 9.483, (0, "0"): 0.006, (1, "n"): 0.549, (1, "0"): 0.252}),
    (2, 5000.0, 5000.0, {(0, "n"): 14.40, (0, "0"): 5.63, (1, "n"): 9.90, (1, "0"): 11.00}),
]


@pytest.mark.parametrize("gear, rpm, torque, expected", CASES, ids=["gear1-10000rpm", "gear2-5000rpm"])
def test_harmonic_amplitudes(gear, rpm, torque, expected):
    p = jg.Params(tvms_ratio=np.inf, motor_torque=torque)
    sim = jg.simulate(p, gear=gear, rpm=rpm)
    assert sim.ok
    x = np.asarray(sim.X) * p.backlash  # x_mj (m)
    assert np.all(x > p.backlash)  # never leaves contact: the linear regime
    f_h = float(sim.arrays.mesh_frequency[0]) / (2 * np.pi)
    dt = float(sim.t[1] - sim.t[0])
    order_0 = getattr(p, "pinion_teeth_0") / getattr(p, f"gear_teeth_{gear}")
    for (j, which), amp_um in expected.items():
        order, amp = amplitude_spectrum(x[:, j], dt, f_h)
        k = np.argmin(np.abs(np.asarray(order) - (1.0 if which == "n" else order_0)))
        assert abs(float(order[k]) - (1.0 if which == "n" else order_0)) < 1e-9  # on a bin: whole shaft periods
        np.testing.assert_allclose(float(amp[k]) * 1e6, amp_um, rtol=2e-3, atol=1.5e-3)
