# Each target builds .venv (once), installs the project into it, then runs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: test demo bench clean install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

install: $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'

test: install
	$(BIN)/python -m pytest

demo: install
	$(BIN)/gradedge demo

bench: install
	$(BIN)/python benchmarks/detector.py

clean:
	rm -rf $(VENV) build *.egg-info
