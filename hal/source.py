"""One face for every source of frames (serial, CAN, fake, replay, plugins).

Like python-can's ``Bus``: the backend is picked by the config's ``kind`` and
every backend offers the same four calls::

    src = open_source({"kind": "serial", "port": "/dev/serial/by-id/usb-insd_ADC6-if00"})
    while running:
        block = src.read(max_frames=1000, timeout=0.1)   # FrameBlock, maybe empty
    src.health()                                         # {"frames": ..., "crc_errors": ...}
    src.close()

A third-party backend is a ``Source`` subclass (a device's few calls, see
:class:`Source`; the base opens, reopens and reports) published under the entry point
group ``insd.sources`` (name = its ``kind``), or registered at run time with
:func:`register_source` (``hal.registry``).
"""

from __future__ import annotations

import errno
import grp
import os
import termios
import time
from typing import Any

from pydantic import BaseModel

from hal.config import BUILTIN_KINDS, parse_source_config
from hal.frames import DEFAULT_RATE_HZ, FrameBlock, FrameBuffer
from hal.health import Health
from hal.registry import SourceError, register_source, source_class

RECONNECT_S = 1.0  # retry period after a device was lost, s (the config's reconnect_s if any)

__all__ = [
    "DelegatingSource",
    "Source",
    "SourceError",
    "make_source",
    "open_source",
    "register_source",
    "source_class",
]


def _errno_of(e: BaseException | None) -> int | None:
    """The errno somewhere in an exception's chain (pyserial and python-can wrap the
    OSError, termios.error carries it as its first argument)."""
    for _ in range(6):
        if e is None:
            return None
        err = getattr(e, "errno", None)
        if isinstance(err, int):
            return err
        if isinstance(e, termios.error) and e.args and isinstance(e.args[0], int):
            return e.args[0]
        e = e.__cause__ or e.__context__
    return None


def _flock_holder(path: str) -> int | None:
    """The pid holding a flock on ``path``, from /proc/locks (Linux), if any."""
    try:
        st = os.stat(path)
        want = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        with open("/proc/locks") as f:
            for line in f:
                parts = line.split()
                if len(parts) > 5 and parts[1] == "FLOCK" and parts[5] == want:
                    return int(parts[4])
    except (OSError, ValueError):
        pass
    return None


def describe_open_error(path: str, e: BaseException) -> str:
    """Why the device at ``path`` did not open (or went away), in words a field crew
    can act on: "no such device", "busy: used by another process (locked by pid N)",
    "permission denied: ... group ...", "not a serial device", or the error itself."""
    err = _errno_of(e)
    if err == errno.ENOENT:
        hint = "" if "/by-id/" in path else ": prefer /dev/serial/by-id/..."
        return f"no such device (not plugged in, or a wrong path{hint})"
    if err in (errno.ENODEV, errno.ENXIO):
        return "no such device (unplugged?)"
    if err == errno.EAGAIN:  # pyserial's exclusive flock, held elsewhere
        pid = _flock_holder(path)
        return "busy: used by another process (locked" + (f" by pid {pid})" if pid else ")")
    if err == errno.EBUSY:
        return "busy: used by another process (opened exclusively, TIOCEXCL)"
    if err in (errno.EACCES, errno.EPERM):
        try:
            st = os.stat(path)
            group = grp.getgrgid(st.st_gid).gr_name
            how = f"add the user to group {group!r} (the device is mode {st.st_mode & 0o777:04o})"
        except (OSError, KeyError):
            how = "add the user to the device's group (dialout)"
        return f"permission denied: {how}"
    if err in (errno.EISDIR, errno.ENOTTY):
        return "not a serial device"
    if err == errno.EIO:
        return "I/O error (the device is failing, or was unplugged)"
    if err == errno.ENETDOWN:
        return "the interface is down (ip link set ... up)"
    if err == errno.EAFNOSUPPORT:
        return "no SocketCAN in this kernel (modprobe can-raw)"
    return str(e) or type(e).__name__


class Source:
    """A stream of :class:`FrameBlock` from one board.

    ``read`` never raises on bad data or a vanished device; it counts them in
    :meth:`health` and returns what it has (possibly an empty block). ``open`` may
    raise :class:`SourceError` when the device cannot be opened at all.
    ``last_error`` says why the device is not delivering, as the latest failed open or
    reopen, or the read that lost it, left it ("" while all is well): the daemon logs it
    when it changes and puts it in status.

    The base owns a device's life, as python-can's ``BusABC`` owns the receive
    contract and its backends implement ``_recv_internal``: opening it (idempotent) and
    saying why it does not open, the reads that lose it (counted in ``read_errors``,
    said in ``last_error``), dropping it after ``errors_to_reopen`` of them in a row,
    reopening it every ``reconnect_s`` (counted in ``reconnects``) and closing it. A
    device backend implements only what it alone knows:

    - ``_connect()``: open the device and return its handle, raising one of
      ``open_errors`` when it cannot;
    - ``_receive(timeout)``: wait up to ``timeout`` s for data on ``self._device`` and
      return its frames, calling ``self._lost(e, timeout)`` when the device failed;
    - ``_disconnect(device)``: release a handle;
    - ``_where()``: the device in words ("serial port /dev/..."), and ``_why(e)``: why
      an error stopped it, in words a field crew can act on.

    A source that is no device (a delegating one, :class:`DelegatingSource`) overrides
    ``open``, ``read`` and ``close`` instead.
    """

    kind: str = ""
    open_errors: tuple[type[BaseException], ...] = (OSError,)  # "cannot open (yet)"
    errors_to_reopen = 1  # failed reads in a row that mean the device is gone

    def __init__(self, config: BaseModel):
        self.config = config
        self.nch: int = getattr(config, "nch", 6)
        self.rate_hz: float = getattr(config, "rate_hz", DEFAULT_RATE_HZ)
        self.reconnect_s = float(getattr(config, "reconnect_s", RECONNECT_S))
        self._health = Health()
        self._pending = FrameBuffer(self.nch)
        self.last_error = ""
        self._device: Any = None  # the open device's handle (None: not open, or lost)
        self._closed = True  # not opened, or closed: no reopening
        self._errors_in_row = 0
        self._failed = False  # the read under way lost the device
        self._next_retry = 0.0  # monotonic time of the next reopening

    # -- what a device backend implements ------------------------------------------

    def _connect(self) -> Any:
        """Open the device; its handle."""
        raise NotImplementedError

    def _receive(self, timeout: float) -> FrameBlock:
        """Wait up to ``timeout`` s for data on ``self._device``; its frames."""
        raise NotImplementedError

    def _disconnect(self, device: Any) -> None:
        """Release the handle ``device`` (it may raise: a dead device's)."""

    def _where(self) -> str:
        """The device, in words."""
        return self.kind

    def _why(self, e: BaseException) -> str:
        """Why ``e`` stopped the device, in words."""
        return str(e) or type(e).__name__

    def _cannot_open(self, e: BaseException) -> str:
        """The reason the device did not open (and ``last_error`` from now on)."""
        self.last_error = f"cannot open {self._where()}: {self._why(e)}"
        return self.last_error

    # -- the life of a device ------------------------------------------------------

    def open(self) -> None:
        """Open the device (idempotent); SourceError saying why it cannot."""
        if self._device is not None:
            return
        try:
            self._device = self._connect()
        except self.open_errors as e:
            raise SourceError(self._cannot_open(e)) from e
        self._closed = False
        self._errors_in_row = 0
        self.last_error = ""

    def _poll(self, timeout: float) -> FrameBlock:
        """Wait up to ``timeout`` s for data and return the frames it held: the device's,
        reopened first if it was lost and its retry is due."""
        if self._closed:
            time.sleep(min(timeout, 0.01))
            return FrameBlock.empty(0, self.nch)
        if self._device is None and not self._reconnect(timeout):
            return FrameBlock.empty(0, self.nch)
        self._failed = False
        blk = self._receive(timeout)
        if self._errors_in_row and not self._failed:  # it answers again
            self._errors_in_row = 0
            self.last_error = ""
        return blk

    def _lost(self, e: BaseException, timeout: float, got: bool = False) -> None:
        """The read under way failed with ``e``: counted, said in ``last_error``; the
        ``errors_to_reopen``-th in a row drops the device, to be reopened every
        ``reconnect_s``. Before that the read waits a little, unless it ``got`` data:
        a failing device answers at once, and the loop must not spin."""
        self._failed = True
        self._health.read_errors += 1
        self._errors_in_row += 1
        self.last_error = f"{self._where()} lost: {self._why(e)}"
        if self._errors_in_row >= self.errors_to_reopen:
            self._drop()
        elif not got:
            time.sleep(min(timeout, 0.02))

    def _dropped(self) -> None:
        """Hook: the device was dropped (a stream decoder forgets its partial frame)."""

    def _drop(self) -> None:
        device, self._device = self._device, None
        try:
            if device is not None:
                self._disconnect(device)
        except Exception:  # noqa: BLE001 - releasing a dead device may fail any way it likes
            pass
        self._next_retry = time.monotonic() + self.reconnect_s
        self._dropped()

    def _reconnect(self, timeout: float) -> bool:
        """Reopen the lost device if its retry is due (waiting for it up to ``timeout``
        s); whether it is open."""
        wait = self._next_retry - time.monotonic()
        if wait > 0:
            time.sleep(min(wait, timeout))
            if time.monotonic() < self._next_retry:
                return False
        try:
            self._device = self._connect()
        except self.open_errors as e:
            self._cannot_open(e)  # the reason of every failed reopen, in last_error
            self._next_retry = time.monotonic() + self.reconnect_s
            return False
        self._health.reconnects += 1
        self._errors_in_row = 0
        self.last_error = ""
        return True

    def read(self, max_frames: int = 1024, timeout: float = 0.1) -> FrameBlock:
        """Up to ``max_frames`` frames, waiting at most ``timeout`` s for the first."""
        deadline = time.monotonic() + timeout
        while self._pending.n == 0:
            blk = self._poll(max(0.0, deadline - time.monotonic()))
            self._pending.append(blk.counter, blk.host_time, blk.counts, blk.din)
            if time.monotonic() >= deadline:
                break
        return self._pending.take(max_frames)

    def close(self) -> None:
        """Release the device (idempotent)."""
        self._closed = True
        device, self._device = self._device, None
        if device is not None:
            self._disconnect(device)

    def health(self) -> dict[str, int]:
        """Counters since open: frames, crc_errors, invalid_bytes, counter_gaps, ..."""
        return self._health.as_dict()

    def take_resets(self) -> list:
        """Board restarts (its counter went back) confirmed since the last call, oldest
        first, as :class:`hal.health.CounterReset` (``counter``: the widened counter of the
        first frame after it, ``last``: of the last frame before, ``raw``: the board's new
        counter, ``gap``: samples of downtime left in the timebase, ``host_time``: s)."""
        return self._health.take_resets()

    def __enter__(self) -> Source:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class DelegatingSource(Source):
    """A source serving another's frames: ``inner``, made by :meth:`_make_inner` and
    opened by ``open``. Its reads, board restarts, ``last_error`` (the inner's is what
    fails: a pty, a bus) and counters are the inner source's; an inner source retired
    (:meth:`_retire`: closed, as the fake board's laps are one after another) leaves
    its counters in :meth:`health`."""

    def __init__(self, config: BaseModel):
        super().__init__(config)
        self.inner: Source | None = None

    def _make_inner(self) -> Source:
        """The source to serve (not yet opened, or opened: ``open`` is idempotent)."""
        raise NotImplementedError

    def open(self) -> None:
        if self.inner is None:
            inner = self._make_inner()
            inner.open()
            self.inner = inner

    def read(self, max_frames: int = 1024, timeout: float = 0.1) -> FrameBlock:
        if self.inner is None:  # not open: as quiet as a device with nothing to say
            time.sleep(timeout)
            return FrameBlock.empty(0, self.nch)
        return self.inner.read(max_frames, timeout)

    @property
    def last_error(self) -> str:
        return self.inner.last_error if self.inner is not None else self._last_error

    @last_error.setter
    def last_error(self, value: str) -> None:
        self._last_error = value

    def take_resets(self) -> list:
        return self.inner.take_resets() if self.inner is not None else []

    def health(self) -> dict[str, int]:
        if self.inner is None:
            return self._health.as_dict()
        h = Health(**self._health.as_dict())
        h.add(Health(**self.inner.health()))
        return h.as_dict()

    def _retire(self) -> None:
        """Close the inner source; its counters stay in this one's."""
        inner, self.inner = self.inner, None
        if inner is not None:
            self._health.add(Health(**inner.health()))
            inner.close()

    def close(self) -> None:
        self._retire()


def make_source(config: dict[str, Any] | BaseModel) -> Source:
    """Build (but do not open) the source a ``[source]`` config describes."""
    if isinstance(config, dict):
        config = parse_source_config(config)
    kind = config.kind
    cls = source_class(kind)
    if kind not in BUILTIN_KINDS and hasattr(cls, "Config"):
        config = cls.Config.model_validate(config.model_dump())  # the plugin's own model
    return cls(config)


def open_source(config: dict[str, Any] | BaseModel) -> Source:
    """Build and open a source."""
    src = make_source(config)
    src.open()
    return src
