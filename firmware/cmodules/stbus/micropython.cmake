# ESP32 port (CMake): the stbus user C module. Keep the source list in step with
# micropython.mk; each back end compiles to nothing on the other platform.
add_library(usermod_stbus INTERFACE)

target_sources(usermod_stbus INTERFACE
    ${CMAKE_CURRENT_LIST_DIR}/stbus_core.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_link.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_bridge.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_bridge_obj.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_esp32.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_posix.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_bindings.c
    ${CMAKE_CURRENT_LIST_DIR}/stbus_codec.c
)

target_include_directories(usermod_stbus INTERFACE
    ${CMAKE_CURRENT_LIST_DIR}
)

target_link_libraries(usermod INTERFACE usermod_stbus)
