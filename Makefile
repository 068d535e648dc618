# drive-sim: two commands do all the set-up on a fresh Debian machine.
#   make run   installs what is missing, then runs the main job on the default scene
#              (its report in build/run/paper-demo)
#   make reports  regenerates the committed reference reports and the README's quoted figures
#   make test  installs what is missing, then runs the test suite, the quick bench
#              (drive-sim bench --quick into build/bench-quick) and the quick stress grid
#              (drive-sim stress --quick into build/stress-quick), so neither study can rot,
#              and the golden waveform checks (drive-sim check: drive/scenes/*.check.toml)
#   make test-lowest  the test suite in .venv-lowest, with the lowest releases pyproject.toml
#              admits (constraints/lowest.txt); CI runs make test, with the newest
# All are idempotent: a second call installs nothing and starts at once.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.drive-sim-installed
SUDO   := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

LOWEST := .venv-lowest
LOWEST_STAMP := $(LOWEST)/.drive-sim-installed

.PHONY: setup ngspice run reports test test-lowest lint clean

setup: ngspice $(STAMP)

ngspice:
	@if command -v ngspice >/dev/null 2>&1 && dpkg -s libngspice0 >/dev/null 2>&1; then :; else \
	  echo "make: installing ngspice and libngspice0 from Debian's packages"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq ngspice libngspice0 >/dev/null; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test]'
	@touch $@

# make run writes its report into build/run/paper-demo, not reports/: a run's report carries
# this machine's wall times and time-point counts, so it never reproduces the committed
# reference reports byte for byte, and a fresh clone's git status stays clean.
run: setup
	$(BIN)/drive-sim run --out build/run/paper-demo

# The committed reference reports and the README blocks quoted from them (drive/report/readme.py).
# Run at a commit whose models or scenes changed; takes about half an hour on 2 cores.
reports: setup
	$(BIN)/drive-sim run paper-demo
	$(BIN)/drive-sim run paper-demo-regulated
	$(BIN)/drive-sim run three-channel
	$(BIN)/python -m drive.report.findings
	$(BIN)/python -m drive.report.readme

test: setup
	$(BIN)/python -m pytest
	$(BIN)/drive-sim bench --quick --out build/bench-quick
	$(BIN)/drive-sim stress --quick --out build/stress-quick
	$(BIN)/drive-sim check --out build/check --junit build/check/junit.xml

$(LOWEST_STAMP): pyproject.toml constraints/lowest.txt
	@test -x $(LOWEST)/bin/python || $(PYTHON) -m venv $(LOWEST)
	$(LOWEST)/bin/python -m pip install -q --disable-pip-version-check -c constraints/lowest.txt -e '.[test]'
	@touch $@

test-lowest: ngspice $(LOWEST_STAMP)
	$(LOWEST)/bin/python -m pytest

lint: setup
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[test,dev]'
	$(BIN)/ruff check drive tests examples && $(BIN)/ruff format --check drive tests examples && $(BIN)/mypy drive

clean:
	rm -rf $(VENV) $(LOWEST) .pytest_cache .hypothesis *.egg-info build
