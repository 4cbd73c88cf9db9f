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
	$(BIN)/python -m lab.warmup
	touch $(STAMP)

install: $(STAMP)

# The demo mission: the simulator as a child process on loopback, the ground station flying
# it over MAVLink with a live status line, then the report (runs/<UTC time>/report.md).
demo: $(STAMP)
	$(BIN)/swarm-gcs demo $(SCENARIO) --speedup 10

# The kernels' cache is checked first (instant when warm; after an edit of the kernels it
# compiles them once, so no test pays for it). Two workers, one test file each at a time,
# handed out in the order of the collection: the longest files first (tests/conftest.py).
test: $(STAMP)
	$(BIN)/python -m lab.warmup
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

bench: $(STAMP)
	$(BIN)/swarm-gcs bench

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .hypothesis
