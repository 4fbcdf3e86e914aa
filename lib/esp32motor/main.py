# Device entry point, kept apart from app.py so the simulator never imports
# the hardware layer.


def start():
    from .app import run
    from .hw.device import Board

    run(Board())
