"""numba's cache directory follows the sources of ins, so no stale kernel survives an
update that changed only a kernel another one calls."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from daq.numbacache import cache_dir, source_hash

ROOT = Path(__file__).resolve().parents[1]


def test_the_directory_changes_with_any_source_and_nests_once(tmp_path):
    src = tmp_path / "pkg"
    src.mkdir()
    (src / "a.py").write_text("x = 1\n")
    (src / "b.py").write_text("y = 2\n")
    h1 = source_hash(src)
    (src / "b.py").write_text("y = 3\n")  # the callee's file only
    h2 = source_hash(src)
    assert h1 != h2 and len(h2) == 12
    assert cache_dir({"NUMBA_CACHE_DIR": "/var/cache/insd/numba"}, src) == (
        f"/var/cache/insd/numba/insd-{h2}"
    )
    # a child process inherits the parent's choice and does not nest another level
    assert cache_dir({"NUMBA_CACHE_DIR": f"/c/insd-{h1}"}, src) == f"/c/insd-{h2}"
    assert cache_dir({"XDG_CACHE_HOME": "/home/u/.cache"}, src) == (
        f"/home/u/.cache/insd/numba/insd-{h2}"
    )


def test_importing_daq_points_numba_there(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    code = ("import daq, numba, os; print(os.environ['NUMBA_CACHE_DIR']); "
            "print(numba.config.CACHE_DIR)")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()  # fmt: skip
    want = str(tmp_path / f"insd-{source_hash(ROOT / 'ins')}")
    assert out == [want, want] and Path(want).is_dir()
