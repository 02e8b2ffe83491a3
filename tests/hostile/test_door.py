"""Contracts checked at the door: every command bounds its work, an axis is named once, a speed is refused by its
own option, a model of one's own meets the Model contract (its errors are its own), a config is not nested.

Every refusal here comes before any compile: the study a command would run is replaced by one that
fails the test if it is ever called.
"""

from pathlib import Path

import pytest

from jaxgear.cli import main
from jaxgear.params import MAX_CONFIG_DEPTH, config_depth

LIMIT = "the limit is 1e+11"


@pytest.fixture
def no_work(monkeypatch):
    """The studies the commands call: reaching one fails the test (the refusal had to come first)."""
    import jaxgear.studies.optimise as optimise
    import jaxgear.studies.orbits as orbits
    import jaxgear.studies.sensitivity as sensitivity
    import jaxgear.studies.simulation as simulation
    import jaxgear.studies.sweep as sweep

    def forbidden(*args, **kwargs):
        raise AssertionError("the command started its work before refusing")

    for module, name in ((orbits, "follow_branch"), (sensitivity, "sensitivity"), (optimise, "optimise"),
                         (sweep, "bifurcation"), (simulation, "simulate")):
        monkeypatch.setattr(module, name, forbidden)


def _refused(args, capsys, code=2):
    assert main(args) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "Warning" not in err, err
    return err


CONT = ["continuation", "--param", "rpm", "--values", "2000:3000", "--out", "c.nc"]
WORK = [
    ("continuation-period", [*CONT, "--period", "100000000"], "--period"),
    ("continuation-steps", [*CONT, "--steps", "1000000000"], "--steps"),
    ("continuation-transient", [*CONT, "--transient-periods", "1000000000000"], "--transient-periods"),
    ("continuation-points", [*CONT, "--max-points", "100000000"], "--max-points"),
    ("continuation-doubled", [*CONT, "--max-points", "300000", "--doubled-out", "d.nc"], "period-doubled"),
    ("continuation-sweep", [*CONT, "--sweep-points", "100000000"], "--sweep-points"),
    ("sensitivity-periods", ["sensitivity", "--rpm", "3000", "--periods", "1000000000000"], "--periods"),
    ("sensitivity-ensemble", ["sensitivity", "--rpm", "2000:4000:2000", "--method", "ensemble", "--members", "4096"],
     "--members"),
    ("optimise-evaluations", ["optimise", "--rpm", "3000", "--bounds", "1e7:1e9", "--max-evaluations", "1000000000",
                              "--out", "o.json"], "--max-evaluations"),
]


@pytest.mark.parametrize("args, option", [c[1:] for c in WORK], ids=[c[0] for c in WORK])
def test_every_command_bounds_its_work_before_it_starts(args, option, tmp_path, monkeypatch, no_work, capsys):
    monkeypatch.chdir(tmp_path)
    err = _refused(args, capsys)
    assert LIMIT in err and option in err, err
    assert not list(tmp_path.iterdir())


def test_an_ensemble_is_bounded_by_its_members(no_work, capsys):
    err = _refused(["sensitivity", "--rpm", "3000", "--method", "ensemble", "--members", "100000000"], capsys)
    assert "--members 100000000 is not allowed: an ensemble has 2 to 4096 members" in err


AXES = [
    ("bifurcation", ["bifurcation", "--rpm", "3000", "--param", "rpm", "--values", "1:2:3", "--out", "b.nc"],
     "--param rpm is the speed, which --rpm gives"),
    ("map", ["map", "--rpm", "3000:4000:2", "--param", "rpm", "--values", "1:2:3", "--out", "m.nc"],
     "--param rpm is the speed, which --rpm gives"),
    ("continuation", [*CONT, "--rpm", "3000"], "--rpm 3000 beside --param rpm"),
]


@pytest.mark.parametrize("args, message", [c[1:] for c in AXES], ids=[c[0] for c in AXES])
def test_an_axis_named_twice_is_refused_before_the_work(args, message, no_work, capsys):
    assert message in _refused(args, capsys)


SPEEDS = [
    ("simulate", ["simulate", "--rpm", "1e-300", "--out", "s.nc"], "--rpm 1e-300"),
    ("bifurcation", ["bifurcation", "--rpm", "1e-300:1e-299:3", "--out", "b.nc"], "--rpm 1e-300"),
    ("sweep-values", ["bifurcation", "--param", "rpm", "--values", "1e-300:1:3", "--out", "b.nc"], "--values 1e-300"),
    ("sensitivity", ["sensitivity", "--rpm", "1e-300"], "--rpm 1e-300"),
    ("optimise", ["optimise", "--rpm", "1e-300", "--bounds", "1e7:1e9", "--out", "o.json"], "--rpm 1e-300"),
    ("map", ["map", "--rpm", "1e-300:1:2", "--param", "backlash", "--values", "1e-5:2e-5:2", "--out", "m.nc"],
     "--rpm 1e-300"),
    ("continuation", ["continuation", "--param", "rpm", "--values", "1e-300:3000", "--out", "c.nc"],
     "--values 1e-300"),
    ("continuation-rpm", ["continuation", "--param", "backlash", "--values", "1e-5:1e-4", "--rpm", "1e-300",
                          "--out", "c.nc"], "--rpm 1e-300"),
]


@pytest.mark.parametrize("args, option", [c[1:] for c in SPEEDS], ids=[c[0] for c in SPEEDS])
def test_a_speed_that_overflows_the_step_count_is_refused_by_its_own_option(args, option, tmp_path, monkeypatch,
                                                                            no_work, capsys):
    monkeypatch.chdir(tmp_path)
    err = _refused(args, capsys)
    assert err.startswith(f"error: {option} is not allowed") and "give speeds of at least" in err, err
    assert "steps =" not in err  # the user's value is named, not the count it made


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
# a model file of the user's: Ueda's oscillator of examples/own_model.py, changed below by a subclass
UEDA = (f"import sys\nsys.path.insert(0, {str(EXAMPLES)!r})\nimport equinox as eqx\nimport jax.numpy as jnp\n"
        "import jaxgear as jg\nfrom own_model import Ueda, UedaParams\n")
BROKEN = {
    "period": ("    def period(self, p):\n        return -1.0\n", "period() returns"),
    "period-nan": ("    def period(self, p):\n        return jnp.nan\n", "period() returns"),
    "shape": ("    def vector_field(self, t, y, p):\n        return jnp.zeros(3)\n", "vector_field() returns shape (3,)"),
    "state-inf": ("    def initial_state(self, p):\n        return jnp.array([jnp.inf, 0.0])\n",
                  "initial_state() returns non-finite values"),
    "state-2d": ("    def initial_state(self, p):\n        return jnp.zeros((2, 2))\n", "must be a 1-D state vector"),
    "observables": ("    observables = 'x'\n", "observables must be a tuple of one or more output names"),
    "observe": ("    def observe(self, t, y, p):\n        return y, y\n", "output_values() gives values of shape (2,)"),
    "state-list": ("    def initial_state(self, p):\n        return [1.0, 0.0]\n", "initial_state() returns list"),
    "state-int": ("    def initial_state(self, p):\n        return jnp.array([1, 0])\n",
                  "initial_state() returns int64 values: the state must be float64"),
    "state-complex": ("    def initial_state(self, p):\n        return jnp.array([1.0 + 1j, 0.0])\n",
                      "they must be real numbers"),
    "field-tuple": ("    def vector_field(self, t, y, p):\n        return (y[1], -y[0])\n", "vector_field() returns tuple"),
    "period-text": ("    def period(self, p):\n        return '2pi'\n", "period() returns '2pi'"),
    "observables-twice": ("    observables = ('x', 'x')\n", "observable 'x' is named twice"),
    "observe-lists": ("    def observe(self, t, y, p):\n        return [y[0]], [y[1]]\n",
                      "observe() does not give (values, rates) arrays"),
    "raises": ("    def vector_field(self, t, y, p):\n        return undefined_name * y\n",
               "in your model, NameError: name 'undefined_name' is not defined (own.py, line {line})"),
}


def _line_of(path, text):
    return next((i for i, line in enumerate(path.read_text().splitlines(), 1) if text in line), None)


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_model_that_breaks_the_contract_is_refused_naming_the_method(case, tmp_path, monkeypatch, no_work, capsys):
    body, message = BROKEN[case]
    (tmp_path / "own.py").write_text(UEDA + "\n\nclass Bad(Ueda):\n" + body)
    monkeypatch.chdir(tmp_path)
    message = message.format(line=_line_of(tmp_path / "own.py", "undefined_name"))
    assert message in _refused(["simulate", "--model", "own.py:Bad", "--out", "s.nc"], capsys)
    assert not (tmp_path / "s.nc").exists()


def test_a_model_without_the_contracts_methods_is_refused_naming_one(tmp_path, monkeypatch, no_work, capsys):
    (tmp_path / "own.py").write_text(UEDA + "\n\nclass Bare(jg.Model):\n    params: UedaParams = "
                                     "eqx.field(default_factory=UedaParams)\n")
    monkeypatch.chdir(tmp_path)
    err = _refused(["simulate", "--model", "own.py:Bare", "--out", "s.nc"], capsys)
    assert "model Bare does not define initial_state" in err


def test_a_model_without_parameters_is_refused(tmp_path, monkeypatch, no_work, capsys):
    (tmp_path / "own.py").write_text(UEDA + "\n\nclass NoParams(jg.Model):\n    observables = ('x',)\n"
                                     "    def vector_field(self, t, y, p):\n        return y\n"
                                     "    def initial_state(self, p):\n        return jnp.zeros(2)\n"
                                     "    def period(self, p):\n        return 1.0\n")
    monkeypatch.chdir(tmp_path)
    assert "has no parameters with defaults" in _refused(["simulate", "--model", "own.py:NoParams", "--out", "s.nc"],
                                                         capsys)


@pytest.mark.parametrize("raising, message", [
    ("raise SystemExit(5)", "in your model, SystemExit: 5"),
    ("raise Unprintable()", "in your model, Unprintable: (an unprintable Unprintable)"),
], ids=["sys-exit", "unprintable"])
def test_what_the_users_code_raises_when_traced_is_one_line_of_theirs(raising, message, tmp_path, monkeypatch, capsys):
    body = ("class Unprintable(Exception):\n    def __str__(self):\n        raise RuntimeError('no words')\n\n\n"
            "class Late(Ueda):\n    def vector_field(self, t, y, p):\n        if not isinstance(y, np.ndarray):\n"
            f"            {raising}\n        return Ueda.vector_field(self, t, y, p)\n")
    (tmp_path / "own.py").write_text(UEDA + "import numpy as np\n\n\n" + body)
    monkeypatch.chdir(tmp_path)
    err = _refused(["simulate", "--model", "own.py:Late", "--transient-periods", "2", "--periods", "2", "--steps", "64",
                    "--out", "s.nc"], capsys)
    assert message in err, err


def test_a_config_that_is_a_pipe_is_refused_not_waited_on(tmp_path, capsys):
    import os

    os.mkfifo(tmp_path / "p.toml")
    err = _refused(["params", "--config", str(tmp_path / "p.toml")], capsys)
    assert "p.toml" in err


def test_an_error_at_import_names_the_file_and_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "own.py").write_text("x = 1\n\nraise RuntimeError('half written')\n")
    monkeypatch.chdir(tmp_path)
    err = _refused(["simulate", "--model", "own.py:X", "--out", "s.nc"], capsys)
    assert "could not be loaded: RuntimeError: half written (own.py, line 3)" in err


def test_an_interrupt_during_the_import_is_exit_130_in_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "own.py").write_text("raise KeyboardInterrupt\n")
    monkeypatch.chdir(tmp_path)
    err = _refused(["simulate", "--model", "own.py:X", "--out", "s.nc"], capsys, code=130)
    assert err.startswith("error: interrupted (Ctrl-C)")


def test_an_error_of_the_users_code_found_only_when_compiled_is_still_theirs(tmp_path, monkeypatch, capsys):
    """Eager evaluation at the door passes; the sweep's trace meets `float()` of a tracer in the user's line."""
    body = "    def vector_field(self, t, y, p):\n        k = float(p.damping)\n        return Ueda.vector_field(self, t, y, p) * k / k\n"
    (tmp_path / "own.py").write_text(UEDA + "\n\nclass Late(Ueda):\n" + body)
    monkeypatch.chdir(tmp_path)
    err = _refused(["simulate", "--model", "own.py:Late", "--transient-periods", "2", "--periods", "2",
                    "--steps", "64", "--out", "s.nc"], capsys)
    line = _line_of(tmp_path / "own.py", "float(p.damping)")
    assert err.startswith("error: in your model, ") and f"(own.py, line {line})" in err, err
    assert "internal error" not in err


@pytest.mark.parametrize("text", ["backlash = " + "[" * 100000 + "]" * 100000,
                                  "x = " + "{a = " * 5000 + "1" + "}" * 5000],
                         ids=["arrays", "inline-tables"])
def test_a_config_nested_without_limit_is_refused_before_it_is_parsed(text, tmp_path, capsys):
    (tmp_path / "p.toml").write_text(text + "\n")
    err = _refused(["params", "--config", str(tmp_path / "p.toml")], capsys)
    assert f"more than the {MAX_CONFIG_DEPTH} any parameter file needs" in err and "RecursionError" not in err


def test_the_nesting_count_skips_strings_and_comments():
    assert config_depth('a = "[[[[[[[[[["\nb = \'{{{{{{{{{\'\nc = """\n[[[[[[[[[[\n"""  # [[[[[[[[[[\n') == 0
    assert config_depth('note = """x \\""" [[[[[[[[[[[[ """\nb = [1]') == 1  # an escaped quote inside
    assert config_depth("note = \'\'\'x\'\'\'\'\nb = [[1]]") == 2  # a literal string ending in its own quote
    assert config_depth('a = "x\\"[[[["') == 0
    assert config_depth("[[t]]\nx = [[1], [2]]\ny = {a = {b = 1}}") == 2
