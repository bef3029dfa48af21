# pistontribo_ros: the two commands a new user needs.
#   make run   - set up .venv and run the main job on the shipped default config: the ROS 2
#                co-simulation (-60..90 deg, both sides, warm-up first) recorded to runs/<time>/bag,
#                then its inspection (summary table, CSV, plots in runs/<time>/inspect)
#   make summary - the secondary dynamics alone over one cycle (spring-damper stand-in film)
#   make test  - set up .venv and run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
CONFIG ?= config/f1_v10.yaml
PYTEST_ARGS ?=
RUN_ID := $(shell date +%Y%m%d_%H%M%S)
OUT    ?= runs/$(RUN_ID)

.PHONY: run summary test test-all venv bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -m pistontribo_ros.tools.precompile
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/pistontribo run --config $(CONFIG) --output $(OUT)
	$(BIN)/pistontribo inspect $(OUT)/bag --out $(OUT)/inspect

summary: $(STAMP)
	$(BIN)/python -m pistontribo_ros.tools.dynamics_summary --config $(CONFIG)

test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS) test

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "slow or not slow" $(PYTEST_ARGS) test

bench: $(STAMP)
	$(BIN)/python bench/solver.py

clean:
	rm -rf $(VENV) build *.egg-info
