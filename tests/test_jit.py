"""Compiled and plain kernels give bit-identical surveys (ins.jit)."""

import json
import os
import subprocess
import sys

from daq.cli import main


def test_plain_kernels_match_compiled_ones_bit_for_bit(capsys):
    argv = ["simulate", "--strategy", "stop-and-go", "--interval", "50", "--seed", "5", "--json"]
    assert main(argv) == 0
    compiled = json.loads(capsys.readouterr().out)
    env = dict(os.environ, INSD_JIT="0")
    code = (
        "import sys; from daq.cli import main; from ins import jit; rc = main(sys.argv[1:]); "
        "assert jit.compiled() is False; sys.exit(rc)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env,
        timeout=300, check=True,
    )  # fmt: skip
    plain = json.loads(proc.stdout)
    assert "numba" not in proc.stderr
    for key in ("eps_h", "eps_v", "max_h", "end_estimate"):
        assert plain[key] == compiled[key], key
