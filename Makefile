# robotmpc: the commands a user (and CI) runs.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install codegen crocoddyl lint docs test bench bench-c stress reproduce report map study pin mutate clean

install: $(STAMP)

# Reinstall when the project metadata changes.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

codegen: install
	$(PY) scripts/generate.py --out generated

# ruff's lint and format check (configured in pyproject.toml); `ruff format .` fixes the format.
lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The Sphinx site (docs/): the guide, the API from the numpydoc docstrings, and the measured
# pages, whose tables robotmpc.report makes from docs/measured/ at each build; warnings are
# errors, so an undocumented or misnamed parameter or a missing record fails the build.
docs: install
	$(PY) -m sphinx -E -a -W --keep-going -q -b html docs build/docs

# Crocoddyl, the nonlinear-MPC peer of `robotmpc bench --robot` (robotmpc.control.crocoddyl_peer),
# in an environment of its own: its pip dependencies pin example-robot-data 5.0.0, the test
# extras 6.0.0, and its dynamics are right only with the pinocchio it was built against.
CROC       := .venv-crocoddyl
CROC_STAMP := $(CROC)/.installed

crocoddyl: $(CROC_STAMP)

$(CROC_STAMP): pyproject.toml
	$(PYTHON) -m venv $(CROC)
	$(CROC)/bin/python -m pip install --quiet --upgrade pip
	$(CROC)/bin/python -m pip install --quiet -e '.[crocoddyl]' pytest
	touch $(CROC_STAMP)

test: install lint docs codegen crocoddyl
	$(PY) -m pytest
	$(CROC)/bin/python -m pytest -q -p no:cacheprovider tests/test_crocoddyl_peer.py

bench: install codegen
	$(PY) benchmarks/latency.py

# The pure-C floor of the control cycle: record the paper's LQ cycles, compile
# benchmarks/cycle_bench.c against the generated header and .so, replay them in C.
bench-c: install codegen
	$(PY) benchmarks/cycle_floor.py --out-dir build

# 100,000 seeded closed-loop cycles with injected faults (robotmpc/bench/stress.py).
stress: install codegen
	$(PY) benchmarks/stress.py --cycles 100000 --seed 0 --json results/stress.json

reproduce: install codegen
	$(VENV)/bin/robotmpc reproduce --out results

# The tables of whatever results/ holds (reproduce, map, study, bench and stress JSON), as the
# docs make theirs from docs/measured/.
report: install
	$(VENV)/bin/robotmpc report results --out results/report.md

# Beyond one configuration (robotmpc/experiments/margin_map.py, robotmpc/experiments/study.py): run before
# `make reproduce` and results/results.md cites them.
map: install codegen
	$(VENV)/bin/robotmpc map --out results/map --resume

study: install codegen
	$(VENV)/bin/robotmpc study --out results/study --resume

# Regenerate the pinned published results (tests/pinned/paper.toml) and print the diff.
pin: install codegen
	$(PY) tests/pinned/regenerate.py

# Curated mutation testing (tests/mutants/): each mutant on the tests aimed at it, then the whole
# suite if it survives them; takes two hours or more on two shared cores, not part of `make test`.
# results/mutation.json is rewritten after each mutant: run it again on the same commit and it
# resumes (--resume keeps the verdicts of this commit's clean tree).
mutate: install codegen
	$(PY) tests/mutants/run.py --aimed --resume --out results/mutation.json

clean:
	rm -rf generated/*.c generated/*.h generated/*.so generated/qp_*_osqp generated/manifest.json results build *.egg-info
