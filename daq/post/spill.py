"""Arrays in files for the office adjustment of a long traverse (``insd adjust``): an
``ins.buffers.Store`` whose arrays are memory maps of files in a temporary directory.

The smoother keeps every epoch of the filter and every sample's nominal back to the
previous known point, and the stitcher every sample since, so that the closure there
reaches the whole traverse: 0.4 kB a sample in all, 6 GB for an eight-hour day closed at
its ends. In files, what the process holds is what it touches: ``release`` (which
``ins`` calls where what was written is done with, and the navigation between chunks)
lets the mapped pages go from the process (``madvise(MADV_DONTNEED)``: the data stay in
the page cache and the file) once more than ``resident_mb`` of them are mapped in, and a
watcher thread does the same every ``interval`` s (a compiled pass over a long history
reads it all in one call; and a read of one row maps in a block of the file around it,
about 0.5 MB here, so that a row read of each of a day's 1841 segments mapped in 1 GB).
The numbers are the same bits as in memory: the arrays are float64 as before.
"""

from __future__ import annotations

import mmap
import os
import shutil
import tempfile
import threading
import weakref

import numpy as np

from ins.buffers import Store, enlarged

#: arrays smaller than this stay in memory (bytes): the many small ones cost nothing
SMALL = 1 << 20

_PAGE = os.sysconf("SC_PAGE_SIZE")


class DiskStore(Store):
    """Arrays of ``SMALL`` bytes or more in files under ``directory`` (a temporary one
    of ``dir``, removed by ``close``); use as a context manager."""

    def __init__(self, dir=None, resident_mb: float = 64.0, interval: float = 0.05) -> None:
        self.directory = tempfile.mkdtemp(prefix="insd-adjust-", dir=dir)
        self.resident = int(resident_mb * 2**20)
        self._base = _file_resident()  # the libraries' pages, not ours
        self._maps: weakref.WeakSet = weakref.WeakSet()  # the live mmap objects
        self._files = 0
        self._live: dict[str, int] = {}  # path -> its live maps
        self._sizes: dict[str, int] = {}  # path -> its length, bytes
        self.peak_file_mb = 0.0  # the files' largest total, MB (for the benchmark)
        self._stop = threading.Event()
        self._watch = threading.Thread(
            target=self._watcher, args=(interval,), name="insd-spill", daemon=True
        )
        self._watch.start()

    def _watcher(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self.release()

    # ------------------------------------------------------------------ arrays
    def empty(self, shape, dtype=float) -> np.ndarray:
        shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(k) for k in shape)
        dtype = np.dtype(dtype)
        if _nbytes(shape, dtype) < max(SMALL, 1):  # nothing to map: memory
            return np.empty(shape, dtype)
        self._files += 1
        return self._map(os.path.join(self.directory, f"{self._files}.bin"), shape, dtype)

    def _map(self, path: str, shape: tuple, dtype: np.dtype) -> np.ndarray:
        nbytes = max(_nbytes(shape, dtype), 1)  # numpy maps no empty file
        old = self._sizes.get(path, 0)
        if old < nbytes:  # longer only: a map of the old length lives
            with open(path, "a+b") as f:
                # the blocks reserved now: a sparse file on a full disk would kill the
                # process with SIGBUS at the first write into a page it cannot back
                try:
                    os.posix_fallocate(f.fileno(), old, nbytes - old)
                except OSError as e:
                    raise OSError(
                        e.errno,
                        f"no room for the traverse's records in {self.directory} "
                        f"({(nbytes - old) / 2**20:.0f} MB more, "
                        f"{sum(self._sizes.values()) / 2**20:.0f} MB there already): free "
                        "space there, set TMPDIR to a disk with room, or --in-memory",
                    ) from None
            self._sizes[path] = nbytes
            self.peak_file_mb = max(self.peak_file_mb, sum(self._sizes.values()) / 2**20)
        m = np.memmap(path, dtype, "r+", shape=shape)
        self._maps.add(m._mmap)
        self._live[path] = self._live.get(path, 0) + 1
        weakref.finalize(m._mmap, self._gone, path)
        # a plain array over the map (its views plain arrays, not numpy's memmap class)
        return m.view(np.ndarray)

    def _gone(self, path: str) -> None:
        """A map of ``path`` gone; the last one: the file too (its space back)."""
        self._live[path] -= 1
        if self._live[path] == 0:
            del self._live[path]
            self._sizes.pop(path, None)
            try:
                os.unlink(path)
            except OSError:
                pass

    def enlarged(self, a: np.ndarray, rows: int, n: int) -> np.ndarray:
        """A map of the same file, longer (or shorter): the rows written stay where they
        are, none copied. An array in memory grows as ``ins.buffers.enlarged``, into a
        file once it is large."""
        shape = (int(rows), *a.shape[1:])
        path = _file_of(a)
        if path is None or path not in self._live:
            if _nbytes(shape, a.dtype) < max(SMALL, 1):
                return enlarged(a, rows, n)
            grown = self.empty(shape, a.dtype)
            grown[:n] = a[:n]
            return grown
        return self._map(path, shape, a.dtype)

    def copy(self, a: np.ndarray) -> np.ndarray:
        out = self.empty(a.shape, a.dtype)
        out[...] = a
        return out

    def pieces(self, lengths, tail: tuple = (), dtype=float) -> list[np.ndarray]:
        """Views of one array (a file when large): a long traverse's thousands of
        segments are each too small for a file of their own, not together."""
        lengths = [int(k) for k in lengths]
        whole = self.empty((sum(lengths), *tail), dtype)
        edges = np.cumsum([0, *lengths])
        return [whole[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]

    # ------------------------------------------------------------------ memory
    def release(self) -> None:
        """The mapped pages let go of once more than ``resident`` bytes of file-backed
        pages are in beyond the libraries' (``/proc/self/statm``)."""
        if _file_resident() - self._base <= self.resident:
            return
        for m in list(self._maps):
            try:
                m.madvise(mmap.MADV_DONTNEED)
            except (ValueError, OSError):  # closed meanwhile
                pass

    def close(self) -> None:
        self._stop.set()
        self._watch.join()
        shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> DiskStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _file_of(a: np.ndarray) -> str | None:
    """The file ``a`` maps from its start (a view of a map of ours), or None."""
    b = a
    while b is not None:
        if isinstance(b, np.memmap):
            if b._mmap is None or b.ctypes.data != a.ctypes.data:
                return None
            return b.filename
        b = b.base
    return None


def _nbytes(shape: tuple, dtype: np.dtype) -> int:
    return int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize


def _file_resident() -> int:
    """Bytes of this process's resident file-backed pages (``statm``'s shared)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[2]) * _PAGE
    except OSError:
        return 0
