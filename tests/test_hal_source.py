"""The device lifecycle hal.source.Source owns for every backend: open and why not, reads
that lose the device, reopening every reconnect_s, close; a backend writes only its
device's calls (here a scripted one, as a plugin would)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hal.frames import FrameBlock
from hal.source import DelegatingSource, Source, SourceError


class Flaky(Source):
    """A device that answers from a script: "ok" (one frame), "fail" (an OSError), and
    whose opening fails while ``self.refuse`` says so."""

    kind = "flaky"
    errors_to_reopen = 2

    def __init__(self, script, refuse=()):
        super().__init__(None)
        self.script, self.refuse, self.opened, self.closed = list(script), list(refuse), 0, 0
        self.counter = 0
        self.reconnect_s = 0.02

    def _where(self):
        return "flaky device"

    def _connect(self):
        if self.refuse and self.refuse.pop(0):
            raise OSError(2, "No such file or directory")
        self.opened += 1
        return object()

    def _disconnect(self, device):
        self.closed += 1

    def _receive(self, timeout):
        step = self.script.pop(0) if self.script else "idle"
        if step == "fail":
            self._lost(OSError(5, "Input/output error"), timeout)
            return FrameBlock.empty(0, self.nch)
        if step == "idle":
            return FrameBlock.empty(0, self.nch)
        self.counter += 1
        return FrameBlock(
            np.array([self.counter]),
            np.array([time.monotonic()]),
            np.zeros((1, 6), np.int32),
            np.zeros(1, np.uint16),
        )


def test_a_device_that_does_not_open_says_why():
    src = Flaky([], refuse=[True])
    with pytest.raises(SourceError, match=r"^cannot open flaky device: \[Errno 2\]") as e:
        src.open()
    assert src.last_error == str(e.value)
    src.open()  # the next attempt opens it
    assert src.last_error == "" and src.opened == 1
    src.open()  # idempotent
    assert src.opened == 1


def test_lost_reads_are_counted_and_said_and_a_good_one_ends_the_streak():
    src = Flaky(["fail", "ok"])
    src.open()
    assert len(src.read(10, timeout=0.01)) == 0
    assert src.health()["read_errors"] == 1 and "flaky device lost" in src.last_error
    assert len(src.read(10, timeout=0.05)) == 1  # one failure of two: kept, answers again
    assert src.last_error == "" and src.closed == 0 and src.health()["reconnects"] == 0


def test_enough_failures_in_a_row_drop_the_device_reopened_every_reconnect_s():
    src = Flaky(["fail", "fail", "ok"], refuse=[False, True])
    src.open()
    src.read(10, timeout=0.01)
    src.read(10, timeout=0.01)
    assert src.closed == 1 and src.health()["read_errors"] == 2  # dropped
    deadline = time.monotonic() + 2.0
    while "cannot open" not in src.last_error and time.monotonic() < deadline:
        src.read(10, timeout=0.01)
    assert src.last_error.startswith("cannot open flaky device")  # a failed reopen, said
    assert src.health()["reconnects"] == 0
    got = []
    while not got and time.monotonic() < deadline:
        got = src.read(10, timeout=0.05).counter.tolist()
    assert got == [1] and src.health()["reconnects"] == 1 and src.last_error == ""
    src.close()
    assert src.closed == 2
    t0 = time.monotonic()
    assert len(src.read(10, timeout=0.05)) == 0  # closed: waits, never reopens
    assert time.monotonic() - t0 >= 0.05 and src.opened == 2


class Relay(DelegatingSource):
    """A source serving a new Flaky device each time it is opened."""

    def __init__(self, script):
        super().__init__(None)
        self.script = script

    def _make_inner(self):
        return Flaky(list(self.script))


def test_a_delegating_source_is_its_inner_one_and_keeps_retired_counters():
    src = Relay(["ok", "fail", "ok"])
    t0 = time.monotonic()
    assert len(src.read(10, timeout=0.05)) == 0 and time.monotonic() - t0 >= 0.05  # not open
    src.open()
    inner = src.inner
    src.open()  # idempotent
    assert src.inner is inner and inner.opened == 1
    assert src.read(10, timeout=0.05).counter.tolist() == [1]
    src.read(10, timeout=0.01)
    assert src.last_error == inner.last_error != ""  # the inner's, what fails
    assert src.health()["read_errors"] == 1 and src.health()["frames"] == 0
    src._retire()
    assert inner.closed == 1 and src.inner is None and src.last_error == ""
    src.open()  # a second inner (a lap): the first one's counters stay
    src.read(10, timeout=0.01)
    src.read(10, timeout=0.01)
    assert src.health()["read_errors"] == 2
    src.close()
    assert src.health()["read_errors"] == 2 and src.inner is None
