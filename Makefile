# Two commands for a new user: `make run` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# test processes side by side (pytest-xdist), each with one XLA device: one per core of this 2-core machine
TEST_WORKERS ?= 2

.PHONY: venv run test test-quick bench figures validate docs clean

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# Main job: the paper's second-gear bifurcation map (Figs. 11, 13), both directions, 200 speeds,
# with the maximal Lyapunov exponent of every point, and one operating point in detail.
run: venv
	mkdir -p results
	$(BIN)/jaxgear bifurcation --gear 2 --rpm 1000:20000:200 --sweep both --lyapunov --out results/gear2_bifurcation.nc --plot results/gear2_bifurcation.png
	$(BIN)/jaxgear simulate --gear 2 --rpm 4246 --out results/gear2_4246rpm.nc --plot results/gear2_4246rpm.png

# Speed: jaxgear against scipy / numba / a bare scan on the same work, the vmap-width profile, one
# simulate against a bare scan, the paper's Fig. 11 at 1024 speeds both ways, gradients, 2 devices against
# 1 (speed sweep, 2-D map), the figure set; then the
# table of targets and benchmarks/results/latest.json (about 20 minutes on 2 cores).
bench: venv
	$(BIN)/python -m pip install --quiet -r benchmarks/requirements.txt
	$(BIN)/python benchmarks/flops.py --cpu
	$(BIN)/python benchmarks/startup_bench.py
	$(BIN)/python benchmarks/compare_bench.py
	$(BIN)/python benchmarks/batch_width.py
	$(BIN)/python benchmarks/simulate_cost.py
	$(BIN)/python benchmarks/bifurcation_bench.py 1024
	$(BIN)/python benchmarks/continuation_bench.py
	$(BIN)/python benchmarks/gradient_bench.py
	$(BIN)/python benchmarks/devices_bench.py
	$(BIN)/python benchmarks/drivetrain_bench.py
	$(BIN)/python benchmarks/basins_bench.py
	$(BIN)/python benchmarks/orbit_bench.py
	$(BIN)/python benchmarks/figures_bench.py
	$(BIN)/python benchmarks/summary.py

# The paper's figure set (every figure of the validation page) as one timed target, in a scratch
# directory: benchmarks/results/figures.json.
figures: venv
	$(BIN)/python benchmarks/figures_bench.py

# Every study behind the docs (examples/refresh.py's list: the paper's figures, the orbits, the interpretation
# study, the README's and docs' other figures), rerun when its stamp does not match: a missing result, another
# version, other settings, or changed code of any jaxgear module or script it ran (jaxgear.io.stamp); its figures
# copied to docs/figures, then the validation page (docs/validation.md). From nothing, about 70 minutes on the 2-core
# AMD EPYC Zen 4 VM (2026-12-21; the sequential orbit continuations take 23 of them);
# the page's inputs alone (a clean clone, where docs/figures is current) about 45. `--list` says what is stale.
validate: venv
	$(BIN)/python examples/refresh.py

# The whole suite (CI runs this); it ends with its 15 slowest tests and their compile share.
test: venv
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal

# The edit-test loop: everything but the long end-to-end tests (marked slow: the docs build, the wheel,
# multi-process runs, kills and resumes, the paper-scale physics checks).
test-quick: venv
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal -m "not slow"

# the documentation site (mkdocs.yml) with the tutorial notebook executed -> site/
docs: venv
	JAXGEAR_DOCS_EXECUTE=1 NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) results .pytest_cache
