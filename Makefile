# Two commands matter: `make sim` (run the firmware on a simulated board)
# and `make test` (every test layer). Both set up what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
BUILD ?= build
SIM_ARGS ?=
# cpython, or micropython: the same simulator under the pinned unix port
RUNTIME ?= cpython
DEVICE_FILES = $(shell find lib -name '*.py') boot.py main.py

.PHONY: venv node sim sim-reset test test-py test-vm test-mpy clean fuzz frozen-deps firmware package-json

venv: $(VENV)/.installed
$(VENV)/.installed: requirements.txt requirements-test.txt requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -r requirements-test.txt -c requirements.lock
	touch $@

node: tests/vm/node_modules/.installed
tests/vm/node_modules/.installed: tests/vm/package.json tests/vm/package-lock.json
	cd tests/vm && npm ci --no-audit --no-fund --loglevel=error
	touch $@

# SIM_VIA: the simulator's hints name make sim, not tools/sim.py.
sim: venv
	SIM_VIA=make $(BIN)/python tools/sim.py --runtime $(RUNTIME) $(SIM_ARGS)

# The simulator from factory state: the state dir's settings and boot record
# erased first (the same as the console's factory-reset).
sim-reset: venv
	SIM_VIA=make $(BIN)/python tools/sim.py --runtime $(RUNTIME) --factory-reset $(SIM_ARGS)

# pytest last: its summary ends with the count of end-to-end tests that
# ran, and were skipped, under the MicroPython unix port. TEST_JOBS pytest
# workers at once: most end-to-end tests wait on real timeouts, so more
# workers than cores pay (tests/conftest.py says how they share).
TEST_JOBS ?= 6
test: venv node
	$(MAKE) test-mpy
	$(MAKE) test-vm
	$(MAKE) c-test
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) tests

# Every input surface under hypothesis, 10 000 examples each (tests/test_fuzz.py).
fuzz: venv
	HYPOTHESIS_PROFILE=fuzz $(BIN)/python -m pytest -q tests/test_fuzz.py

test-py: venv
	$(BIN)/python -m pytest -q tests

# Every file that goes on the device must compile for MicroPython.
test-mpy: venv
	@for f in $(DEVICE_FILES); do $(BIN)/mpy-cross -o /dev/null $$f || exit 1; done
	@echo "mpy-cross: $(words $(DEVICE_FILES)) device files compile"

# The pure-logic tests again, under the real MicroPython VM.
# microdot's package folder comes from the venv (never copied into the repo).
test-vm: node venv
	VM_EXTRA_LIB=$$($(BIN)/python -c 'import microdot, os; print(os.path.dirname(microdot.__file__))') \
	  node tests/vm/run.mjs

# The heap soak (docs/performance.md, soak): the whole app on the simulated
# board, 20 000 mixed operations, twice: in the MicroPython VM from the
# ESP32's 56 KiB starting heap, and on the unix port under a hard cap of
# 112 000 bytes scaled by the app's 64-bit/32-bit heap ratio (measured first);
# prints its figures, exits 1 on a fault, a leak or a missed budget.
# SOAK_ARGS="--ops N" for another length, "--only vm|unix" for one run.
SOAK_ARGS ?=
.PHONY: soak
soak: venv node
	$(BIN)/python tools/bench/soak.py $(SOAK_ARGS)

# Benchmarks (README "Performance", docs/performance.md): figures against baselines
# from the same run, and the machine. Never fails the build; BENCH_ARGS=--quick
# for a tiny run, --only http|codec|bus|bridge|heap|startup|mqtt for one.
BENCH_ARGS ?=
.PHONY: bench
bench: venv node $(BUILD)/c/stbus_core_bench
	$(BIN)/python tools/bench/run.py --c-bench $(BUILD)/c/stbus_core_bench $(BENCH_ARGS)

# Firmware image (README "Getting firmware on a board"): ESP-IDF set up
# (. export.sh) and a MicroPython v1.28.0 checkout with its submodules.
MPY_DIR ?=
MPY = $(abspath $(patsubst ~/%,$(HOME)/%,$(MPY_DIR)))
BOARD ?= four
FW_BOARD = $(if $(filter two,$(BOARD)),ESP32_TWO_MOTOR,$(if $(filter four,$(BOARD)),ESP32_FOUR_MOTOR,))
VARIANT ?=
FW_BUILD = $(abspath $(BUILD))/firmware-$(BOARD)$(if $(VARIANT),-$(VARIANT))

# The pinned microdot release (requirements.txt), unpacked into build/deps/.
frozen-deps: venv
	$(BIN)/python tools/frozen.py deps

# package.json lists the package's files for mip; regenerate after adding one.
package-json: venv
	$(BIN)/python tools/deploy.py --write-package-json

# ESP-IDF first (the submodules target needs idf.py too), then the checkout.
firmware: venv
	@test -n "$(FW_BOARD)" || { echo "BOARD must be four or two"; exit 2; }
	@command -v idf.py >/dev/null || { echo "ESP-IDF is not set up in this shell: run . ~/esp-idf/export.sh (README \"Build an image\"), then make firmware again"; exit 2; }
	@$(BIN)/python tools/mpy_checkout.py "$(MPY_DIR)" $(CURDIR)/firmware/boards/$(FW_BOARD)
	$(BIN)/python tools/frozen.py deps
	$(BIN)/python tools/frozen.py gen
	$(MAKE) -C $(MPY)/ports/esp32 \
	  BOARD_DIR=$(CURDIR)/firmware/boards/$(FW_BOARD) \
	  USER_C_MODULES=$(CURDIR)/firmware/cmodules/micropython.cmake \
	  FROZEN_MANIFEST=$(CURDIR)/firmware/boards/$(FW_BOARD)/manifest.py \
	  BOARD=$(FW_BOARD) BUILD=$(FW_BUILD) $(if $(VARIANT),BOARD_VARIANT=$(VARIANT))
	@echo "firmware: $(FW_BUILD)/firmware.bin"
	@echo "flash it: $(BIN)/esptool --chip esp32 --port PORT --baud 460800 write-flash 0x1000 $(FW_BUILD)/firmware.bin"
	@$(if $(VARIANT),echo "update over WiFi: $(BIN)/python tools/ota.py --host HOST --key KEY --firmware $(FW_BUILD)/micropython.bin")

# The C user module's portable core, with gcc only (c-lib, c-test, c-bench).
include tests/c/c.mk

clean:
	rm -rf $(BUILD) .sim
