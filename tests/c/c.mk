# Host builds and checks of the stbus C module (firmware/cmodules/stbus), with gcc
# only: no MicroPython tree needed. Included by the top-level Makefile; also works
# alone: make -f tests/c/c.mk c-test
#   c-lib    build/c/libstbus_core.so (codec) and libstbus_host.so (codec + link +
#            POSIX back end), loaded by the ctypes tests
#   c-test   the C tests (codec; bridge core and its POSIX pumps; the stepped
#            transaction on a pty) under ASan/UBSan,
#            then under valgrind
#   c-bench  codec micro-benchmark: "name packets_per_second" lines
BUILD ?= build
PYTHON ?= python3
STBUS_CC ?= gcc
VALGRIND ?= valgrind
STBUS_VG = $(VALGRIND) -q --error-exitcode=1 --leak-check=full --suppressions=tests/c/valgrind.supp
STBUS_BENCH_SECONDS ?= 0.5

STBUS_DIR := firmware/cmodules/stbus
STBUS_OUT := $(BUILD)/c
STBUS_WARN := -std=c99 -Wall -Wextra -Werror -pedantic
STBUS_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
STBUS_CORE := $(STBUS_DIR)/stbus_core.c $(STBUS_DIR)/stbus_core.h
STBUS_BRIDGE := $(STBUS_DIR)/stbus_bridge.c $(STBUS_DIR)/stbus_bridge.h
STBUS_HOST := $(STBUS_CORE) $(STBUS_DIR)/stbus_link.c $(STBUS_DIR)/stbus_posix.c $(STBUS_DIR)/stbus_port.h $(STBUS_BRIDGE)
STBUS_BRIDGE_TEST := tests/c/test_stbus_bridge.c $(STBUS_BRIDGE) $(STBUS_DIR)/stbus_posix.c $(STBUS_DIR)/stbus_port.h
STBUS_TEST := tests/c/test_stbus_core.c $(STBUS_CORE) $(STBUS_OUT)/st3215_vectors.h
STBUS_LINK_TEST := tests/c/test_stbus_link.c $(STBUS_DIR)/stbus_link.c $(STBUS_DIR)/stbus_posix.c $(STBUS_DIR)/stbus_port.h $(STBUS_BRIDGE)

.PHONY: c-lib c-test c-bench

c-lib: $(STBUS_OUT)/libstbus_core.so $(STBUS_OUT)/libstbus_host.so

c-test: $(STBUS_OUT)/test_stbus_core_san $(STBUS_OUT)/test_stbus_core $(STBUS_OUT)/test_stbus_bridge_san $(STBUS_OUT)/test_stbus_bridge \
        $(STBUS_OUT)/test_stbus_link_san $(STBUS_OUT)/test_stbus_link
	$(STBUS_OUT)/test_stbus_core_san
	$(STBUS_VG) $(STBUS_OUT)/test_stbus_core
	$(STBUS_OUT)/test_stbus_bridge_san
	$(STBUS_VG) $(STBUS_OUT)/test_stbus_bridge
	$(STBUS_OUT)/test_stbus_link_san
	$(STBUS_VG) $(STBUS_OUT)/test_stbus_link

c-bench: $(STBUS_OUT)/stbus_core_bench
	$(STBUS_OUT)/stbus_core_bench $(STBUS_BENCH_SECONDS)

$(STBUS_OUT):
	mkdir -p $@

# The libraries appear whole (built aside, then renamed): parallel test
# workers may run make c-lib at once and load them meanwhile.
$(STBUS_OUT)/libstbus_core.so: $(STBUS_CORE) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O2 -fPIC -shared -o $@.$$$$ $(STBUS_DIR)/stbus_core.c && mv -f $@.$$$$ $@

$(STBUS_OUT)/libstbus_host.so: $(STBUS_HOST) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O2 -fPIC -shared -pthread -o $@.$$$$ $(filter %.c,$(STBUS_HOST)) && mv -f $@.$$$$ $@

$(STBUS_OUT)/st3215_vectors.h: tests/data/st3215_vectors.json tools/gen_stbus_vectors.py | $(STBUS_OUT)
	$(PYTHON) tools/gen_stbus_vectors.py tests/data/st3215_vectors.json $@

$(STBUS_OUT)/test_stbus_core_san: $(STBUS_TEST)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g $(STBUS_SAN) -I$(STBUS_DIR) -I$(STBUS_OUT) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/test_stbus_core: $(STBUS_TEST)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g -I$(STBUS_DIR) -I$(STBUS_OUT) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/test_stbus_bridge_san: $(STBUS_BRIDGE_TEST) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g $(STBUS_SAN) -pthread -I$(STBUS_DIR) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/test_stbus_bridge: $(STBUS_BRIDGE_TEST) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g -pthread -I$(STBUS_DIR) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/test_stbus_link_san: $(STBUS_LINK_TEST) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g $(STBUS_SAN) -pthread -I$(STBUS_DIR) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/test_stbus_link: $(STBUS_LINK_TEST) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O1 -g -pthread -I$(STBUS_DIR) -o $@ $(filter %.c,$^)

$(STBUS_OUT)/stbus_core_bench: tools/bench/stbus_core_bench.c $(STBUS_CORE) | $(STBUS_OUT)
	$(STBUS_CC) $(STBUS_WARN) -O2 -I$(STBUS_DIR) -o $@ $(filter %.c,$^)
