"""Model registry: what a sweep needs to know about a model, for every model jaxgear ships.

A model is a vector field `f(t, y, args)`, a parameter class, and the few
functions below. To add one, write `models/<name>.py` (parameters as a
`ParameterSet`, an `assemble`, a `vector_field`, an `observe`) and register a
`ModelSpec` in `MODELS`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxgear.models import gear_pair, twospeed


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """Everything the sweep engine needs of a model (all functions pure; arrays in, arrays out).

    assemble(params, gear, rpm) -> args; observe(t, y, args) -> (X (k,), Xdot (k,)) dimensionless;
    period(args) -> stroboscopic period (s or tau); forcing_rate(args) -> rad per unit time of the
    phase that must stay continuous in a continuation; steps/transient/record: host-side defaults.
    """

    name: str
    params_cls: type
    has_speed: bool  # whether the model has an input speed in rpm (the twospeed model)
    observables: Callable[[int], tuple[str, ...]]
    assemble: Callable[[Any, int, Any], Any]
    vector_field: Callable
    observe: Callable
    initial_state: Callable
    period: Callable
    forcing_rate: Callable
    perturb: Callable  # (args, y0, key) -> y0 + random perturbation within a few backlash widths
    steps_per_period: Callable[[Any, int, np.ndarray], np.ndarray]
    transient_periods: Callable[[Any, int, np.ndarray, bool], np.ndarray]
    record_periods: Callable[[Any, int], int]
    bound: float  # |X| beyond this is a divergence
    tangent_start: Callable  # (args) -> initial tangent for the maximal Lyapunov exponent
    tangent_project: Callable  # (v, args) -> v with neutral directions removed
    tangent_norm: Callable  # (v, args) -> scaled v whose Euclidean norm measures growth
    chaos_threshold: Callable  # (mle, mle_per_period) -> bool: chaotic


# --- twospeed ---------------------------------------------------------------

def _ts_observe(t, y, m):
    ms = twospeed.mesh_state(t, y[: twospeed.N_DOF], y[twospeed.N_DOF :], m)
    return ms.x / m.backlash, ms.xdot / (m.backlash * m.omega_c)


def _ts_perturb(m, y0, key):
    a, b = jax.random.split(key)
    dx = jax.random.uniform(a, (2,), minval=-2.0, maxval=2.0) * m.backlash
    dv = jax.random.uniform(b, (2,), minval=-1.0, maxval=1.0) * m.backlash * m.omega_c
    # displace each mesh along its own gradient: delta x_mj = dx_j (the G_j are nearly orthogonal)
    Ginv = jnp.linalg.pinv(m.G)  # (20, 2)
    y = y0 + jnp.concatenate([Ginv @ dx, Ginv @ dv])
    return twospeed.remove_rigid_motion(y, m)


def _ts_steps(p, gear, rpm):
    from jaxgear.simulate import steps_per_period

    return np.array([steps_per_period(p, gear, float(r)) for r in np.atleast_1d(rpm)], dtype=np.int64)


def _ts_transient(p, gear, rpm, continuation):
    # MODEL.md Sec. 5: max(0.1 s, 300 T) from the static equilibrium, max(20 ms, 200 T) per continuation step
    z = getattr(p, f"pinion_teeth_{gear}")
    T = 60.0 / (z * np.atleast_1d(np.asarray(rpm, dtype=float)))
    seconds, periods = (0.02, 200) if continuation else (0.1, 300)
    return np.maximum(periods, np.ceil(seconds / T - 1e-9)).astype(np.int64)


def _ts_record(p, gear):
    from jaxgear.simulate import record_periods

    return record_periods(p, gear)


TWOSPEED = ModelSpec(
    name="twospeed",
    params_cls=twospeed.Params,
    has_speed=True,
    observables=lambda gear: (f"Xm{gear}", "Xm0"),
    assemble=lambda p, gear, rpm: twospeed.assemble(p, gear, rpm),
    vector_field=twospeed.vector_field,
    observe=_ts_observe,
    initial_state=twospeed.static_equilibrium,
    period=lambda m: m.mesh_period,
    forcing_rate=lambda m: m.mesh_frequency[0],
    perturb=_ts_perturb,
    steps_per_period=_ts_steps,
    transient_periods=_ts_transient,
    record_periods=_ts_record,
    bound=1e4,
    tangent_start=lambda m: jnp.concatenate([m.G[0] / jnp.sum(m.G[0] ** 2) * m.backlash, jnp.zeros(twospeed.N_DOF)]),
    tangent_project=twospeed.project_tangent,
    tangent_norm=twospeed.scaled_tangent,
    # MODEL.md Sec. 6: regular motion gives -4 to -60 1/s with finite-time scatter of ~10 1/s
    chaos_threshold=lambda mle, per_period: (per_period > 0.01) & (mle > 50.0),
)

# --- gear_pair ----------------------------------------------------------------


def _gp_perturb(m, y0, key):
    a, b = jax.random.split(key)
    return y0 + jnp.stack([jax.random.uniform(a, minval=-2.0, maxval=2.0), jax.random.uniform(b, minval=-1.0, maxval=1.0)])


GEAR_PAIR = ModelSpec(
    name="gear_pair",
    params_cls=gear_pair.GearPairParams,
    has_speed=False,
    observables=lambda gear: ("X",),
    assemble=lambda p, gear, rpm: gear_pair.assemble(p),
    vector_field=gear_pair.vector_field,
    observe=gear_pair.observe,
    initial_state=gear_pair.static_equilibrium,
    period=lambda m: m.period,
    forcing_rate=lambda m: m.frequency,
    perturb=_gp_perturb,
    steps_per_period=lambda p, gear, rpm: np.full(np.shape(np.atleast_1d(rpm)), 128, dtype=np.int64),
    transient_periods=lambda p, gear, rpm, cont: np.full(np.shape(np.atleast_1d(rpm)), 150 if cont else 300, dtype=np.int64),
    record_periods=lambda p, gear: 128,
    bound=1e6,
    tangent_start=lambda m: jnp.array([1.0, 0.0]),
    tangent_project=lambda v, m: v,
    tangent_norm=lambda v, m: v,
    chaos_threshold=lambda mle, per_period: per_period > 0.01,
)

MODELS = {spec.name: spec for spec in (TWOSPEED, GEAR_PAIR)}


def get_model(name: str) -> ModelSpec:
    from jaxgear.params import ParameterError

    if name not in MODELS:
        raise ParameterError(f"model = {name!r} does not exist: choose one of {', '.join(MODELS)}")
    return MODELS[name]


__all__ = ["ModelSpec", "MODELS", "get_model", "TWOSPEED", "GEAR_PAIR"]
