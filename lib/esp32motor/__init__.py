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


def cold(part, fn, *args):
    # fn(*args), a function of the cold part named `part`, then the part
    # released (whether it returned or raised): a forwarding stub's call.
    try:
        return fn(*args)
    finally:
        release(part)
