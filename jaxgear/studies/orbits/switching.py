"""Branch switching at a period doubling: the first orbit of the period-2N branch born there.

At a period doubling of a period-N orbit y* (parameter lam*), a multiplier of P^N passes
through -1 with eigenvector v. As a fixed point of P^2N the orbit then has the multiplier
(-1)^2 = +1: P^2N has a pitchfork there, whose new branch is tangent to (v, 0) and carries
the period-2N orbits, y = y* +- a v + O(a^2) with lam - lam* = O(a^2) (the flip normal form).
The new branch is entered as AUTO and BifurcationKit do: Newton on

    Pi (P^2N(y; lam) - y) = 0,    v . (y - y*) = a     (in the quotient by the neutral directions)

from (y* + a v, lam*). The hyperplane keeps the corrector off the old branch near y*. The
result is checked twice before it is returned: it must be a period-2N orbit and not a
period-N one (|P^N(y) - y| about the 2a of the normal form, whose iterates alternate about
y* + a v and y* - a v), and it must be the branch born at (y*, lam*): solved again at a/2,
lam - lam* must fall by 4 (lam - lam* = kappa a^2). Otherwise it is refused with the reason.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from jaxgear.models import Model
from jaxgear.params import ParameterError
from jaxgear.studies.orbits.shooting import (Orbit, ShootingFailed, _size, map_and_jacobian, multipliers,
                                             neutral_basis)

__all__ = ["doubled_orbit"]


def doubled_orbit(model: Model, branch: xr.Dataset, point: int | None = None, *, amplitude: float = 1e-2,
                  tol: float = 1e-10, max_iter: int = 20) -> Orbit:
    """The period-2N orbit at `amplitude` (relative to the orbit's size, tangent metric) from the period doubling
    at `point` of `branch` (a `follow_branch` result; default its first 'period-doubling').

    Raises `ShootingFailed` with the reason where Newton does not converge or converges back
    onto the period-N orbit, and `ParameterError` where the branch has no period doubling
    there. Continue the new branch with `follow_branch(model, name, orbit.value, stop,
    periods=2 N, y0=orbit.state)`.
    """
    name, N, steps = branch.attrs["param"], int(branch.attrs["periods"]), int(branch.attrs["steps"])
    labels = [str(s) for s in branch["bifurcation"].values]
    if point is not None and (isinstance(point, bool) or not isinstance(point, (int, np.integer))):
        raise ParameterError(f"point = {point!r} is not allowed: must be the index of a point of the branch")
    if isinstance(amplitude, bool) or not isinstance(amplitude, (int, float, np.floating)):
        raise ParameterError(f"amplitude = {amplitude!r} is not allowed: must be a number in (0, 1) of the orbit's size")
    if point is None:
        if "period-doubling" not in labels:
            raise ParameterError("branch: it has no period doubling to switch at (bifurcation labels: "
                                 f"{sorted(set(labels) - {''}) or 'none'})")
        point = labels.index("period-doubling")
    if not 0 <= point < len(labels) or labels[point] != "period-doubling":
        raise ParameterError(f"point = {point} is not a period doubling of the branch (those are at points "
                             f"{[i for i, s in enumerate(labels) if s == 'period-doubling']})")
    if not 0 < amplitude < 1:
        raise ParameterError(f"amplitude = {amplitude!r} is not allowed: must be in (0, 1) of the orbit's size")
    y_star = np.asarray(branch["section_state"].values[point], dtype=float)
    lam_star = float(branch[name].values[point])
    Pi, Q, W = neutral_basis(model, name, lam_star)
    _, M, _ = (np.asarray(a) for a in map_and_jacobian(model, name, N, steps, y_star, lam_star))
    mu, vecs = np.linalg.eig(Q.T @ Pi @ M @ Q)
    k = int(np.argmin(np.abs(mu + 1.0)))
    w = np.real(vecs[:, k])  # the flip eigenvector is real (mu real), up to rounding
    v = Q @ w
    size = _size(W, y_star)
    v = v / _size(W, v)  # unit length in the tangent metric
    c = Q.T @ v  # the constraint's row in the quotient coordinates (v lies in range(Pi))

    def solve(a):
        z, lam = a * c, lam_star
        last = np.inf
        for it in range(max_iter + 1):
            y = y_star + Q @ z
            P2, M2, P2_lam = (np.asarray(t) for t in map_and_jacobian(model, name, 2 * N, steps, y, lam))
            if not (np.all(np.isfinite(P2)) and np.all(np.isfinite(M2))):
                raise ShootingFailed(f"switching at {name} = {lam_star:.6g}: the period-{2 * N} map is not finite")
            r = Pi @ (P2 - y)
            g = c @ z - a
            res = max(_size(W, r), abs(g)) / size
            if res < tol:
                break
            if it == max_iter or (it >= 3 and res > 0.9 * last):
                raise ShootingFailed(f"switching at {name} = {lam_star:.6g}: Newton on the period-{2 * N} branch did "
                                     f"not converge (residual {res:.2e} > {tol:.0e})")
            last = res
            J = np.block([[W @ Pi @ (M2 - np.eye(y.size)) @ Q, (W @ Pi @ P2_lam)[:, None]],
                          [c[None, :], np.zeros((1, 1))]])
            d = np.linalg.lstsq(J, -np.concatenate([W @ r, [g]]), rcond=None)[0]
            z, lam = z + d[:-1], lam + d[-1]
        P1, _, _ = (np.asarray(t) for t in map_and_jacobian(model, name, N, steps, y, lam))
        separation = _size(W, Pi @ (P1 - y)) / a
        if separation < 0.5:  # the normal form gives 2: its N-iterate lies across y*
            raise ShootingFailed(f"switching at {name} = {lam_star:.6g}: Newton converged back onto the period-{N} "
                                 f"orbit (|P^N(y) - y| = {separation:.2g} a, a period-{2 * N} orbit has about 2 a)")
        drift = _size(W, (P2 - y) - Pi @ (P2 - y)) / size
        return Orbit(y, float(lam), 2 * N, multipliers(M2, Pi, Q), float(res), float(drift), it)

    orbit, half = solve(amplitude * size), solve(0.5 * amplitude * size)
    # the flip normal form: lam - lam* = kappa a^2, so halving a quarters the offset; a period doubling at a corner
    # of a non-smooth map (the exact dead zone's impacting branches) does not follow it, nor its born branch
    ratio = (orbit.value - lam_star) / (half.value - lam_star) if half.value != lam_star else np.inf
    if not 3.0 <= ratio <= 5.3:
        raise ShootingFailed(f"switching at {name} = {lam_star:.6g}: the period-{2 * N} orbits do not follow the "
                             f"flip normal form (halving the amplitude divides lam - lam* by {ratio:.3g}, not 4): the "
                             "period doubling is not smooth (try deadzone='smooth') or the amplitude is too large")
    return orbit
