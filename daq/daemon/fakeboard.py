"""``python -m daq.daemon.fakeboard --link PATH``: hal's fake board in a process of its own.

Serves the simulated trailer (hal.fake.FakeBoard: one survey of the built-in route,
the exact wire bytes of a real board) on a pseudo-terminal behind the symlink PATH
until the survey ends or SIGTERM, so that a ``kind = "serial"`` config can point the
daemon at it as at a real board: ``insd bench daemon`` does, to measure the daemon
alone rather than daemon plus simulator.
"""

from __future__ import annotations

import argparse
import signal
import sys


def main(argv=None) -> int:
    from hal.fake import FakeBoard

    ap = argparse.ArgumentParser(prog="python -m daq.daemon.fakeboard")
    ap.add_argument("--link", required=True, help="symlink to the pty's host side")
    ap.add_argument("--fast", action="store_true", help="as fast as the reader takes it")
    ap.add_argument("--ascii", action="store_true", help="the $IMU line protocol")
    a = ap.parse_args(argv)
    board = FakeBoard.from_sim()
    pty = board.serve_pty(
        "ascii" if a.ascii else "binary", "fast" if a.fast else "realtime", link=a.link
    )
    signal.signal(signal.SIGTERM, lambda *_: board.stop.set())
    try:
        while not board.stop.wait(0.2) and board.sent < len(board.counter):
            pass
    except KeyboardInterrupt:
        pass
    board.stop.set()
    pty.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
