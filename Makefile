# Two commands for a new user: `make run` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv run test bench figures validate docs clean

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
	$(BIN)/python benchmarks/compare_bench.py
	$(BIN)/python benchmarks/batch_width.py
	$(BIN)/python benchmarks/simulate_cost.py
	$(BIN)/python benchmarks/bifurcation_bench.py 1024
	$(BIN)/python benchmarks/gradient_bench.py
	$(BIN)/python benchmarks/devices_bench.py
	$(BIN)/python benchmarks/orbit_bench.py
	$(BIN)/python benchmarks/figures_bench.py
	$(BIN)/python benchmarks/summary.py

# The paper's figure set (every figure of the validation page) as one timed target, in a scratch
# directory: benchmarks/results/figures.json.
figures: venv
	$(BIN)/python benchmarks/figures_bench.py

# The validation page (docs/validation.md): each figure's script runs if its result is missing
# (about 20 minutes from nothing on 2 cores: the figure set 356 s in benchmarks/figures_bench.py, the orbits
# about 6 minutes, the interpretation study about 5), then the page.
RES := results/examples
validate: venv $(RES)/fig07_09.nc $(RES)/fig11_13.nc $(RES)/fig15.nc $(RES)/fig16.nc $(RES)/fig17.nc $(RES)/responses.nc results/fig6_accelerations.nc $(RES)/orbits_pair.nc $(RES)/orbits_gear1.nc $(RES)/orbits_gear1_upper.nc $(RES)/orbits_gear1_fold_low.nc $(RES)/orbits_gear1_fold_high.nc $(RES)/orbits_gear2.nc $(RES)/orbits_gear2_entry.nc $(RES)/interpretation.nc
	$(BIN)/python examples/validate.py

# periodic orbits by continuation (docs/continuation.md): the gear pair, 1st and 2nd gear (about 6 minutes together)
$(RES)/orbits_pair.nc: | venv
	$(BIN)/python examples/paper_orbits.py pair

$(RES)/orbits_gear1.nc $(RES)/orbits_gear1_upper.nc $(RES)/orbits_gear1_fold_low.nc $(RES)/orbits_gear1_fold_high.nc &: | venv
	$(BIN)/python examples/paper_orbits.py gear1

$(RES)/orbits_gear2.nc $(RES)/orbits_gear2_entry.nc &: | venv
	$(BIN)/python examples/paper_orbits.py gear2

# the interpretation study (every reading of the paper against three of its claims; about 5 minutes)
$(RES)/interpretation.nc: | venv
	$(BIN)/python examples/interpretation.py

$(RES)/fig07_09.nc $(RES)/fig11_13.nc $(RES)/fig15.nc: | venv
	$(BIN)/python examples/paper_bifurcation.py $(basename $(notdir $@))

$(RES)/fig16.nc $(RES)/fig17.nc: | venv
	$(BIN)/python examples/paper_lyapunov.py $(basename $(notdir $@))

$(RES)/responses.nc: | venv
	$(BIN)/python examples/paper_responses.py

results/fig6_accelerations.nc: | venv
	$(BIN)/jaxgear accelerations --out $@ --plot docs/figures/fig06_accelerations.png --overwrite

test: venv
	$(BIN)/python -m pytest -q

# the documentation site (mkdocs.yml) with the tutorial notebook executed -> site/
docs: venv
	JAXGEAR_DOCS_EXECUTE=1 NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) results .pytest_cache
