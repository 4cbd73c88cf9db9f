# Two commands do everything on a fresh machine:
#   make demo   creates .venv when missing, installs the project and runs the demo mission
#   make test   the same environment, then the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= scenarios/paper-horizontal.toml
OUT    ?= out

.PHONY: demo test bench install clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python -m pip install --quiet --no-deps MAVProxy pyserial
	touch $(STAMP)

install: $(STAMP)

# Until the live ground station lands, the demo is the plan preview of the bundled paper scenario.
demo: $(STAMP)
	mkdir -p $(OUT)
	$(BIN)/swarm-gcs plan $(SCENARIO) --plot $(OUT)/plan.png --export $(OUT)/missions
	@echo "figure: $(OUT)/plan.png   missions: $(OUT)/missions/"

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/swarm-gcs bench

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .hypothesis
