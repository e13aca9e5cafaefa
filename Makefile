# Each target builds .venv (once), installs the project into it, then runs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test demo bench install clean

$(STAMP): pyproject.toml setup.py gradedge/_kernel.c experiments/_assoc.c
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The whole test suite.
test: $(STAMP)
	$(BIN)/python -m pytest

# The main job: the repeatability experiment on its default scene (paper_outdoor).
demo: $(STAMP)
	$(BIN)/gradedge repeatability

# Speed and false-alarm figures, the gate sweep and the Dask sweep's throughput (print only; gate.py ~100 s,
# sweep.py ~25 s).
bench: $(STAMP)
	$(BIN)/python benchmarks/detector.py
	$(BIN)/python benchmarks/kernel.py
	$(BIN)/python benchmarks/baselines.py
	$(BIN)/python benchmarks/sim.py
	$(BIN)/python benchmarks/io.py
	$(BIN)/python benchmarks/association.py
	$(BIN)/python benchmarks/repeatability.py
	$(BIN)/python benchmarks/gate.py
	$(BIN)/python benchmarks/sweep.py

clean:
	rm -rf $(VENV) build *.egg-info
