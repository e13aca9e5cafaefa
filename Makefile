# Each target builds .venv (once), installs the project into it, then runs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test test-quick fuzz demo bench install _uv-install _pip-install clean mutate

# The C sources are setup.py's KERNEL_SOURCES and KERNEL_HEADERS, the association's
# (ASSOC_SOURCES and ASSOC_HEADERS), the protocol's (PROTOCOL_SOURCES and PROTOCOL_HEADERS) and the
# embree backend's (EMBREE_SOURCES).
KERNEL_C := gradedge/_kernel.c gradedge/_kernel_gradient.c gradedge/_kernel_unscented.c gradedge/_kernel_eigen3.c gradedge/_kernel_eigen3_ql.c \
	gradedge/_kernel_planar.c gradedge/_kernel_block.c gradedge/_kernel_sample.c \
	gradedge/_kernel.h
ASSOC_C := experiments/scoring/_assoc_order.c experiments/scoring/_assoc_search.c experiments/scoring/_assoc_core.c \
	experiments/scoring/_assoc_module.c experiments/scoring/_assoc.h
PROTOCOL_C := experiments/scoring/_protocol_core.c experiments/scoring/_protocol_grid.c experiments/scoring/_protocol_module.c experiments/scoring/_protocol.h
EMBREE_C := sim/_embree_hits.c

# uv's -q and pip's -qq: errors only (tests/integration/test_packaging.py checks every install line)
UV_INSTALL := $(BIN)/uv pip install -q --python $(BIN)/python
PIP_QUIET := install -qq --disable-pip-version-check

$(STAMP): pyproject.toml setup.py $(KERNEL_C) $(ASSOC_C) $(PROTOCOL_C) $(EMBREE_C)
	test -x $(BIN)/python || $(PYTHON) -m venv --without-pip $(VENV)
	@# The install is uv's (_uv-install), pip's where uv cannot be had or fails (_pip-install);
	@# each a make of its own, so that `make -n` only prints them
	$(MAKE) --no-print-directory _uv-install || $(MAKE) --no-print-directory _pip-install
	@# byte-compile what was installed on every core (pip compiles file by file: 12 s against 7),
	@# but for what no run imports: pip, setuptools, pybullet's gym examples, the packages'
	@# own tests, optuna's database layers (sqlalchemy, alembic, mako); pygments and sympy only a
	@# failing test and one test import (they compile as they are imported, below); a file that
	@# does not compile (a package's Python 2 test data) is skipped, as pip skips it
	-$(BIN)/python -m compileall -q -j 0 \
		-x '/site-packages/((pip|setuptools|pkg_resources|pybullet_envs|pybullet_examples|pybullet_utils|pygments|sympy|sqlalchemy|alembic|mako|tzdata)/|.*/tests?/)' \
		$(VENV)/lib > /dev/null
	@# and the project's own sources (an editable install runs them from here): where
	@# PYTHONDONTWRITEBYTECODE is set, as on CI machines, nothing else caches them and every
	@# process (each CLI run, each of the suite's subprocesses) would compile ~100 modules again
	-$(BIN)/python -m compileall -q -j 0 gradedge sim scenes experiments > /dev/null
	touch $(STAMP)

install: $(STAMP)

# The stamp's two ways to install the dev set into the venv (internal: `make install` runs
# them).  uv, a Rust installer from the registry (one wheel of ~20 MB that the machine's
# pip puts into the venv in ~1.3 s), fetches and unpacks the ~140 wheels in parallel: 3.7 s
# for the whole dev set on this machine, where pip, matching every wheel's tags of each index
# it is given (here also two local file indexes), took 7.4 (and 2.0 before it, to put a
# current pip into the venv): 5.2 s against 9.4 in all.  The project builds in this venv
# (--no-build-isolation), after pip and setuptools (so the venv has a pip of its own).  uv
# reads neither pip.conf nor PIP_* (this machine's only cap torch, which the project does
# not use); where uv cannot be installed or its install fails, pip runs with them.  -q
# (uv) and -qq (pip): setuptools' notes on an editable install are not news to a user;
# errors still print (uv's -qq would hide them too).
_uv-install:
	$(BIN)/uv --version > /dev/null 2>&1 || $(PYTHON) -m pip --python $(BIN)/python $(PIP_QUIET) 'uv>=0.5' 2> /dev/null
	$(UV_INSTALL) 'pip>=24' 'setuptools>=77'
	$(UV_INSTALL) --no-build-isolation -e '.[dev]'

# pip: the machine's pip puts a current pip and setuptools into the venv (--python, pip >=
# 22.3), or the venv's bundled one (ensurepip) does
_pip-install:
	$(BIN)/python -m pip --version > /dev/null 2>&1 \
		|| $(PYTHON) -m pip --python $(BIN)/python $(PIP_QUIET) 'pip>=24' 'setuptools>=77' 2> /dev/null \
		|| $(BIN)/python -m ensurepip > /dev/null
	$(BIN)/python -m pip $(PIP_QUIET) 'pip>=24' 'setuptools>=77'
	$(BIN)/python -m pip $(PIP_QUIET) --no-compile --no-build-isolation -e '.[dev]'

# The whole test suite, on every core (pytest-xdist), with the derandomized Hypothesis
# profile of tests/conftest.py: the same examples here as in CI.
test: $(STAMP)
	@# PYTHONDONTWRITEBYTECODE unset for the suite (CI machines set it): a module compiled
	@# once is then read by every later process, not compiled again by each
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n auto --dist worksteal

# The edit loop: the unit tests (tests/unit/) not marked slow (tests/integration/ is slow)
# nor twin (a compiled kernel against its Python reference: after an edit of a kernel or of
# the reference it checks, run `make test`).
test-quick: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n auto --dist worksteal -m "not slow and not twin" tests/unit

# A longer hunt by hand: random Hypothesis examples, FUZZ_SCALE times as many (not CI).
FUZZ_SCALE ?= 10
fuzz: $(STAMP)
	GRADEDGE_HYPOTHESIS_PROFILE=fuzz GRADEDGE_FUZZ_SCALE=$(FUZZ_SCALE) $(BIN)/python -m pytest -n auto

# The main job: the repeatability experiment on its default scene (paper_outdoor).
demo: $(STAMP)
	$(BIN)/gradedge repeatability

# Speed and false-alarm figures, the gate sweep and the Dask sweep's throughput (print only; gate.py ~100 s,
# sweep.py ~25 s).
bench: $(STAMP)
	$(BIN)/python benchmarks/detector.py
	$(BIN)/python benchmarks/kernel.py
	$(BIN)/python benchmarks/unscented.py
	$(BIN)/python benchmarks/baselines.py
	$(BIN)/python benchmarks/sim.py
	$(BIN)/python benchmarks/scenes.py
	$(BIN)/python benchmarks/io.py
	$(BIN)/python benchmarks/association.py
	$(BIN)/python benchmarks/protocol.py
	$(BIN)/python benchmarks/repeatability.py
	$(BIN)/python benchmarks/log_linear.py
	$(BIN)/python benchmarks/gate.py
	$(BIN)/python benchmarks/raycast.py
	$(BIN)/python benchmarks/multibeam.py
	$(BIN)/python benchmarks/three_d.py
	$(BIN)/python benchmarks/three_d_poses.py
	$(BIN)/python benchmarks/sweep.py
	$(BIN)/python benchmarks/plugins.py
	$(BIN)/python benchmarks/figures.py
	$(BIN)/python benchmarks/bag_poses.py

# Mutation testing of the filter (gradedge/detector.py, stream.py, model.py, geometry.py,
# planar.py; see [tool.mutmut] in pyproject.toml) on the Python kernel, with a fast test
# selection (these modules' unit tests not marked slow).  Not part of `make test` or CI; the
# whole run takes 10-15 minutes on two cores.  MUTANTS narrows the run, e.g.
# MUTANTS='gradedge.model.*'; the scores (killed / survived / timeout) are printed at the end
# and kept in mutants/ (a later run reuses them: `rm -rf mutants` for a fresh one).
MUTANTS ?=
$(VENV)/.mutate: $(STAMP)
	$(BIN)/python -m pip $(PIP_QUIET) -e '.[dev,mutate]'
	touch $@

mutate: $(VENV)/.mutate
	GRADEDGE_KERNEL=python $(BIN)/mutmut run --max-children 2 $(MUTANTS)
	$(BIN)/mutmut export-cicd-stats
	cat mutants/mutmut-cicd-stats.json; echo
	$(BIN)/mutmut results

clean:
	rm -rf $(VENV) build *.egg-info mutants
