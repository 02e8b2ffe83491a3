"""Time integrators: the classical RK4 as a diffrax solver, and the lookup of solvers by name.

Diffrax ships no classical fourth-order Runge-Kutta; it is the default here
because, for this lightly damped stiff-oscillatory system, its stability
interval on the imaginary axis (|h omega| < 2.83) is the widest per stage of the
explicit methods at hand, and the step is set by stability, not accuracy
(docs/integration.md).
"""

from collections.abc import Callable
from typing import ClassVar

import diffrax
import numpy as np
from diffrax._local_interpolation import LocalLinearInterpolation
from diffrax._solver.runge_kutta import AbstractERK, ButcherTableau

_rk4_tableau = ButcherTableau(
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    b_error=np.zeros(4),
    c=np.array([0.5, 0.5, 1.0]),
)


class _StepLinearInterpolation(LocalLinearInterpolation):
    @classmethod
    def from_k(cls, *, t0, t1, y0, y1, k):
        del k
        return cls(t0=t0, t1=t1, y0=y0, y1=y1)


class RK4(AbstractERK):
    """Classical 4th-order Runge-Kutta (4 stages, no error estimate: fixed steps only).

    Dense output is linear between steps, so save only at step points (jaxgear's
    drivers always do).
    """

    tableau: ClassVar[ButcherTableau] = _rk4_tableau
    interpolation_cls: ClassVar[Callable[..., LocalLinearInterpolation]] = _StepLinearInterpolation.from_k

    def order(self, terms):
        del terms
        return 4


FIXED_STEP = {"rk4": RK4, "tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}
ADAPTIVE = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}
STAGES = {"rk4": 4, "tsit5": 6, "dopri5": 6, "dopri8": 12}  # vector-field evaluations per step (FSAL counted once)


def get_solver(name: str, adaptive: bool):
    table = ADAPTIVE if adaptive else FIXED_STEP
    if name not in table:
        kind = "adaptive" if adaptive else "fixed-step"
        raise ValueError(f"solver = {name!r} is not available {kind}: choose one of {', '.join(table)}")
    return table[name]()
