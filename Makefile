# Two commands for a new user: `make validate` and `make test`. Each sets up what it needs.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup build validate test clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -r requirements.txt
	touch $@

build: setup
	$(PY) build_fmu.py

validate: build
	$(PY) -m harness validate

test: build
	bash tests/c/install_tools.sh
	$(PY) -m pytest

clean:
	rm -rf build dist out
