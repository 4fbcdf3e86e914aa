# Two commands matter: `make sim` (run the firmware on a simulated board)
# and `make test` (every test layer). Both set up what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
BUILD ?= build
SIM_ARGS ?=
DEVICE_FILES = $(shell find lib -name '*.py') boot.py main.py

.PHONY: venv node sim test test-py test-vm test-mpy clean

venv: $(VENV)/.installed
$(VENV)/.installed: requirements.txt requirements-test.txt requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -r requirements-test.txt -c requirements.lock
	touch $@

node: tests/vm/node_modules/.installed
tests/vm/node_modules/.installed: tests/vm/package.json tests/vm/package-lock.json
	cd tests/vm && npm ci --no-audit --no-fund --loglevel=error
	touch $@

sim: venv
	$(BIN)/python tools/sim.py $(SIM_ARGS)

test: venv node
	$(MAKE) test-mpy
	$(BIN)/python -m pytest -q tests
	$(MAKE) test-vm
	$(MAKE) c-test

test-py: venv
	$(BIN)/python -m pytest -q tests

# Every file that goes on the device must compile for MicroPython.
test-mpy: venv
	@for f in $(DEVICE_FILES); do $(BIN)/mpy-cross -o /dev/null $$f || exit 1; done
	@echo "mpy-cross: $(words $(DEVICE_FILES)) device files compile"

# The pure-logic tests again, under the real MicroPython VM.
test-vm: node
	node tests/vm/run.mjs

# The C user module's portable core, with gcc only (c-lib, c-test, c-bench).
include tests/c/c.mk

clean:
	rm -rf $(BUILD) .sim
