# Unix port (make): the stbus user C module. Keep the source list in step with
# micropython.cmake; each back end compiles to nothing on the other platform.
STBUS_MOD_DIR := $(USERMOD_DIR)

SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_core.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_link.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_bridge.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_bridge_obj.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_esp32.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_posix.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_bindings.c
SRC_USERMOD_C += $(STBUS_MOD_DIR)/stbus_codec.c

CFLAGS_USERMOD += -I$(STBUS_MOD_DIR)
