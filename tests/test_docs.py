"""The documentation site builds in strict mode, the tutorial notebook runs from top to bottom, and no doc
points outside the repository."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# What a reader of a checkout or of the site cannot follow: the specification's old file (it is the last
# part of docs/model.md now), the folder beside the checkout the paper's text lay in, an absolute path
# (POSIX, not a URL's //host/ nor a unit like N m/rad; or a Windows drive). A user's own directories where
# jaxgear writes (~/.cache/jaxgear) are not references and are allowed.
_OUTSIDE = (
    re.compile(r"MODEL\.md"),
    re.compile(r"\.\./shared\b"),
    re.compile(r"/work/"),
    re.compile(r"(?<![\w.~/:\\-])/(?:[\w.+-]+/)+[\w.+-]*"),
    re.compile(r"(?<!\w)[A-Za-z]:\\\w"),
)
_RELATIVE = re.compile(r"(?:\.\./)+[\w./-]*")  # resolved from the doc's folder: in the repository, and there


def _outside_references(text: str, doc: Path) -> list[str]:
    found = [m.group() for pattern in _OUTSIDE for m in pattern.finditer(text)]
    for m in _RELATIVE.finditer(text):
        target = (doc.parent / m.group()).resolve()
        if not target.is_relative_to(ROOT) or not target.exists():
            found.append(m.group())
    return found


def test_docs_build_strict(tmp_path):
    """`mkdocs build --strict` (warnings are errors) with the notebook as committed, not executed."""
    env = {k: v for k, v in os.environ.items() if k != "JAXGEAR_DOCS_EXECUTE"}
    env["NO_MKDOCS_2_WARNING"] = "1"
    site = tmp_path / "site"
    mkdocs = Path(sys.executable).parent / "mkdocs"
    run = subprocess.run([str(mkdocs), "build", "--strict", "--site-dir", str(site)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "WARNING" not in run.stderr, run.stderr
    for page in ("index.html", "tutorial/index.html", "sweeps/index.html", "validation/index.html"):
        assert (site / page).is_file(), page
    api = (site / "api" / "index.html").read_text()
    assert "jaxgear" in api
    params = (site / "api" / "params" / "index.html").read_text()
    assert 'id="jaxgear.params.Params"' in params
    studies = (site / "api" / "studies" / "index.html").read_text()
    for name in ("sweep.bifurcation", "exponents.lyapunov", "sensitivity.sensitivity", "optimise.optimise",
                 "simulation.simulate"):
        assert f'id="jaxgear.studies.{name}"' in studies, name
    models = (site / "api" / "models" / "index.html").read_text()
    assert "TwoSpeed" in models and "GearPair" in models


@pytest.mark.slow
def test_tutorial_notebook_executes(tmp_path):
    """Every cell runs without error, shows its figures and prints the sensitivity table and the tuned stiffness."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit the notebook without outputs"
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 4, len(images)  # bifurcation map, Lyapunov curve, sensitivities, tuning
    text = "\n".join(o.get("text", "") if o.output_type == "stream" else o.get("data", {}).get("text/plain", "")
                     for o in outputs)
    assert "sensitivity table" in text and "log_sensitivity" in text and "bearing_stiffness" in text
    assert "tuned bearing stiffness" in text and "N/m: ppv_Xm2 =" in text
    assert "chaotic" in text


def test_no_doc_points_outside_the_repository():
    """README.md and every docs/*.md, the generated docs/validation.md too: no MODEL.md, no ../shared, no
    absolute path, no relative path that leaves the repository or names nothing in it. The check itself
    catches each kind, and lets the references the docs do make pass."""
    assert {"README.md", "model.md", "validation.md", "index.md"} <= {d.name for d in DOCS}
    found = {d.relative_to(ROOT).as_posix(): refs for d in DOCS if (refs := _outside_references(d.read_text(), d))}
    assert found == {}, f"references outside the repository: {found}"
    page = ROOT / "docs" / "page.md"
    for bad in ("as MODEL.md Sec. 5 states", "the paper (`../shared/000_577fb2ce38d3a38b.txt`)",
                "results in /work/main/results/x.nc", "see /home/someone/paper.txt", "C:\\Users\\me\\paper.pdf",
                "[the paper](../../paper.txt)", "[a script](../examples/no_such_script.py)"):
        assert _outside_references(f"Some text, {bad}.", page), bad
    for good in ("[a script](../examples/validate.py)", "[specification S5](model.md#s5-scaling-frequencies-integration)",
                 "https://github.com/patrick-kidger/diffrax/issues/1", "k_b in N/m, 1/s, N m/rad, m/s^2",
                 "`docs/figures/fig17.png`, `results/examples/fig16.nc`", "kept in ~/.cache/jaxgear/xla"):
        assert _outside_references(f"Some text, {good}.", page) == [], good
