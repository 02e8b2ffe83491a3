"""The single-DOF gear pair through the single-point tools: simulation with series, objectives, gradients.

Sweeps, ensembles and Lyapunov exponents of the pair run through the generic engine
(`jaxgear.sweep`, `--model gear_pair`); this module gives it what the 20-DOF model has
from `simulate` and `objectives`: one operating point with time series, Poincare samples,
spectrum and PPV/RMS, and the objectives `ppv_X`, `rms_X`, `rms_ac_X` with their gradients
(`integrate.moments`, the same arithmetic as the sweep engine, so the numbers agree).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from jaxgear import integrate
from jaxgear.models import gear_pair, get_model
from jaxgear.params import ParameterError
from jaxgear.spectrum import amplitude_spectrum

__all__ = ["simulate_pair", "pair_objective", "PAIR_OBJECTIVES", "pair_parameters"]

PAIR_OBJECTIVES = ("ppv_X", "rms_X", "rms_ac_X")


def _counts(p, transient, periods, steps):
    spec = get_model("gear_pair")
    n = int(spec.steps_per_period(p, 0, [1.0])[0]) if steps is None else int(steps)
    tr = int(spec.transient_periods(p, 0, [1.0], False)[0]) if transient is None else int(transient)
    rec = int(spec.record_periods(p, 0)) if periods is None else int(periods)
    if n < 1 or tr < 0 or rec < 1:
        raise ParameterError(f"steps = {n}, transient = {tr}, periods = {rec}: need steps >= 1, transient >= 0, "
                             "periods >= 1")
    return n, tr, rec


@eqx.filter_jit
def _series(m, y0, n_steps, n_transient, n_record, samples):
    T = m.period
    h = T / n_steps
    y = integrate.advance(gear_pair.vector_field, m, y0, 0.0, h, n_transient * n_steps)
    return integrate.record(gear_pair.vector_field, gear_pair.observe, m, y, n_transient * T, T, n_steps, n_record,
                            samples, keep_series=True, bound=get_model("gear_pair").bound)


def simulate_pair(params: gear_pair.GearPairParams | None = None, *, transient: int | None = None,
                  periods: int | None = None, steps: int | None = None, samples_per_period: int = 32) -> xr.Dataset:
    """One operating point of the pair from static contact: a Dataset with X, X', Poincare samples, spectrum, PPV/RMS."""
    p = gear_pair.GearPairParams() if params is None else params
    n, tr, rec = _counts(p, transient, periods, steps)
    if n % samples_per_period:
        raise ParameterError(f"steps = {n} must be a multiple of samples_per_period = {samples_per_period}")
    m = gear_pair.assemble(p)
    r = _series(m, gear_pair.static_equilibrium(m), n, tr, rec, samples_per_period)
    X, Xd = np.asarray(r.series[:, 0]), np.asarray(r.series_rate[:, 0])
    T = float(m.period)
    t = tr * T + (T / samples_per_period) * np.arange(X.size)
    ok = bool(r.finite)
    order, amp = amplitude_spectrum(jnp.asarray(X), T / samples_per_period, 1.0 / T)
    measures = {name: float(_measure(name, r.maximum, r.minimum, r.mean, r.mean_square)) if ok else np.nan
                for name in PAIR_OBJECTIVES}
    data = {"X": ("time", X, {"units": "1", "long_name": "x / b, dynamic transmission error over the half backlash"}),
            "X_dot": ("time", Xd, {"units": "1", "long_name": "dx/dtau"}),
            "poincare_X": ("period", np.asarray(r.poincare[:, 0]), {"long_name": "X at tau_k = k 2 pi / Omega"}),
            "poincare_X_dot": ("period", np.asarray(r.poincare_rate[:, 0]), {}),
            "spectrum_X": ("order", np.asarray(amp), {"long_name": "amplitude spectrum of X"})}
    for name, value in measures.items():
        data[name] = ((), value, {"units": "1"})
    attrs = dict(model="gear_pair", status="ok" if ok else "diverged", steps_per_period=n, transient_periods=tr,
                 record_periods=rec, samples_per_period=samples_per_period,
                 non_impact_amplitude=float(gear_pair.non_impact_amplitude(p)))
    for k, v in p.to_dict().items():
        attrs["param_" + k] = v if not isinstance(v, (list, bool)) else str(v)
    return xr.Dataset(data, coords={"time": ("time", t, {"units": "1 (tau = omega_n t)"}),
                                    "period": np.arange(rec), "order": ("order", np.asarray(order),
                                                                       {"long_name": "f / f_excitation"})},
                      attrs=attrs)


def _measure(name, mx, mn, mean, ms):
    if name == "ppv_X":
        return mx[0] - mn[0]
    if name == "rms_X":
        return jnp.sqrt(ms[0])
    return jnp.sqrt(jnp.maximum(ms[0] - mean[0] ** 2, 0.0))


def pair_parameters(p: gear_pair.GearPairParams) -> list[str]:
    """The continuous scalar parameters of the pair (the harmonic table `stiffness_variation` excluded)."""
    return [f.name for f in dataclasses.fields(p) if f.metadata.get("kind") not in ("static", "harmonics")]


@eqx.filter_jit
def _pair_value(name, n, tr, rec, p, theta):
    from jaxgear.objectives import with_values

    m = gear_pair.assemble(with_values(p, theta))
    mom = integrate.moments(gear_pair.vector_field, gear_pair.observe, m, gear_pair.static_equilibrium(m), 0.0,
                            m.period, n, tr, rec, max_steps=n, max_periods=tr + rec,
                            bound=get_model("gear_pair").bound)
    return _measure(name, mom.maximum, mom.minimum, mom.mean, mom.mean_square), mom.finite


def pair_objective(params, name: str, theta: dict | None = None, *, mode: str = "value", transient=None,
                   periods=None, steps=None):
    """(J, finite, {name: dJ/dp}) of the pair; mode 'value', 'reverse' or 'forward' (as `objectives.band_values`)."""
    if name not in PAIR_OBJECTIVES:
        raise ParameterError(f"objective {name!r} is not available for gear_pair: choose one of {', '.join(PAIR_OBJECTIVES)}")
    n, tr, rec = _counts(params, transient, periods, steps)
    theta = {} if theta is None else {k: jnp.asarray(float(v)) for k, v in theta.items()}
    arrays = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.float64), params)
    f = lambda th: _pair_value(name, n, tr, rec, arrays, th)  # noqa: E731
    if mode == "value" or not theta:
        v, ok = f(theta)
        return float(v), bool(ok), {k: 0.0 for k in theta}
    if mode == "reverse":
        (v, ok), g = jax.value_and_grad(f, has_aux=True)(theta)
        return float(v), bool(ok), {k: float(a) for k, a in g.items()}
    out = {}
    for k in theta:
        (v, ok), (dv, _) = jax.jvp(f, (theta,), ({q: jnp.asarray(1.0 if q == k else 0.0) for q in theta},))
        out[k] = float(dv)
    return float(v), bool(ok), out
