"""``python -m daq.daemon.fakeboard --link PATH``: hal's fake board in a process of its own.

Serves the simulated trailer (hal.fake.FakeBoard: one survey of the built-in route,
the exact wire bytes of a real board) on a pseudo-terminal behind the symlink PATH
until the survey ends or SIGTERM, so that a ``kind = "serial"`` config can point the
daemon at it as at a real board: ``insd bench daemon`` does, to measure the daemon
alone rather than daemon plus simulator.

``--gnss-link GNSS`` adds the same survey's GNSS receiver (``hal.sim.gnss``, at
``--gnss-rate`` Hz, ``--gnss-quality``, the antenna at ``--lever-arm`` from the IMU, the
start point at ``daq.config.FAKE_ORIGIN``) as NMEA on a second pty behind GNSS, there
before the board's: its UTC is the host's at the board's first frame plus the board
time, as a receiver's is true UTC while the board counts its samples, so a daemon whose
clock fit places the fixes on its samples gets them where the trailer was.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

LEVER_ARM = (0.3, 0.0, 1.2)  # the antenna from the IMU, body frame, m (as the study's)


def receiver(board, scenario, rate_hz: float, quality: str, lever_arm, pty):
    """The survey's receiver on ``pty`` (``hal.sim.gnss.NmeaPty``), its UTC of board
    time 0 the host's at ``board``'s first frame (``board.started``), started; None if
    the board is stopped before it starts."""
    from daq.config import FAKE_ORIGIN
    from hal.sim import simulate_scenario_chunks
    from hal.sim.gnss import NmeaPty, simulate_fixes

    while board.started is None and not board.stop.wait(0.001):
        pass
    if board.started is None:
        return None
    utc0 = board.started + (time.time() - time.monotonic())
    sc = simulate_scenario_chunks(scenario)
    origin = tuple(FAKE_ORIGIN[k] for k in ("latitude", "longitude", "height"))
    sim = simulate_fixes(
        sc.route, sc.profile, sc.earth, origin, 0.0, quality, rate_hz, sc.seed, utc0, lever_arm
    )
    return NmeaPty(sim, pty=pty).start()


def main(argv=None) -> int:
    from hal.fake import FakeBoard
    from hal.pty import PtyPair
    from hal.scenario import Scenario

    ap = argparse.ArgumentParser(prog="python -m daq.daemon.fakeboard")
    ap.add_argument("--link", required=True, help="symlink to the pty's host side")
    ap.add_argument("--fast", action="store_true", help="as fast as the reader takes it")
    ap.add_argument("--ascii", action="store_true", help="the $IMU line protocol")
    ap.add_argument("--gnss-link", default=None, help="symlink to the GNSS receiver's pty")
    ap.add_argument("--gnss-rate", type=float, default=1.0, help="fixes a second (1 .. 10)")
    ap.add_argument("--gnss-quality", default="rtk", help="rtk, rtk-float, dgps or code")
    ap.add_argument("--lever-arm", type=float, nargs=3, default=LEVER_ARM, metavar=("X", "Y", "Z"))
    a = ap.parse_args(argv)
    if a.gnss_link and a.fast:
        ap.error("--gnss-link: the receiver is real time (not with --fast)")
    scenario = Scenario()
    board = FakeBoard.from_sim(scenario=scenario)
    gnss_pty = PtyPair(a.gnss_link) if a.gnss_link else None
    pty = board.serve_pty(
        "ascii" if a.ascii else "binary", "fast" if a.fast else "realtime", link=a.link
    )
    signal.signal(signal.SIGTERM, lambda *_: board.stop.set())
    rx = None
    try:
        if gnss_pty is not None:
            rx = receiver(board, scenario, a.gnss_rate, a.gnss_quality, a.lever_arm, gnss_pty)
        while not board.stop.wait(0.2) and board.sent < len(board.counter):
            pass
    except KeyboardInterrupt:
        pass
    board.stop.set()
    if rx is not None:
        rx.stop()
    elif gnss_pty is not None:
        gnss_pty.close()
    pty.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
