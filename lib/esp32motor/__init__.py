# ESP32 Motor & Servo Controller firmware package.
VERSION = "0.1.0"


def release(name):
    # Forget a cold part ("esp32motor.http.setup") after its call, so its
    # bytecode is not heap while nobody uses it; the next call loads it again
    # (a few ms from flash). Only for parts that keep no state between calls
    # and define no class another module keeps (docs/architecture.md,
    # "On-demand parts"); their text (qstrs) stays interned.
    import sys

    if sys.modules.pop(name, None) is not None:
        i = name.rfind(".")
        face = sys.modules.get(name[:i])
        if face is not None and name[i + 1:] in face.__dict__:
            delattr(face, name[i + 1:])


def cold(part, name, *args):
    # A forwarding stub's call of a cold part: the function `name` of the
    # module `part`, loaded for the call and released after it (returned or
    # raised), unless it was loaded already: then the call that loaded it
    # releases it (set_settings holds the settings text while its update and
    # public use it, so it is not loaded twice).
    import sys

    held = part in sys.modules
    fn = getattr(__import__(part, None, None, (name,)), name)
    try:
        return fn(*args)
    finally:
        if not held:
            release(part)
