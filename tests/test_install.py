"""jaxgear as a library: the declared ranges admit the tested pins, a wheel builds, and the installed wheel runs."""

import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parent.parent


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_every_pin_of_the_tested_set_lies_in_the_declared_ranges():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _pins()
    declared = project["dependencies"] + [r for extra in project["optional-dependencies"].values() for r in extra]
    for text in declared:
        req = Requirement(text)
        name = re.sub(r"[-_.]+", "-", req.name).lower()
        assert name in pins, f"{req.name} is declared but not pinned in requirements.txt"
        assert req.specifier.contains(pins[name], prereleases=True), f"the pin {name}=={pins[name]} is outside {req}"
        assert "==" not in str(req.specifier), f"{req} is an exact pin: declare the range the code needs"


@pytest.mark.slow
def test_a_wheel_builds_and_the_installed_wheel_runs(tmp_path):
    src = tmp_path / "src"  # built from a copy, so the checkout gets no build/ or egg-info
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "jaxgear", src / "jaxgear", ignore=shutil.ignore_patterns("__pycache__"))
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(src)],
                   check=True, capture_output=True, text=True)
    wheel = next(dist.glob("jaxgear-*.whl"))
    with zipfile.ZipFile(wheel) as whl:
        names = whl.namelist()
        entry = next(n for n in names if n.endswith("entry_points.txt"))
        assert "jaxgear = jaxgear.cli:main" in whl.read(entry).decode()
        assert "jaxgear/models/twospeed.py" in names and not any(n.startswith("tests/") for n in names)
    target = tmp_path / "installed"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target),
                    str(wheel)], check=True, capture_output=True, text=True)
    # the installed copy first on the path, run from elsewhere: the checkout is not what is imported
    env = dict(os.environ, PYTHONPATH=str(target))
    run = dict(cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    where = subprocess.run([sys.executable, "-c", "import jaxgear; print(jaxgear.__file__)"], **run)
    assert Path(where.stdout.strip()).is_relative_to(target), where.stdout + where.stderr
    version = subprocess.run([sys.executable, "-m", "jaxgear", "--version"], **run)
    assert version.returncode == 0 and re.fullmatch(r"jaxgear \d+\.\d+\.\d+\S*", version.stdout.strip())
    shown = subprocess.run([str(target / "bin" / "jaxgear"), "params"], **run)  # the wheel's console script
    assert shown.returncode == 0 and "bearing_stiffness" in shown.stdout, shown.stderr
