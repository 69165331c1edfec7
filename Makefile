# dynid developer and user entry points. `make demo` and `make test` set everything up
# on a fresh machine (a .venv next to this file); nothing is installed system-wide.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.dynid-installed

.PHONY: demo test lint fuzz docs bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	# An editable install leaves the sources uncompiled; where PYTHONDONTWRITEBYTECODE is set,
	# every command would compile them again (~0.1 s a process).
	$(BIN)/python -m compileall -q cli pipeline trajectories dynid
	# numba compiles the simulator's kernels once per installation, here, not in the first simulate.
	$(BIN)/python -m dynid.pipeline.sim.warmup
	touch $@

## demo: trajectory → simulate → identify → report on the shipped sample arm (UR5)
demo: $(STAMP)
	$(MAKE) -C sample_data/experiment DYNID=$(abspath $(BIN)/dynid) all

## test: the whole test suite (what CI runs)
test: $(STAMP)
	$(BIN)/python -m pytest -q

# mypy cannot follow the editable install's mapping of the folders to `dynid.*` (setup.py), so it
# reads the package through links named as installed ([tool.mypy] mypy_path in pyproject.toml).
TYPECHECK := $(VENV)/typecheck/dynid

$(TYPECHECK):
	mkdir -p $@
	for name in cli pipeline trajectories; do ln -sfn ../../../$$name $@/$$name; done
	for file in __init__.py __main__.py api.py; do ln -sfn ../../../dynid/$$file $@/$$file; done

## lint: ruff over all code, mypy over the package
lint: $(STAMP) | $(TYPECHECK)
	$(BIN)/ruff check cli pipeline trajectories tests benchmarks dynid
	$(BIN)/ruff format --check cli pipeline trajectories tests benchmarks dynid
	$(BIN)/python -m mypy

## fuzz: bounded-time fuzzing of the MCAP and URDF readers (FUZZ_SECONDS per target, default 60)
fuzz: $(STAMP)
	DYNID_FUZZ_SECONDS=$${FUZZ_SECONDS:-60} $(BIN)/python -m pytest -q tests/fuzz

## docs: regenerate the README's command reference from the click commands
docs: $(STAMP)
	$(BIN)/python -m dynid.cli.reference --write README.md

## bench: every benchmark in benchmarks/
bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info sample_data/experiment/out
