"""Results that cannot go stale: every result carries a stamp, the rule finds what changed, the docs are current."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from jaxgear.io import stamp, write_json, write_netcdf
from jaxgear.io.provenance import set_command_line, version

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
import refresh  # noqa: E402

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _figure(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxgear.plot import save_figure

    fig, ax = plt.subplots(layout="constrained")
    ax.plot([0, 1])
    return save_figure(fig, path, text="jaxgear test figure")


def test_every_result_format_carries_a_stamp_that_the_rule_reads_back(tmp_path):
    set_command_line(["simulate", "--rpm", "4246"])
    try:
        made = [write_netcdf(xr.Dataset({"x": ("t", np.arange(3.0))}), tmp_path / "r.nc"),
                write_json({"J": 1.0}, tmp_path / "r.json"),
                *(_figure(tmp_path / f"f.{ext}") for ext in ("png", "svg", "pdf"))]
    finally:
        set_command_line(None)
    for path in made:
        s = stamp.read(path)
        assert s is not None, path
        assert s["version"] == version() and s["program"] == "jaxgear"
        assert s["settings"] == stamp.settings_hash(["jaxgear", "simulate", "--rpm", "4246"])
        assert "jaxgear.io.stamp" in s["code"] and "jaxgear.plot" in s["code"] or path.suffix in (".nc", ".json")
        assert stamp.stale(s, ["jaxgear", "simulate", "--rpm", "4246"]) == []
        # other settings, another version, changed code: each is a rerun, and says which
        assert stamp.stale(s, ["jaxgear", "simulate", "--rpm", "4247"]) == [
            "made with other settings than `jaxgear simulate --rpm 4247`"]
        assert stamp.stale(dict(s, version="0.0.1")) == [f"made by jaxgear 0.0.1, this is {version()}"]
        changed = dict(s, code=dict(s["code"], **{"jaxgear.io.stamp": "0" * 16}))
        assert stamp.stale(changed) == ["code changed since: jaxgear.io.stamp"]
        gone = dict(s, code=dict(s["code"], **{"jaxgear.no_such_module": s["code"]["jaxgear.io.stamp"]}))
        assert stamp.stale(gone) == ["code changed since: jaxgear.no_such_module"]
    assert stamp.stale(None) and stamp.read(_figure_without_stamp(tmp_path)) is None


def _figure_without_stamp(tmp_path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    fig.savefig(tmp_path / "plain.png")
    plt.close(fig)
    return tmp_path / "plain.png"


def test_the_code_hash_follows_the_code_not_the_prose(tmp_path):
    src = tmp_path / "m.py"
    src.write_text('"""Module doc."""\n\ndef f(x):\n    """Doc."""\n    return 2 * x  # why\n')
    base = stamp.code_hash(src)
    src.write_text('"""Another doc."""\n\n\ndef f(x):\n    """Other words."""\n    return 2 * x  # said otherwise\n')
    assert stamp.code_hash(src) == base  # docstrings, comments and blank lines are prose
    src.write_text('"""Module doc."""\n\ndef f(x):\n    """Doc."""\n    return 3 * x\n')
    assert stamp.code_hash(src) != base
    src.write_text('def f(x):\n    return 2 * x\n')
    assert stamp.code_hash(src) == base  # without any docstring: the same code
    src.unlink()
    assert stamp.code_hash(src) is None


def test_refresh_reruns_a_study_when_its_settings_or_code_change_and_only_then(tmp_path, monkeypatch):
    """The rule of `make validate` on a study of a few milliseconds: a script that writes a JSON result."""
    script = tmp_path / "study.py"
    script.write_text("import sys\nfrom jaxgear.io import write_json\nwrite_json({'n': int(sys.argv[1])}, sys.argv[2])\n")
    out = tmp_path / "r.json"
    study = refresh.Study("tiny", (str(script), "3", str(out)), (str(out),), {}, 0.01)
    assert study.stale() == {str(out): ["missing"]}
    subprocess.run([sys.executable, str(script), "3", str(out)], check=True, cwd=tmp_path)
    assert study.stale() == {}
    assert json.loads(out.read_text())["n"] == 3
    other = refresh.Study("tiny", (str(script), "4", str(out)), (str(out),), {}, 0.01)
    assert other.stale() == {str(out): [f"made with other settings than `{script} 4 {out}`"]}
    script.write_text(script.read_text() + "# a comment changes nothing\n")
    assert study.stale() == {}
    script.write_text(script.read_text().replace("int(sys.argv[1])", "int(sys.argv[1]) + 1"))
    assert study.stale() == {str(out): [f"code changed since: {script.resolve().as_posix()}"]}


def _shown_in_docs() -> set[str]:
    shown = set()
    for doc in DOCS:
        for name in re.findall(r"figures/([A-Za-z0-9_.-]+\.png)", doc.read_text()):
            shown.add(f"docs/figures/{name}")
    return shown


def test_every_figure_of_the_docs_is_made_by_a_listed_study_and_every_one_is_shown():
    made = refresh.figures_shown()
    on_disk = {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs" / "figures").glob("*.png")}
    assert _shown_in_docs() <= set(made), "a figure the docs show has no study in examples/refresh.py"
    assert on_disk == set(made), "docs/figures/ holds a figure no study makes, or lacks one"


@pytest.mark.parametrize("figure", sorted(refresh.figures_shown()))
def test_every_figure_of_the_docs_is_current(figure):
    """The stamp rule on the committed figures: made by this version from these settings with today's code
    (after a change of code: `make validate` reruns what it touched)."""
    study = refresh.figures_shown()[figure]
    why = stamp.stale(stamp.read(ROOT / figure), study.command)
    assert why == [], f"{figure} is stale ({'; '.join(why)}): run make validate"


def test_the_validation_page_is_current_and_results_named_by_the_docs_are_where_they_exist():
    assert stamp.stale(stamp.read(ROOT / "docs" / "validation.md"), refresh.PAGE.command) == []
    named = set()
    for doc in DOCS:
        named |= set(re.findall(r"\b(results/[A-Za-z0-9_/.-]+\.(?:nc|json))", doc.read_text()))
    commands = {d: s.command for s in [*refresh.STUDIES, refresh.PAGE] for d in s.decides}
    for name in sorted(named):
        path = ROOT / name
        if path.exists() and name in commands:  # results/ is not committed: a clean clone has none of them
            assert stamp.stale(stamp.read(path), commands[name]) == [], name
