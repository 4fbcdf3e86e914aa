# The C user modules build the same sources on both ports: each module's
# micropython.cmake (esp32) and micropython.mk (unix) list the same files, and
# every C source in its folder; firmware/cmodules/micropython.cmake includes
# every module (the ESP32 build's USER_C_MODULES points at it).
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CMODULES = os.path.join(ROOT, "firmware", "cmodules")
MODULES = sorted(d for d in os.listdir(CMODULES) if os.path.isdir(os.path.join(CMODULES, d)))


def _strip_comments(text):
    return "\n".join(line.split("#", 1)[0] for line in text.splitlines())


def cmake_sources(path):
    text = _strip_comments(open(path).read())
    found = []
    for block in re.findall(r"target_sources\s*\(([^)]*)\)", text, re.S):
        for word in block.split():
            if word.endswith(".c"):
                m = re.fullmatch(r"\$\{CMAKE_CURRENT_LIST_DIR\}/(.+)", word)
                assert m, "source not relative to the module folder: " + word
                found.append(m.group(1))
    return found


def mk_sources(path):
    text = _strip_comments(open(path).read())
    dirs = set(re.findall(r"^\s*(\w+)\s*:?=\s*\$\(USERMOD_DIR\)\s*$", text, re.M)) | {"USERMOD_DIR"}
    found = []
    for value in re.findall(r"^\s*SRC_USERMOD(?:_C)?\s*\+=\s*(.+)$", text, re.M):
        for word in value.split():
            m = re.fullmatch(r"\$\((\w+)\)/(.+)", word)
            assert m and m.group(1) in dirs, "source not relative to the module folder: " + word
            found.append(m.group(2))
    return found


@pytest.mark.parametrize("name", MODULES)
def test_cmake_and_make_list_the_same_sources_and_all_of_them(name):
    d = os.path.join(CMODULES, name)
    cm = cmake_sources(os.path.join(d, "micropython.cmake"))
    mk = mk_sources(os.path.join(d, "micropython.mk"))
    assert len(cm) == len(set(cm)) and len(mk) == len(set(mk)), "a source listed twice"
    assert sorted(cm) == sorted(mk)
    on_disk = sorted(n for n in os.listdir(d) if n.endswith(".c"))
    assert sorted(cm) == on_disk


def test_the_top_cmake_file_includes_every_module():
    text = _strip_comments(open(os.path.join(CMODULES, "micropython.cmake")).read())
    included = re.findall(r"include\s*\(\s*\$\{CMAKE_CURRENT_LIST_DIR\}/(\w+)/micropython\.cmake\s*\)", text)
    assert sorted(included) == MODULES


def test_parsers_read_both_styles():
    # The readers above, on the two forms MicroPython's examples use.
    import tempfile

    with tempfile.TemporaryDirectory() as t:
        c = os.path.join(t, "micropython.cmake")
        with open(c, "w") as f:
            f.write("add_library(usermod_x INTERFACE)\n# ${CMAKE_CURRENT_LIST_DIR}/old.c\n"
                    "target_sources(usermod_x INTERFACE\n    ${CMAKE_CURRENT_LIST_DIR}/a.c\n"
                    "    ${CMAKE_CURRENT_LIST_DIR}/b.c\n)\n")
        m = os.path.join(t, "micropython.mk")
        with open(m, "w") as f:
            f.write("X_DIR := $(USERMOD_DIR)\nSRC_USERMOD += $(X_DIR)/a.c\nSRC_USERMOD_C += $(USERMOD_DIR)/b.c\n")
        assert cmake_sources(c) == ["a.c", "b.c"]
        assert mk_sources(m) == ["a.c", "b.c"]
