"""The documentation site builds in strict mode, and the tutorial notebook runs from top to bottom."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "tutorial.ipynb"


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
