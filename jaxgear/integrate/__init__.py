"""The numerics: diffrax solvers stepped by jaxgear's loops (the one stepping engine).

* `solvers`: the classical RK4 as a diffrax solver; lookup by name.
* `step`: `Stepper`, one fixed step of a solver (the only caller of `solver.step`).
* `running`: running extrema and moments; tangent renormalisation.
* `loops`: `advance`, `settle` (a transient that ends once the section repeats), `record`, `moments` (differentiable), `switched` (hybrid systems).
* `lanes`: the lane-major layout of a batch ((n, L) states, one shared GEMM per stage).
* `adaptive`: error-controlled integration by `diffrax.diffeqsolve`, sampled on a grid.

Model-agnostic: every function takes a vector field `f(t, y, args)` (diffrax's convention)
and the arrays it reads.
"""

from jaxgear.integrate import lanes
from jaxgear.integrate.adaptive import Sampled, sampled_solve
from jaxgear.integrate.loops import Record, advance, moments, record, settle, switched
from jaxgear.integrate.running import Moments
from jaxgear.integrate.solvers import RK4, get_solver
from jaxgear.integrate.step import Stepper

__all__ = ["RK4", "get_solver", "Stepper", "Moments", "Record", "advance", "settle", "record", "moments", "switched",
           "Sampled", "sampled_solve", "lanes"]
