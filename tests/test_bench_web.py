"""``insd bench daemon --web``: the page's process is found, measured and fed; the
daemon runs at the nice and the real-time priority asked for."""

from __future__ import annotations

import pytest

from daq.bench import daemon as bench_daemon


@pytest.mark.timeout(300)
def test_the_bench_measures_the_page_process_and_an_open_page():
    r = bench_daemon.run(seconds=4.0, warmup=1.0, web="page", nice=3)
    assert r["web"] == "page" and r["pos_messages"] > 100
    assert r["web_peak_rss_mb"] > 20.0  # a Python process with Starlette and uvicorn
    assert r["web_cpu_percent"] is not None and r["web_cpu_percent"] > 0.0
    assert r["page_updates_hz"] >= 5.0  # the floor; web.update_hz is 10
    assert r["nice"] == 3  # the daemon's, read from /proc (--nice: the unit's Nice=)


def test_an_unknown_web_mode_is_refused():
    with pytest.raises(ValueError, match="one of off, on, page"):
        bench_daemon.run(seconds=1.0, web="browser")


@pytest.mark.timeout(300)
@pytest.mark.parametrize(("subscriber_rt", "subscriber"), [(None, "fifo 9"), (0, "other")])
def test_with_rt_the_daemon_and_the_reading_subscriber_run_sched_fifo(subscriber_rt, subscriber):
    from daq.daemon import realtime
    from tests.test_daemon_realtime import rt_permitted

    if why := rt_permitted():
        pytest.skip(why)
    r = bench_daemon.run(seconds=2.0, warmup=0.5, web="on", rt=9, subscriber_rt=subscriber_rt)
    assert r["rt"] == 9 and r["pos_messages"] > 50
    assert r["scheduling"] == "fifo 9"  # every thread of the daemon, read from the kernel
    assert r["subscriber_scheduling"] == subscriber  # --subscriber-rt 0: the daemon's alone
    assert r["web_scheduling"] == "other"
    assert realtime.describe() == "other"  # the bench's own thread put back


def test_an_rt_priority_beyond_99_is_refused():
    with pytest.raises(ValueError, match="rt 100: a SCHED_FIFO priority 1 .. 99"):
        bench_daemon.run(seconds=1.0, rt=100)
    with pytest.raises(ValueError, match="subscriber rt -1: a SCHED_FIFO priority"):
        bench_daemon.run(seconds=1.0, rt=9, subscriber_rt=-1)
