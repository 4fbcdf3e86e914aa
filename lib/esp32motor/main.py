# Device entry point, kept apart from app.py so the simulator never imports
# the hardware layer.


def start():
    from .app import run
    from .hw.device import Board

    run(Board())


def leave_safe_mode(reset=True):
    # Typed at the REPL (see the safe-mode message): clear the crash count
    # and start the firmware again with a reset.
    from .hw.device import Board
    from .safety import Boot

    board = Board()
    Boot(board.storage).leave()
    print("safe mode cleared" + (", resetting" if reset else ""))
    if reset:
        board.reset()
