"""Branches of periodic orbits by pseudo-arclength continuation, with their bifurcation points.

Unknowns u = (y, lam): the orbit's state on the section and the parameter. Along a branch
F(u) = Pi (P^N(y; lam) - y) = 0 (`shooting`), n equations in r + 1 unknowns (y = y_k + Q z,
the neutral directions removed), so the solutions form a curve. It is followed by arclength s
in scaled coordinates (the state in the model's tangent metric over the first orbit's size, the
parameter over the requested range), so that it goes *around* folds where lam turns back:

* tangent t_k: the null vector of dF/du (the last right singular vector), oriented as t_{k-1};
* predictor u_k + ds t_k; corrector: Newton on [F(u); t_k . (u - u_pred)] = 0 (the hyperplane
  through the prediction, orthogonal to the tangent);
* step control: ds grows 1.5x after a corrector of <= 3 steps, halves after >= 6 and on a
  failure, where the corrector lands further than ds / 2 from the prediction, where the tangent
  turns by more than 37 degrees or an observable's PPV changes by more than 25 % in one step
  (each a sign of a step too long for the branch, or of a jump onto another branch: near folds
  and grazing corners the branches come close); below `ds_min` the branch stops with the reason (the orbit is lost: chaos nearby, a
  non-smooth Jacobian at a grazing with the exact dead zone, a fold too sharp).

Bifurcations, from sign changes of test functions between accepted points, each then located
by bisection in ds along the step (to 1e-6 of it) and inserted as a point of its own:

* `fold` (a multiplier through +1, the jumps of a sweep): the lam-component of the tangent;
* `period-doubling` (a multiplier through -1): det(Pi M + I) on the quotient, prod(mu + 1);
* `neimark-sacker` (a complex pair through the unit circle, the torus route): prod over the
  complex pairs of (|mu|^2 - 1);
* `branch-point` (a real multiplier through +1 where the branch does not fold: a pitchfork or
  transcritical point, where another branch of orbits crosses): det(Pi M - I), prod(mu - 1);
* `grazing` (the orbit touches a contact boundary; the non-smooth bifurcation where impacts
  start): the minimum over the orbit of each of the model's contact margins (`Model.contact_margins`),
  taken over every step with the Hermite extrema of `integrate.record`.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from jaxgear import integrate
from jaxgear.models import Model
from jaxgear.params import ParameterError
from jaxgear.progress import Progress
from jaxgear.studies.orbits.shooting import _point, map_and_jacobian, multipliers, neutral_basis, settle, shoot

__all__ = ["follow_branch", "orbit_measures", "LABELS"]

LABELS = ("fold", "period-doubling", "neimark-sacker", "branch-point", "grazing")


@partial(jax.jit, static_argnums=(1, 2, 3))
def orbit_measures(model: Model, name: str, periods: int, steps: int, y, value):
    """Over the orbit from y (one stretch of `periods` periods): (max, min, mean square) of the observables
    and the minimum of each contact margin in each period, (periods, g) ((periods, 0) when the model has none).

    Per period, so that a branch says in how many of its N forcing periods contact is lost
    (`contact_lost_periods`); the grazing test is the minimum over all of them.
    """
    m, args = _point(model, name, value)
    T = m.period(args)
    rec = integrate.record(m.vector_field, args, y, 0.0, T, steps, periods, observe=m.observe,
                           rate_factor=m.rate_factor(args))
    if m.contact_margins(0.0, y, args) is None:
        return rec.moments.maximum, rec.moments.minimum, rec.moments.mean_square, jnp.zeros((periods, 0))

    def one_period(state, p):
        g = integrate.record(m.vector_field, args, state, p * T, T, steps, 1,
                             observe=lambda t, y, a: m.contact_margins(t, y, a))
        return g.final_state, g.moments.minimum

    _, margins = jax.lax.scan(one_period, y, jnp.arange(periods))
    return rec.moments.maximum, rec.moments.minimum, rec.moments.mean_square, margins


class _Frame:
    """The scaled coordinates v = (R z / size_y, lam / size_lam) of an update (z, lam), with R from W Q = U R."""

    def __init__(self, Pi, Q, W, size_y, size_lam):
        self.Pi, self.Q, self.W = Pi, Q, W
        self.R = np.linalg.qr(W @ Q, mode="r")
        self.Rinv = np.linalg.inv(self.R)
        self.size_y, self.size_lam = size_y, size_lam

    def step(self, v):
        """(dy, dlam) of a step v in scaled coordinates."""
        return self.Q @ (self.Rinv @ v[:-1]) * self.size_y, v[-1] * self.size_lam

    def jacobian(self, M, P_lam):
        """dF/dv in scaled coordinates, F = W Pi (P - y) / size_y."""
        n = M.shape[0]
        A = self.W @ self.Pi @ (M - np.eye(n)) @ self.Q @ self.Rinv
        b = self.W @ self.Pi @ P_lam * self.size_lam / self.size_y
        return np.column_stack([A, b])

    def residual(self, r):
        return self.W @ (self.Pi @ r) / self.size_y


def _tangent(J, previous=None, sign=1.0):
    t = np.linalg.svd(J)[2][-1]
    if previous is not None:
        return t if t @ previous >= 0 else -t
    return t if np.sign(t[-1]) == np.sign(sign) or t[-1] == 0 else -t


class _Point:
    """An accepted point of the branch and everything known there."""

    def __init__(self, y, lam, M, P_lam, frame, iterations, residual, previous=None, sign=1.0):
        self.y, self.lam, self.iterations, self.residual = y, lam, iterations, residual
        J = frame.jacobian(M, P_lam)
        self.tangent = _tangent(J, previous, sign)
        self.mu = multipliers(M, frame.Pi, frame.Q)


def _is_complex(mu):
    return np.abs(mu.imag) > 1e-9 * np.maximum(np.abs(mu), 1e-300)


def _tests(p: _Point, margins):
    mu = p.mu
    complex_upper = mu[_is_complex(mu) & (mu.imag > 0)]
    return {
        "fold": p.tangent[-1],
        "period-doubling": float(np.real(np.prod(mu + 1.0))),
        "neimark-sacker": float(np.prod(np.abs(complex_upper) ** 2 - 1.0)) if complex_upper.size else 1.0,
        "branch-point": float(np.real(np.prod(mu - 1.0))),
        "grazing": np.min(margins, axis=0),  # the orbit's first contact loss (or last regain) per margin
    }


def follow_branch(model: Model, name: str, start: float, stop: float, *, periods: int = 1, steps: int | None = None,
                  y0=None, transient: int | None = None, ds: float = 0.02, ds_min: float = 1e-5, ds_max: float = 0.1,
                  max_points: int = 500, tol: float = 1e-10, locate: bool = True,
                  locate_tol: float = 1e-4, progress: bool = False) -> xr.Dataset:
    """The branch of period-`periods` orbits through the one found at `name` = start, followed toward `stop`.

    The first orbit is shot from `y0` or from the end of a transient (`transient` periods, the
    model's default from its initial state) at `start`. Steps `ds` are in the scaled arclength
    (the parameter range counts 1); a bifurcation is located to `locate_tol` of the step it was
    found in. The branch ends where the parameter leaves [start, stop],
    after `max_points`, or where the corrector fails at `ds_min` (the reason is in
    `attrs['stop_reason']`). Returns a Dataset along `point`: the parameter, `arclength`,
    `section_state` (the state at t = 0 mod N T), `ppv_*`/`rms_*` of each observable,
    `multiplier_abs`/`multiplier_angle` (sorted by modulus), `stable`, `bifurcation` (a label of `LABELS` or empty) and the corrector's
    `iterations` and `residual`. `progress`: the orbits found and where the branch is, on stderr
    (`jaxgear.progress`).
    """
    name = model.check_axis(name)
    start, stop = float(start), float(stop)
    if not np.isfinite(start) or not np.isfinite(stop) or start == stop:
        raise ParameterError(f"values: start and stop of {name} must be finite and different, got {start} and {stop}")
    model.check_values(name, np.array([start, stop]))
    if not 0 < ds_min <= ds <= ds_max:
        raise ParameterError(f"steps: need 0 < ds_min <= ds <= ds_max, got {ds_min}, {ds}, {ds_max}")
    m0 = model.with_values({name: start})
    if steps is None:
        lo, hi = sorted((start, stop))
        steps = int(np.max(model.default_steps({name: np.linspace(lo, hi, 9)}))) if name in model.operating \
            else int(np.max(m0.default_steps()))
    if y0 is None:
        y0 = settle(model, name, start, steps, transient)
    first = shoot(model, name, start, np.asarray(y0), periods=periods, steps=steps, tol=tol)
    Pi, Q, W = neutral_basis(model, name, start)
    frame = _Frame(Pi, Q, W, max(float(np.linalg.norm(W @ first.state)), 1e-300), abs(stop - start))
    sign = np.sign(stop - start)

    def evaluate(y, lam):
        Py, M, P_lam = (np.asarray(a) for a in map_and_jacobian(model, name, periods, steps, jnp.asarray(y), lam))
        return Py, M, P_lam

    def correct(base: _Point, h):
        """The point at arclength h from `base` (None where the corrector fails)."""
        dy, dlam = frame.step(base.tangent * h)
        y, lam = base.y + dy, base.lam + dlam
        t = base.tangent
        moved = np.zeros_like(t)
        for it in range(1, 11):
            Py, M, P_lam = evaluate(y, lam)
            if not (np.all(np.isfinite(Py)) and np.all(np.isfinite(M))):
                return None
            F = frame.residual(Py - y)
            if np.linalg.norm(F) < tol and it > 1:
                if np.linalg.norm(moved) > 0.5 * h:
                    return None  # converged onto another branch, far from the prediction: take a shorter step
                return _Point(y, lam, M, P_lam, frame, it - 1, float(np.linalg.norm(F)), previous=t)
            J = frame.jacobian(M, P_lam)
            # the hyperplane t.(v - v_pred) = 0 is kept by steps orthogonal to t
            d = np.linalg.lstsq(np.vstack([J, t]), -np.concatenate([F, [0.0]]), rcond=None)[0]
            moved = moved + d
            ddy, ddlam = frame.step(d)
            y, lam = y + ddy, lam + ddlam
        return None

    def measures(p: _Point):
        mx, mn, ms, g = (np.asarray(a) for a in orbit_measures(model, name, periods, steps, jnp.asarray(p.y), p.lam))
        return mx, mn, ms, g

    Py, M, P_lam = evaluate(first.state, start)
    points = [_Point(first.state, start, M, P_lam, frame, first.iterations, first.residual, sign=sign)]
    arclength = [0.0]
    labels = [""]
    meas = [measures(points[0])]
    with Progress(f"branch of period-{periods} orbits along {name}", None, "orbits", enabled=progress) as bar:
        bar.advance(1, note=f"{name} = {start:.6g}")
        reason = "reached the end of the range"
        h = ds
        while True:
            if len(points) >= max_points:
                reason = f"max_points = {max_points} reached"
                break
            base = points[-1]
            new = correct(base, h)
            if new is None:
                h *= 0.5
                if h < ds_min:
                    reason = (f"corrector failed below ds_min = {ds_min:g} at {name} = {base.lam:.6g}: the orbit is lost "
                              "(chaos or a non-smooth Jacobian nearby)")
                    break
                continue
            new_meas = measures(new)
            if h > 4 * ds_min and (new.tangent @ base.tangent < 0.8 or _ppv_change(meas[-1], new_meas) > 0.25):
                h *= 0.5  # the branch turns or its amplitude changes too fast for this step (or it jumped branches)
                continue
            found = _events(base, new, meas[-1][3], new_meas[3]) if locate else []
            located = [_locate(correct, (base, meas[-1]), h, label, key, measures, (new, new_meas), locate_tol)
                       + (label,) for label, key in found]
            if any(e[0] is None for e in located):
                h *= 0.5  # a test function jumps inside the step: the corrector changed branches, not a crossing
                if h < ds_min:
                    reason = (f"corrector changed branches at every step down to ds_min = {ds_min:g} at {name} = "
                              f"{base.lam:.6g}: the orbit is lost (a jump nearby)")
                    break
                continue
            if located:  # the nearest event first; the step from there on is taken anew
                q, q_meas, hq, label = min(located, key=lambda e: e[2])
                points.append(q)
                meas.append(q_meas)
                arclength.append(arclength[-1] + hq)
                labels.append(label)
            else:
                points.append(new)
                meas.append(new_meas)
                arclength.append(arclength[-1] + h)
                labels.append("")
                h = min(ds_max, h * 1.5) if new.iterations <= 3 else (h * 0.5 if new.iterations >= 6 else h)
            last = points[-1].lam
            if (last - stop) * sign > 0 or (last - start) * sign < -abs(stop - start) * 1e-9:
                reason = (f"left the range [{min(start, stop):g}, {max(start, stop):g}] after {name} = "
                          f"{points[-2].lam:.6g}")
                for kept in (points, meas, arclength, labels):
                    kept.pop()  # only orbits inside the range are kept
                break
            bar.advance(1, note=f"{name} = {last:.6g}" + (f", {labels[-1]}" if labels[-1] else ""))
    return _dataset(model, name, periods, steps, points, meas, arclength, labels, reason, start, stop)


def _ppv_change(a, b) -> float:
    """The largest relative change of an observable's peak-to-peak value between two points' measures."""
    pa, pb = a[0] - a[1], b[0] - b[1]
    return float(np.max(np.abs(pb - pa) / np.maximum(np.maximum(np.abs(pa), np.abs(pb)), 1e-300)))


def _events(a: _Point, b: _Point, ga, gb):
    """(label, key) of each test function that changes sign from a to b (key: the margin index for grazing)."""
    ta, tb = _tests(a, ga), _tests(b, gb)
    out = []
    for label in LABELS[:4]:
        if np.sign(ta[label]) != np.sign(tb[label]) and ta[label] != 0:
            if label == "neimark-sacker" and _n_complex(a.mu) != _n_complex(b.mu):
                continue  # a pair becoming real, not a crossing of the circle
            if label == "branch-point" and np.sign(ta["fold"]) != np.sign(tb["fold"]):
                continue  # the multiplier through +1 of a fold
            out.append((label, None))
    for k, (m_a, m_b) in enumerate(zip(ta["grazing"], tb["grazing"])):  # one event per margin
        if np.sign(m_a) != np.sign(m_b):
            out.append(("grazing", k))
    return out


def _n_complex(mu):
    return int(np.sum(_is_complex(mu)))


def _locate(correct, start, h, label, key, measures, end, rtol: float = 1e-6, max_iter: int = 40):
    """(point, measures, arclength from base) just past the zero of test `label` between `start` = (base, its
    measures) and `end` = (point, measures) at arclength h.

    Bisection in the arclength of the step; the point returned lies on `end`'s side of the
    zero (within `rtol` h of it), so the next step does not see the same change again. Where
    a contact margin does not shrink to its zero as the bracket does, the corrector moved to
    another branch inside the step (a jump, not a crossing) and the point is None: a margin is
    continuous along a branch even where the map is not smooth, unlike the multipliers, which
    may jump through -1 or +1 at a corner of the map (a non-smooth bifurcation, located as such).
    """
    def test(p, g):
        value = _tests(p, g)[label]
        return float(value[key]) if key is not None else float(value)

    base = start[0]
    f_lo = f_start = test(base, start[1][3])
    f_hi = f_end = test(end[0], end[1][3])
    lo, hi = 0.0, h
    past = (end[0], end[1], h)
    for _ in range(max_iter):
        if hi - lo < rtol * h:
            break
        mid = 0.5 * (lo + hi)
        p = correct(base, mid)
        if p is None:
            break
        g = measures(p)
        f_mid = test(p, g[3])
        if np.sign(f_mid) == np.sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi, past, f_hi = mid, (p, g, mid), f_mid
    # a continuous margin is within a bracket width's slope of its zero; 5 % of its change across the step
    # separates that from a jump (measured at one, 1st gear near 12580 rpm: 0.23 left of a change of 1.95)
    if label == "grazing" and hi - lo < rtol * h and abs(f_hi) > 0.05 * abs(f_end - f_start):
        return None, None, None
    return past


def _dataset(model, name, periods, steps, points, meas, arclength, labels, reason, start, stop) -> xr.Dataset:
    n_mu = max(p.mu.size for p in points)
    mu = np.full((len(points), n_mu), np.nan, dtype=complex)
    for i, p in enumerate(points):
        mu[i, : p.mu.size] = p.mu
    one = {"units": "1"}
    data = {
        name: ("point", np.array([p.lam for p in points]), {"units": model.axis_unit(name),
                                                            "long_name": f"continuation parameter {name}"}),
        "arclength": ("point", np.array(arclength), dict(one, long_name="scaled arclength along the branch")),
        "section_state": (("point", "state"), np.stack([p.y for p in points]),
                          {"long_name": "state at t = 0 mod N T (each component in its own unit)"}),
        "multiplier_abs": (("point", "multiplier"), np.abs(mu), dict(one, long_name="|Floquet multiplier|")),
        "multiplier_angle": (("point", "multiplier"), np.angle(mu),
                             {"units": "rad", "long_name": "argument of the Floquet multiplier"}),
        "stable": ("point", np.array([np.max(np.abs(p.mu)) < 1.0 for p in points]),
                   {"long_name": "every multiplier inside the unit circle"}),
        "bifurcation": ("point", np.array(labels, dtype=object), {"long_name": "bifurcation located here (or empty)"}),
        "iterations": ("point", np.array([p.iterations for p in points]),
                       dict(one, long_name="Newton iterations of the corrector")),
        "residual": ("point", np.array([p.residual for p in points]), dict(one, long_name="corrector residual")),
    }
    for j, obs in enumerate(model.observables):
        unit = model.output_units[j] if j < len(model.output_units) else "1"
        mx = np.array([m[0][j] for m in meas])
        mn = np.array([m[1][j] for m in meas])
        data[f"ppv_{obs}"] = ("point", mx - mn, {"units": unit, "long_name": f"peak-to-peak {obs} over the orbit"})
        data[f"max_{obs}"] = ("point", mx, {"units": unit, "long_name": f"maximum of {obs} over the orbit"})
        data[f"min_{obs}"] = ("point", mn, {"units": unit, "long_name": f"minimum of {obs} over the orbit"})
        data[f"rms_{obs}"] = ("point", np.sqrt(np.array([m[2][j] for m in meas])),
                              {"units": unit, "long_name": f"RMS of {obs} over the orbit"})
    if meas[0][3].size:
        per_period = np.stack([m[3] for m in meas])  # (point, period, margin)
        data["contact_margin_min"] = (("point", "margin"), per_period.min(axis=1),
                                      dict(one, long_name="smallest contact margin over the orbit (< 0: contact lost)"))
        data["contact_lost_periods"] = (("point", "margin"), (per_period < 0).sum(axis=1),
                                        dict(one, long_name="periods of the orbit that lose contact"))
    ds = xr.Dataset(data, coords={"point": ("point", np.arange(len(points)), {"units": "1",
                                                                         "long_name": "orbit index along the branch"}),
                                  "state_name": ("state", list(model.state_names), {"long_name": "state component"})})
    ds.attrs.update(model=model.name, param=name, periods=int(periods), steps=int(steps), start=start, stop=stop,
                    stop_reason=reason, n_bifurcations=int(sum(bool(s) for s in labels)))
    return ds
