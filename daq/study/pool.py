"""Where a study's runs execute: in this process, a local process pool, or a Dask
cluster (``--dask ADDRESS``) when a study outgrows one machine.

Each is a ``concurrent.futures.Executor`` (Dask's through ``Client.get_executor``), so
the studies submit their runs the same way and get the same results: every run is a
pure function of its configuration and seed. Dask's workers must have insd installed,
at the version of the client (the scheduler ships only the function's arguments).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager


class PoolError(RuntimeError):
    """The executor asked for cannot be had; the message says why."""


@contextmanager
def executor(jobs: int = 1, dask: str | None = None) -> Iterator[Executor | None]:
    """An executor for ``dask`` (a scheduler address, ``tcp://HOST:8786``), else a pool
    of ``jobs`` processes, else None (``jobs`` <= 1: run in this process)."""
    if dask:
        try:
            from distributed import Client
        except ImportError as e:
            raise PoolError("--dask needs dask.distributed: pip install 'insd[dask]'") from e
        try:
            client = Client(dask, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise PoolError(f"--dask: cannot reach the scheduler at {dask}: {e}") from e
        try:
            with client.get_executor() as pool:
                yield pool
        finally:
            client.close()
    elif jobs > 1:
        with ProcessPoolExecutor(max_workers=min(jobs, os.cpu_count() or jobs)) as pool:
            yield pool
    else:
        yield None
