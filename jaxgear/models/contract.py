"""A model of one's own, checked at the door, and its errors reported as its own.

When a command is given `--model file.py:Class` (or `module:Class`), or a tool of the Python API a
`Model` instance of one's own (`as_model`), before any work:

* the class defines every method `jaxgear.Model` leaves abstract (`vector_field`,
  `initial_state`, `period`, `observables`);
* at its operating point, `period(args)` is finite and positive;
* `initial_state(args)` is a finite 1-D array, and `vector_field(0, y0, args)` a finite array of
  the same shape;
* `observables` names at least one output, every name is found among `outputs`, and
  `output_values(0, y0, args)` gives one finite value per output.

A broken contract is one line naming the method (exit 2). An exception raised inside the user's
code, here or later in the work (its import, its vector field traced by a sweep, its
observables), is reported as the user's: the file, the line, and the exception's one line
(`user_error`: 'NameError: name 'k' is not defined (my_gearbox.py, line 12)'), exit 2, never "internal error".
"""

from __future__ import annotations

import dataclasses
import sys
import traceback
import warnings
from pathlib import Path

import numpy as np

from jaxgear.models.base import Model
from jaxgear.params import ParameterError

__all__ = ["check_class", "check_contract", "first_line", "user_error", "USER_MODULE_PREFIX"]

USER_MODULE_PREFIX = "jaxgear_user_model_"  # the module name `jaxgear.models` gives a loaded model file


def _is_own(m: Model) -> bool:
    from jaxgear.models import MODELS  # the registry imports this module

    return type(m) not in MODELS.values()


def _array(value, method: str, what: str, *, state: bool = False) -> np.ndarray:
    """`value` as a float64 array, or a one-line refusal naming `method`: an array (not a list or tuple), real,
    finite; a state must be float64 already (the integrators carry it in float64)."""
    if not hasattr(value, "shape") or not hasattr(value, "dtype"):
        raise ParameterError(f"{method} returns {type(value).__name__}: it must return an array (jnp.array), "
                             f"not a list, tuple or number ({what})")
    kind = np.dtype(value.dtype).kind
    if kind not in "fiub":
        raise ParameterError(f"{method} returns {value.dtype} values: they must be real numbers ({what})")
    if state and value.dtype != np.float64:
        raise ParameterError(f"{method} returns {value.dtype} values: the state must be float64 "
                             f"(jnp.asarray(..., dtype=float)) ({what})")
    a = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{method} returns non-finite values at the operating point ({what})")
    return a


def check_class(cls: type[Model]) -> None:
    """Refuse a model class of one's own that leaves a method of the contract undefined, naming it."""
    from jaxgear.models import MODELS

    if cls in MODELS.values():
        return
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise ParameterError(f"model {cls.__name__} does not define {missing[0]}: a Model must define vector_field, "
                             "initial_state, period and observables (docs/models.md)")
    field = getattr(cls, "__dataclass_fields__", {}).get("params")
    if field is None or field.default_factory is dataclasses.MISSING:
        raise ParameterError(f"model {cls.__name__} has no parameters with defaults: declare them as "
                             f"`params: MyParams = eqx.field(default_factory=MyParams)` (docs/models.md)")


def check_contract(m: Model) -> None:
    """Refuse, naming the method, a model of one's own that breaks the `Model` contract (a no-op for jaxgear's)."""
    if not _is_own(m):
        return
    where = f"model {type(m).__name__}"
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # the user's own arithmetic warnings: the refusal below says what is wrong
        _check_members(m, where)


def _check_members(m: Model, where: str) -> None:
    args = m.prepare(m.arrays())
    period = m.period(args)
    try:
        T = np.asarray(period, dtype=float)
    except (TypeError, ValueError):
        T = None
    if T is None or T.shape != () or not (np.isfinite(T) and T > 0):
        raise ParameterError(f"{where}: period() returns {period!r} at its operating point: it must be one finite "
                             "number > 0 (the forcing period)")
    y0 = _array(m.initial_state(args), f"{where}: initial_state()", "the state at t = 0", state=True)
    if y0.ndim != 1 or y0.size == 0:
        raise ParameterError(f"{where}: initial_state() returns shape {y0.shape}: it must be a 1-D state vector")
    f = _array(m.vector_field(0.0, y0, args), f"{where}: vector_field()", "dy/dt at the initial state")
    if f.shape != y0.shape:
        raise ParameterError(f"{where}: vector_field() returns shape {f.shape} for a state of shape {y0.shape}: "
                             "dy/dt must have the state's shape")
    names = m.observables
    if isinstance(names, str) or not names or not all(isinstance(n, str) and n for n in names):
        raise ParameterError(f"{where}: observables must be a tuple of one or more output names, got {names!r}")
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise ParameterError(f"{where}: observable {twice[0]!r} is named twice: give each observable once")
    missing = [n for n in names if n not in m.outputs]
    if missing:
        raise ParameterError(f"{where}: observable {missing[0]!r} is not among its outputs {tuple(m.outputs)}")
    try:
        values, rates = m.output_values(0.0, y0, args)
    except (TypeError, ValueError) as err:
        if user_error(err) is not None:
            raise  # raised in the user's own lines: reported there, with its line
        text = first_line(err) or type(err).__name__
        raise ParameterError(f"{where}: observe() does not give (values, rates) arrays of one entry per observable "
                             f"at the initial state ({text})") from None
    for what, got in (("values", values), ("rates", rates)):
        out = _array(got, f"{where}: output_values()", f"the outputs' {what} at the initial state")
        if out.shape != (len(m.outputs),):
            raise ParameterError(f"{where}: output_values() gives {what} of shape {out.shape} for the "
                                 f"{len(m.outputs)} outputs {tuple(m.outputs)} (observe() gives one value and one rate "
                                 "per observable)")


def _user_files() -> set[str]:
    return {str(Path(mod.__file__).resolve()) for name, mod in list(sys.modules.items())
            if name.startswith(USER_MODULE_PREFIX) and getattr(mod, "__file__", None)}


def first_line(err: BaseException) -> str:
    """The exception's message, first line; its type's name where its `__str__` fails (a user's exception may)."""
    try:
        text = str(err).strip()
    except Exception:
        return f"(an unprintable {type(err).__name__})"
    return text.splitlines()[0] if text else ""


def user_error(err: BaseException) -> str | None:
    """'Type: message (file, line N)' when `err` was raised inside a loaded model file of the user's, else None."""
    files = _user_files()
    if not files:
        return None
    where = None
    if isinstance(err, SyntaxError) and err.filename and str(Path(err.filename).resolve()) in files:
        where, text = (err.filename, err.lineno), err.msg
    else:
        for frame in traceback.extract_tb(err.__traceback__):
            if str(Path(frame.filename).resolve()) in files:
                where = (frame.filename, frame.lineno)  # the innermost frame in the user's file
        text = first_line(err)
    if where is None:
        return None
    return f"{type(err).__name__}{': ' + text if text else ''} ({Path(where[0]).name}, line {where[1]})"
