# Two commands for a new user: `make run` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv run test clean

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# Main job: the paper's second gear at 4246 rpm (until the sweep lands).
run: venv
	mkdir -p results
	$(BIN)/jaxgear simulate --gear 2 --rpm 4246 --out results/gear2_4246rpm.nc --plot results/gear2_4246rpm.png

test: venv
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
