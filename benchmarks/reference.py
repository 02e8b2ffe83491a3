"""A tight-tolerance reference trajectory: scipy's DOP853 on jaxgear's own (jitted) vector field.

Used by the step-size study and by the tests; independent of diffrax.
"""

import jax
import numpy as np
from scipy.integrate import solve_ivp

from jaxgear.models import twospeed


def dop853(model, y0, t_eval, *, t0=0.0, rtol=1e-11, atol=1e-14):
    """Integrate from t0 to t_eval[-1] with DOP853; returns (y at t_eval of shape (len(t_eval), 40), nfev)."""
    f = jax.jit(twospeed.vector_field)

    def rhs(t, y):
        return np.asarray(f(t, y, model))

    sol = solve_ivp(rhs, (float(t0), float(t_eval[-1])), np.asarray(y0), method="DOP853", t_eval=np.asarray(t_eval),
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y.T, sol.nfev
