"""Real-time scheduling (``[daemon] scheduling``, daq.daemon.realtime): the daemon's threads run
SCHED_FIFO, the page's server does not; where it is not permitted the daemon says so and
runs on. Real daemon processes on the fake board."""

from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path

import pytest

from daq.bench.daemon import web_server_pid
from daq.config import ConfigError, parse_config
from daq.daemon import realtime
from tests.test_web_daemon import FAKE, wait_for


def rt_permitted() -> str:
    """ "" if this process may use SCHED_FIFO, else why not (tried on a thread of its own,
    which then ends: nothing else changes)."""
    why = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError as e:
            why.append(
                f"SCHED_FIFO not permitted here ({e.strerror}): needs root, "
                "CAP_SYS_NICE or RLIMIT_RTPRIO"
            )

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return why[0] if why else ""


needs_rt = pytest.mark.skipif(bool(rt_permitted()), reason=rt_permitted() or "permitted")


def sched_policy(pid: int) -> int:
    """The ``policy`` field of /proc/PID/sched (0 normal, 1 fifo, 2 rr), as the kernel
    reports it."""
    for line in Path(f"/proc/{pid}/sched").read_text().splitlines():
        if line.startswith("policy"):
            return int(line.split(":")[1])
    raise AssertionError(f"no policy line in /proc/{pid}/sched")


def test_the_priority_needs_a_real_time_policy_and_both_are_checked():
    with pytest.raises(ConfigError, match=r"daemon\.priority: 20 is a real-time priority"):
        parse_config({"daemon": {"priority": 20}})
    with pytest.raises(ConfigError, match=r"daemon\.priority: Input should be less than"):
        parse_config({"daemon": {"scheduling": "fifo", "priority": 100}})
    with pytest.raises(ConfigError, match=r"daemon\.scheduling: Input should be 'inherit'"):
        parse_config({"daemon": {"scheduling": "deadline"}})
    d = parse_config({"daemon": {"scheduling": "rr"}}).daemon
    assert (d.scheduling, d.priority) == ("rr", None)  # realtime.DEFAULT_PRIORITY then
    assert parse_config({}).daemon.scheduling == "inherit"


@needs_rt
def test_the_daemon_runs_sched_fifo_on_every_thread_and_its_page_server_does_not(daemon_factory):
    d = daemon_factory(FAKE + '[daemon]\nscheduling = "fifo"\npriority = 7\n')
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    wpid = wait_for(lambda: web_server_pid(d.proc.pid))
    wait_for(lambda: len(realtime.threads(wpid)) > 1)  # uvicorn up, its threads started
    threads = realtime.policy_of_threads(d.proc.pid)
    assert len(threads) >= 4  # main, acquisition, ZeroMQ's I/O and reaper, fsync...
    assert set(threads.values()) == {"fifo 7"}, threads
    assert sched_policy(d.proc.pid) == os.SCHED_FIFO
    page = realtime.policy_of_threads(wpid)
    assert set(page.values()) == {"other"}, page
    assert sched_policy(wpid) == os.SCHED_OTHER
    assert os.getpriority(os.PRIO_PROCESS, wpid) >= 10  # and below the daemon, as before
    assert "real-time scheduling: fifo 7 (daemon.scheduling)" in d.output()
    d.pump(seconds=0.5)
    assert d.terminate() < 2.0 and d.proc.returncode == 0


@needs_rt
@pytest.mark.skipif(shutil.which("chrt") is None, reason="chrt (util-linux) not installed")
def test_started_real_time_as_the_unit_does_the_page_server_still_is_not(daemon_factory):
    """CPUSchedulingPolicy=rr, CPUSchedulingPriority=3: the policy set before exec (chrt
    does it as systemd does), ``[daemon] scheduling`` left at inherit."""
    d = daemon_factory(FAKE, wrap=["chrt", "--rr", "3"])
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    wpid = wait_for(lambda: web_server_pid(d.proc.pid))
    assert set(realtime.policy_of_threads(d.proc.pid).values()) == {"rr 3"}
    assert set(realtime.policy_of_threads(wpid).values()) == {"other"}
    assert "real-time scheduling: rr 3 (as started)" in d.output()


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="setpriv (util-linux) not installed")
@pytest.mark.skipif(os.geteuid() != 0, reason="drops CAP_SYS_NICE from root's set: needs root")
def test_not_permitted_it_warns_naming_the_field_and_surveys_on(daemon_factory):
    d = daemon_factory(
        FAKE + '[daemon]\nscheduling = "fifo"\n[web]\nenabled = false\n',
        wrap=["setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice"],
    )
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "align")
    out = d.output()
    assert "daemon.scheduling: cannot run fifo at priority 10 (Operation not permitted)" in out
    assert "CPUSchedulingPolicy=" in out
    assert set(realtime.policy_of_threads(d.proc.pid).values()) == {"other"}
