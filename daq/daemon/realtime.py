"""Real-time CPU scheduling for the daemon: SCHED_FIFO / SCHED_RR, as systemd's
``CPUSchedulingPolicy=`` and ``CPUSchedulingPriority=`` give it (docs/daemon.md, "Real-time
scheduling").

Linux schedules threads: a new thread inherits its creator's policy, and so does a child
process (fork). Under the unit the policy is set before ``exec``, so every thread of the
daemon has it (acquisition, the navigator loop, ZeroMQ's I/O threads, the fsync and
gpio threads). ``[daemon] scheduling`` does the same from the config, for every thread
the process has at that point (:func:`apply`, before the others start). The web page's
server is a child that must not have it: :func:`child_preexec` puts it back to
SCHED_OTHER between fork and exec, before it runs any of its own code.
"""

from __future__ import annotations

import os

#: the config's names of the real-time policies, and systemd's (CPUSchedulingPolicy=)
POLICIES = {"fifo": os.SCHED_FIFO, "rr": os.SCHED_RR}
#: the priority with no ``[daemon] priority`` (1..99): above every normal task, below the
#: kernel's threaded interrupt handlers (50) and its per-CPU watchdog threads (99)
DEFAULT_PRIORITY = 10
_NAMES = {
    os.SCHED_OTHER: "other",
    os.SCHED_FIFO: "fifo",
    os.SCHED_RR: "rr",
    os.SCHED_BATCH: "batch",
    os.SCHED_IDLE: "idle",
}


def describe(pid: int = 0) -> str:
    """The policy of thread ``pid`` (0: the calling one; a process's pid: its main
    thread): ``"fifo 10"``, ``"rr 5"``, or the name of a normal policy (``"other"``)."""
    policy = os.sched_getscheduler(pid)
    name = _NAMES.get(policy & ~os.SCHED_RESET_ON_FORK, str(policy))
    if policy & ~os.SCHED_RESET_ON_FORK in POLICIES.values():
        return f"{name} {os.sched_getparam(pid).sched_priority}"
    return name


def is_realtime(pid: int = 0) -> bool:
    return os.sched_getscheduler(pid) & ~os.SCHED_RESET_ON_FORK in POLICIES.values()


def threads(pid: int | None = None) -> list[int]:
    """The thread ids of process ``pid`` (None: this one)."""
    where = f"/proc/{pid}/task" if pid else "/proc/self/task"
    return sorted(int(t) for t in os.listdir(where))


def apply(policy: str, priority: int) -> None:
    """Every thread of this process to ``policy`` (``fifo``, ``rr``) at ``priority``
    (1..99), as systemd's CPUSchedulingPolicy= would have started it. Raises
    PermissionError (needs CAP_SYS_NICE, or an RLIMIT_RTPRIO of at least ``priority``;
    systemd's RestrictRealtime=yes refuses it whatever the privileges) or ValueError."""
    if policy not in POLICIES:
        raise ValueError(f"policy {policy!r}: one of {', '.join(POLICIES)}")
    if not 1 <= priority <= 99:
        raise ValueError(f"priority {priority}: 1 .. 99")
    param = os.sched_param(priority)
    for tid in threads():
        try:
            os.sched_setscheduler(tid, POLICIES[policy], param)
        except ProcessLookupError:  # a thread that ended meanwhile
            pass


def this_thread(policy: str, priority: int) -> None:
    """The calling thread (and the threads it starts later) to ``policy`` at
    ``priority``; PermissionError as :func:`apply`."""
    os.sched_setscheduler(0, POLICIES[policy], os.sched_param(priority))


def normal() -> None:
    """The calling thread back to SCHED_OTHER (its nice kept). Always permitted."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def child_preexec():
    """For ``subprocess.Popen(preexec_fn=...)`` of a child that must not be real time:
    :func:`normal` if this thread is, else None (no preexec: Popen keeps its fast path)."""
    return normal if is_realtime() else None


def policy_of_threads(pid: int) -> dict[int, str]:
    """{thread id: :func:`describe`} for every thread of process ``pid``."""
    out = {}
    for tid in threads(pid):
        try:
            out[tid] = describe(tid)
        except (ProcessLookupError, FileNotFoundError):
            pass
    return out
