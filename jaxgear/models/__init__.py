"""The models: one `Model` class each, and the registry the command line's `--model` reads.

* `base.Model`: the interface every tool reads (see its docstring).
* `twospeed.TwoSpeed`: the paper's 20-DOF two-speed transmission (default).
* `gear_pair.GearPair`: Kahraman and Singh's single-DOF spur pair with backlash.
* `synchronized`: the transmission through a gear shift (three modes joined by the synchronizer).

A model of your own needs no registration in Python (pass an instance to any tool); on the
command line `--model path/to/file.py:ClassName` or `--model package.module:ClassName` loads it.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from jaxgear.models.base import Model
from jaxgear.models.contract import USER_MODULE_PREFIX, check_class, check_contract
from jaxgear.models.gear_pair import GearPair
from jaxgear.models.twospeed import TwoSpeed
from jaxgear.params import ParameterError, ParameterSet

__all__ = ["Model", "TwoSpeed", "GearPair", "MODELS", "get_model", "as_model", "params_class"]

MODELS: dict[str, type[Model]] = {cls.name: cls for cls in (TwoSpeed, GearPair)}


def _load_external(spec: str) -> type[Model]:
    where, _, attr = spec.rpartition(":")
    try:
        if where.endswith(".py"):
            path = Path(where)
            if not path.is_file():
                raise ParameterError(f"model file '{where}' not found")
            name = f"{USER_MODULE_PREFIX}{abs(hash(str(path.resolve())))}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
    except ParameterError:
        raise
    except (Exception, SystemExit) as err:  # a user's file: any error in it (even sys.exit) is theirs to see, in one line
        text = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise ParameterError(f"model {spec!r} could not be loaded: {type(err).__name__}: {text}") from None
    cls = getattr(module, attr, None)
    if not (isinstance(cls, type) and issubclass(cls, Model)):
        raise ParameterError(f"model {spec!r}: {attr!r} is not a jaxgear Model class in {where}")
    return cls


def get_model(name: str | type[Model]) -> type[Model]:
    """The model class registered as `name`, or loaded from 'file.py:Class' / 'module:Class'."""
    if isinstance(name, type) and issubclass(name, Model):
        return name
    if isinstance(name, str) and ":" in name:
        return _load_external(name)
    if name not in MODELS:
        raise ParameterError(f"model = {name!r} does not exist: choose one of {', '.join(MODELS)} "
                             "(or give file.py:ClassName)")
    return MODELS[name]


def params_class(cls: type[Model]) -> type | None:
    """The `ParameterSet` class a model class's `params` field defaults to (None without a default)."""
    factory = cls.__dataclass_fields__["params"].default_factory
    return None if factory is None else type(factory())


def _class_of_params(params: ParameterSet) -> type[Model]:
    for cls in MODELS.values():
        if type(params) is params_class(cls):
            return cls
    raise ParameterError(f"no registered model takes {type(params).__name__}: pass a Model instance instead")


def as_model(obj=None, *, model: str | type[Model] | None = None, gear: int | None = None, rpm=None,
             need_speed: bool = False) -> Model:
    """A `Model` from what a tool was given: a model, parameters, or nothing (with `model`, `gear`, `rpm`).

    * a `Model`: used as it is, with `gear`/`rpm` applied if given;
    * a `ParameterSet`: the model that takes it (or `model`), built with `gear`/`rpm`;
    * a name ('twospeed', 'gear_pair', 'file.py:Class'), or None with `model` (default 'twospeed'):
      that model with its default parameters.
    `rpm` of a model without an input speed is refused in one line; with `need_speed`, so is a
    missing `rpm` when the model was not given as an instance (its speed would be a silent default).
    """
    if isinstance(obj, (str, type)):
        obj, model = None, obj
    if isinstance(obj, Model):
        m = obj
        if model is not None and get_model(model) is not type(m):
            raise ParameterError(f"model {model!r} does not match the {type(m).__name__} given")
        check_class(type(m))
        check_contract(m)  # a model of one's own, at the door of every tool (a no-op for jaxgear's)
    else:
        if obj is not None and not isinstance(obj, ParameterSet):
            raise ParameterError(f"expected a jaxgear Model or parameters, got {type(obj).__name__}")
        cls = get_model(model) if model is not None else (_class_of_params(obj) if obj is not None else TwoSpeed)
        expected = params_class(cls)
        if obj is not None and expected is not None and not isinstance(obj, expected):
            raise ParameterError(f"model {cls.name!r} takes {expected.__name__}, got {type(obj).__name__}")
        m = cls.create(obj)
    if need_speed and rpm is None and m.speed_axis is not None and not isinstance(obj, Model):
        raise ParameterError(f"rpm is required for the {m.name} model (input speed, rev/min)")
    changes = {}
    fields = set(m.__dataclass_fields__)
    if gear is not None:
        if "gear" not in fields:
            raise ParameterError(f"model {m.name!r} has no gear: drop --gear / gear=")
        changes["gear"] = gear
    if rpm is not None:
        if m.speed_axis is None:
            raise ParameterError(f"model {m.name!r} has no input speed: sweep a parameter with param/values instead")
        changes[m.speed_axis] = rpm
    return (m.replace(**changes) if changes else m).check_scalar()
