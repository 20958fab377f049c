"""``insd bench publish``: the navigator loop's cost per wake-up, in process.

The daemon's main thread wakes once a read (``[daemon] read_period_ms``, 50 ms: 25
frames at 500 Hz, 20 times a second) and feeds the survey's pipeline: calibration,
navigator, ``pos`` messages (2 or 3 a read at 50 Hz) to the PUB socket, NMEA (5 fixes a
second) to a TCP client. This runs that pipeline as the default daemon has it (strategy
``smoother``, an origin on the Earth so the geodetic fields and NMEA are on) on the fake
board's frames, in the daemon's blocks, with a subscriber and an NMEA client on loopback
(read between blocks, in this thread, so they take no CPU from it), and reports the main
thread's CPU time (``time.thread_time``: what the thread itself ran, not the waits of a
shared machine) per block and per message, after a warm-up:

- ``block_us``: one wake-up's ``Pipeline.feed`` (mean); ``navigator_us``,
  ``publish_us`` (the ``pos`` messages: fields, geodesy, JSON, sends), ``nmea_us``
  (the NMEA feed, fixes and the batches without one) its parts;
- ``pos_message_us``: ``publish_us`` per message, ``send_us`` its ZeroMQ part;
- ``nmea_fix_us``: the NMEA feed's time per fix sent (five sentences);
- ``cpu_percent``: ``block_us`` at ``wakeups_hz``, the default read period's.

Warm caches in a tight loop: the daemon's wake-ups, 50 ms apart, find them cold and
take about twice as long (``insd bench daemon`` measures that whole).
"""

from __future__ import annotations

import socket
import time

import numpy as np
import zmq


def run(seconds: float = 100.0, warmup: float = 10.0, pos_rate_hz: float = 50.0) -> dict:
    """Feed ``seconds`` of the fake board after ``warmup`` s; returns the figures."""
    from daq.bench.benchmarks import daemon_batch
    from daq.config import FAKE_ORIGIN, parse_config
    from daq.daemon.nmeaserver import NmeaFeed, NmeaServer
    from daq.daemon.pipeline import Pipeline
    from daq.daemon.publisher import Publisher
    from hal.button import DinButton
    from hal.fake import FakeBoard
    from hal.frames import DEFAULT_RATE_HZ
    from hal.sim import Scenario

    rate = DEFAULT_RATE_HZ
    block = daemon_batch(rate)  # frames a read
    wakeups_hz = rate / block
    cfg = parse_config({"navigation": {"origin": FAKE_ORIGIN}})
    board = FakeBoard.from_sim(scenario=Scenario(interval=10.0, seed=3))
    n_warm, n = int(warmup * rate), int((warmup + seconds) * rate)
    blk = board.block()[:n]
    if len(blk) < n:
        raise ValueError(f"seconds: the fake board has {len(blk) / rate:.0f} s, not {n / rate:g}")
    blk.host_time[:] = 1000.0 + (np.arange(len(blk)) // block + 1) * block / rate
    ctx = zmq.Context()
    pub = Publisher(["tcp://127.0.0.1:0"], 1000, ctx)
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(pub.endpoints[0])
    server = NmeaServer("tcp://127.0.0.1:0").bind()
    nmea = NmeaFeed(cfg.nmea, cfg.navigation.origin, server)
    client = socket.create_connection(server.address)
    client.setblocking(False)
    time.sleep(0.3)  # the subscription reaches the PUB socket
    spent = dict.fromkeys(("navigator", "publish", "nmea", "send"), 0.0)
    counts = {"pos": 0, "fixes": 0}

    def timed(obj, name, key):
        f = getattr(obj, name)

        def w(*a):
            t0 = time.thread_time()
            r = f(*a)
            spent[key] += time.thread_time() - t0
            if key == "nmea":
                counts["fixes"] += r  # NmeaFeed.feed: the fixes sent
            return r

        setattr(obj, name, w)

    def send(topic, msg):
        if topic != "pos":
            pub.send(topic, msg)
            return
        t0 = time.thread_time()
        pub.send(topic, msg)
        spent["send"] += time.thread_time() - t0
        counts["pos"] += 1

    p = Pipeline(
        cfg.navigation.nav_config(),
        board.cal,
        "bench",
        send,
        pub.seq,
        rate_hz=rate,
        pos_rate_hz=pos_rate_hz,
        button=DinButton(cfg.button),
        utc_offset=1.7e9,
        observers=[nmea],
    )
    timed(p.nav, "process", "navigator")
    timed(p, "_publish", "publish")
    timed(nmea, "feed", "nmea")
    total, blocks = 0.0, 0
    try:
        for i in range(0, n, block):
            if i == n_warm:
                spent.update(dict.fromkeys(spent, 0.0))
                counts.update(pos=0, fixes=0)
                total, blocks = 0.0, 0
            t0 = time.thread_time()
            p.feed(blk[i : i + block])
            total += time.thread_time() - t0
            blocks += 1
            while sub.poll(0):
                sub.recv_multipart()
            try:
                while client.recv(65536):
                    pass
            except BlockingIOError:
                pass
    finally:
        client.close()
        server.close()
        pub.close()
        sub.close(0)
        ctx.term()
    us = 1e6
    return {
        "blocks": blocks,
        "block_frames": block,
        "pos_messages": counts["pos"],
        "nmea_fixes": counts["fixes"],
        "block_us": round(total / blocks * us, 1),
        "navigator_us": round(spent["navigator"] / blocks * us, 1),
        "publish_us": round(spent["publish"] / blocks * us, 1),
        "nmea_us": round(spent["nmea"] / blocks * us, 1),
        "pos_message_us": round(spent["publish"] / max(1, counts["pos"]) * us, 1),
        "send_us": round(spent["send"] / max(1, counts["pos"]) * us, 1),
        "nmea_fix_us": round(spent["nmea"] / max(1, counts["fixes"]) * us, 1),
        "wakeups_hz": wakeups_hz,
        "cpu_percent": round(100 * total / blocks * wakeups_hz, 2),
    }
