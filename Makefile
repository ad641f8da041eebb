# Two commands for a new user: `make validate` and `make test`. Each sets up what it needs.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup build validate test check-quick clean

setup: $(VENV)/.installed

# The pinned packages, then the harness itself as an editable package (the `fsmc-harness` command).
$(VENV)/.installed: requirements.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -r requirements.txt
	$(VENV)/bin/pip install --quiet --no-deps -e .
	touch $@

build: setup
	$(PY) build_fmu.py

validate: build
	$(VENV)/bin/fsmc-harness validate

# the tools first: build_fmu.py adds the win64 binaries only when the MinGW-w64 cross compiler is there; then every
# test, on PYTEST_WORKERS pytest-xdist workers (one per core), in the work units and the order of tests/scheduling.py
# (docs/testing.md)
PYTEST_WORKERS ?= auto
PARALLEL := -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder
test: setup
	bash tests/c/install_tools.sh
	$(PY) build_fmu.py
	$(PY) -m pytest $(PARALLEL)

# the edit-test loop: the unit tests and one closed loop per FMU (the `quick` marker, tests/scheduling.py), under two
# minutes; the FMUs are rebuilt first only if a source is newer (tests/conftest.py)
check-quick: setup
	$(PY) -m pytest -m quick $(PARALLEL)

clean:
	rm -rf build .build dist out *.egg-info
