"""The lane-major layout: a batch of L operating points held as (n, L) arrays and stepped as one system.

`vmap` of a point's vector field turns each of its small operations into a batched one: the
transmission's RK4 stage became 38 small XLA ops (20 fusions, 16 tiny dots). Held lane-major,
a batch's state is one (n, L) array and its vector field is written as

    dy/dt = [ y[copies] ;  A y + c + B phi(t, P y, theta) ]

(the kinematic rows copy state components, e.g. qdot; the dynamic rows are linear plus a
nonlinear force of a few projections z = P y), so that each stage is one shared GEMM
[A; P] Y of shape (r + p, n) x (n, L), an elementwise force phi on (p, L) arrays and a small
GEMM B phi (for one lane a sum of B's columns, which XLA fuses into the stage). A coefficient of the linear part that differs between the lanes (the support
stiffness of a 2-D map) stays inside the GEMM by an affine split: A = A_0 + sum_k theta_k A_k
with the A_k stacked under A_0, and theta_k (L,) weighting their rows of the product.

A model opts in with `Model.lane_form(args, coefficients)` (its `LaneForm` at one point) and
`Model.lane_dependence(name)` (how a swept leaf enters it); `pack` turns the forms of a batch,
computed by `vmap`, into the `Lanes` the vector field `field` reads. The loops of
`integrate.loops` step it unchanged (diffrax's RK4 broadcasts t, h of shape (L,) against
(n, L) states); `record(..., lanes=True)` reduces per lane. See docs/performance.md.
"""

from __future__ import annotations

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

__all__ = ["LaneForm", "Lanes", "pack", "field", "observe", "DEPENDENCE"]

# How a swept leaf enters a model's lane form (`Model.lane_dependence`):
#   "forcing": only the constant c and the force's arrays theta (the matrices are shared);
#   "affine": as the coefficient of its name in `LaneForm.coefficients` (kept in the GEMM);
#   "general": anywhere (the batch vmaps the point's vector field instead).
DEPENDENCE = ("forcing", "affine", "general")


class LaneForm(eqx.Module):
    """One point's vector field as dy/dt = [y[copies]; A y + c + B phi(t, P y, theta)].

    `copies` (static): the first rows of dy/dt are y[copies]; `linear` A (r, n), `constant`
    c (r,), `injection` B (r, f), `projection` P (p, n): the rest. `forcing` theta: the arrays
    `force(t, z, theta) -> (f, L)` reads, which must be written for lanes-last arrays (t (L,),
    z (p, L), every leaf of theta with a trailing lane axis); `observe(t, z, theta)` -> (values
    (k, L), rates (k, L)) likewise, from z = P y. `coefficients[name] = (theta_k, A_k)`: the
    part theta_k A_k of A that a swept leaf of that name scales (only those asked for).
    """

    copies: tuple[int, ...] = eqx.field(static=True)
    linear: Float[Array, "r n"]
    constant: Float[Array, " r"]
    injection: Float[Array, "r f"]
    projection: Float[Array, "p n"]
    forcing: PyTree[Any]
    force: Callable = eqx.field(static=True)
    observe: Callable = eqx.field(static=True)
    coefficients: dict = eqx.field(default_factory=dict)


class Lanes(eqx.Module):
    """A batch of L points in the lane-major layout: shared matrices, per-lane vectors (trailing axis L)."""

    copies: tuple[int, ...] = eqx.field(static=True)
    gemm: Float[Array, "m n"]  # [A_0; A_1; ...; A_K; P], shared by the lanes
    weights: Float[Array, "K L"]  # theta_k of each lane for the stacked A_k
    constant: Float[Array, "r L"]
    injection: Float[Array, "r f"]
    forcing: PyTree[Any]  # leaves (..., L)
    force: Callable = eqx.field(static=True)
    observe_fn: Callable = eqx.field(static=True)

    @property
    def rows(self) -> int:
        return self.constant.shape[0]

    @property
    def n_coefficients(self) -> int:
        return self.weights.shape[0]


def _lanes_last(tree):
    return jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, 0, -1), tree)


def pack(forms: LaneForm, varying: tuple[str, ...] = ()) -> Lanes:
    """`Lanes` from the forms of a batch (every leaf with a leading lane axis, e.g. from `vmap`).

    The matrices are taken from lane 0: the model's `lane_dependence` promises they are the
    same in every lane except for the coefficients named in `varying`, which are taken out
    of lane 0's A (A_0 = A - sum_k theta_k A_k) and stacked under it, weighted per lane.
    """
    first = jax.tree_util.tree_map(lambda a: a[0], (forms.linear, forms.injection, forms.projection))
    base, injection, projection = first
    blocks, weights = [], []
    for name in varying:
        theta, A_k = forms.coefficients[name]
        base = base - theta[0] * A_k[0]
        blocks.append(A_k[0])
        weights.append(theta)
    gemm = jnp.concatenate([base, *blocks, projection], axis=0)
    n_lanes = forms.constant.shape[0]
    return Lanes(
        copies=forms.copies,
        gemm=gemm,
        weights=jnp.stack(weights) if weights else jnp.zeros((0, n_lanes)),
        constant=forms.constant.T,
        injection=injection,
        forcing=_lanes_last(forms.forcing),
        force=forms.force,
        observe_fn=forms.observe,
    )


def _linear_and_projection(Y, lanes: Lanes):
    Z = lanes.gemm @ Y
    r = lanes.rows
    acc = Z[:r]
    for k in range(lanes.n_coefficients):
        acc = acc + lanes.weights[k] * Z[(k + 1) * r : (k + 2) * r]
    return acc, Z[(lanes.n_coefficients + 1) * r :]


def field(t: Float[Array, " L"], Y: Float[Array, "n L"], lanes: Lanes) -> Float[Array, "n L"]:
    """dY/dt of the batch (diffrax's convention f(t, y, args)), one column per lane."""
    acc, z = _linear_and_projection(Y, lanes)
    return jnp.concatenate([Y[jnp.asarray(lanes.copies)], acc + lanes.constant + _inject(lanes, z, t)], axis=0)


def _inject(lanes: Lanes, z, t):
    """B phi(t, z, theta). One lane (a continuation chain, a point alone) takes it as a sum of the few columns of
    B: XLA fuses that into the stage (4 operations fewer per RK4 step, ~10 % of it) where a product is an op of
    its own; from two lanes on XLA would copy the force into each row's sum (2x slower), so it stays a GEMM."""
    phi = lanes.force(t, z, lanes.forcing)
    if z.shape[-1] != 1:
        return lanes.injection @ phi
    B = lanes.injection
    out = B[:, :1] * phi[:1]
    for j in range(1, B.shape[1]):
        out = out + B[:, j : j + 1] * phi[j : j + 1]
    return out


def observe(t, Y, lanes: Lanes):
    """The model's observables of every lane: (values (k, L), rates (k, L))."""
    z = lanes.gemm[(lanes.n_coefficients + 1) * lanes.rows :] @ Y
    return lanes.observe_fn(t, z, lanes.forcing)
