# User C modules. ESP32 (CMake): USER_C_MODULES=<repo>/firmware/cmodules/micropython.cmake.
# Unix (make) finds each module's micropython.mk from USER_C_MODULES=<repo>/firmware/cmodules.
include(${CMAKE_CURRENT_LIST_DIR}/stbus/micropython.cmake)
