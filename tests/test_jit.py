"""Compiled and plain kernels (ins.jit): the strap-down ones give bit-identical
surveys; the filter's, whose plain twins are numpy, agree to far below a millimetre
(rounding, carried through a survey's filter and smoother)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from daq.cli import main


def _plain(argv):
    env = dict(os.environ, INSD_JIT="0")
    code = (
        "import sys; from daq.cli import main; from ins import jit; rc = main(sys.argv[1:]); "
        "assert jit.compiled() is False; sys.exit(rc)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env,
        timeout=300, check=True,
    )  # fmt: skip
    assert "numba" not in proc.stderr
    return json.loads(proc.stdout)


def test_plain_kernels_match_compiled_ones_bit_for_bit(capsys):
    argv = ["simulate", "--strategy", "stop-and-go", "--interval", "50", "--seed", "5", "--json"]
    assert main(argv) == 0
    compiled = json.loads(capsys.readouterr().out)
    plain = _plain(argv)
    for key in ("eps_h", "eps_v", "max_h", "end_estimate"):
        assert plain[key] == compiled[key], key


@pytest.mark.parametrize("marks", ["button", "auto"])
def test_the_plain_filter_and_smoother_agree_with_the_compiled_ones(capsys, marks):
    argv = ["simulate", "--strategy", "smoother", "--interval", "30", "--seed", "6",
            "--marks", marks, "--json"]  # fmt: skip
    assert main(argv) == 0
    compiled = json.loads(capsys.readouterr().out)
    plain = _plain(argv)
    assert compiled["eps_h"] > 0.01  # a real error to agree on, not a zero
    for key in ("eps_h", "eps_v", "max_h"):
        assert plain[key] == pytest.approx(compiled[key], abs=1e-8), key  # 10 nm
    np.testing.assert_allclose(plain["end_estimate"], compiled["end_estimate"], atol=1e-8)


@pytest.mark.parametrize("compiled", [False, True])
def test_kernels_of_a_module_imported_after_the_choice_are_bound(compiled):
    # the daemon fixes the mode before it imports the navigator
    code = f"""
import numpy as np
from ins import jit
jit.resolve({compiled})
from ins.navigator import NavConfig, make_navigator
nav = make_navigator(NavConfig(strategy="smoother"))
t = np.arange(2000) / 500.0
s = np.zeros((2000, 7)); s[:, 0] = t; s[:, 3] = -9.8
nav.process(s)
print(float(np.abs(nav.position).max()))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout) < 1e-3  # at rest, aligned: it stays put


_BAD_INPUT = """
import json, sys
import numpy as np
from hal.sim import simulate
from ins.navigator import NavConfig, make_navigator
sim = simulate(interval=20.0, seed=3)
s = sim.samples.copy()
s[3000, 2] = np.nan          # a corrupt sample while aligning
s[9000:9003, 5] = np.inf      # and a few while moving
s[12000, 0] = s[11990, 0]     # a time stamp going backwards
nav = make_navigator(NavConfig(strategy="smoother"))
for kind, t in sim.marks:
    nav.mark(kind, t)
rng = np.random.default_rng(1)
i, flags, stat, valid = 0, 0, 0, 0
while i < len(s):
    n = int(rng.integers(1, 60))
    out = nav.process(s[i:i + n])
    flags += int((out.flags != 0).sum()); valid += int(out.valid.sum())
    i += n
print(json.dumps({"pos": nav.position.tolist(), "flags": flags, "valid": valid,
                  "segments": len(nav.pop_segments())}))
"""


def test_the_plain_filter_takes_bad_samples_and_any_batch_split_as_the_compiled_one():
    got = {}
    for mode in ("1", "0"):
        proc = subprocess.run([sys.executable, "-c", _BAD_INPUT], capture_output=True, text=True,
                              env=dict(os.environ, INSD_JIT=mode), timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        got[mode] = json.loads(proc.stdout)
    compiled, plain = got["1"], got["0"]
    assert compiled["flags"] == plain["flags"] >= 5  # the bad samples were flagged, alike
    assert compiled["valid"] == plain["valid"] and compiled["segments"] == plain["segments"]
    np.testing.assert_allclose(plain["pos"], compiled["pos"], atol=1e-8)


def test_a_boards_daemon_on_plain_kernels_never_loads_numba():
    # numba and its kernels cost ~115 MB: a board's daemon must not pay it by accident
    code = """
import sys
import numpy as np
from ins import jit
jit.resolve(False)
import daq.cmd_run, daq.daemon, daq.replay
from ins.navigator import NavConfig, make_navigator
s = np.zeros((2000, 7)); s[:, 0] = np.arange(2000) / 500.0; s[:, 3] = -9.8
make_navigator(NavConfig(strategy="smoother")).process(s)
print("numba" in sys.modules)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_the_plain_transitions_one_and_stacked_are_the_compiled_one():
    # the filter's twin (one epoch) and the RTS's (a block) are two forms of one matrix
    code = """
import json, numpy as np
from ins import jit
jit.resolve(%s)
from ins import eskf
from ins.earth import Earth
from ins.imunoise import ImuNoise
rng = np.random.default_rng(2)
nz = ImuNoise().vector()
out = []
trs = np.empty((5, eskf.TRC))
for k in range(5):
    c = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    f = rng.normal(size=3) + [0, 0, -9.8]
    phi, qd = np.empty((18, 18)), np.empty((18, 18))
    args = (c, f, Earth(0.6).params(), nz, 0.02, rng.uniform(), phi, qd, f[0])
    eskf.transition(*args)
    eskf.record_transition(c, f, args[2], 0.02, args[5], f[0], trs[k])
    out.append([phi.tolist(), qd.tolist()])
if not jit.compiled():
    p, q = eskf.transitions(trs, nz)
    out += [[p[k].tolist(), q[k].tolist()] for k in range(5)]
print(json.dumps(out))
"""
    got = {}
    for mode in ("True", "False"):
        proc = subprocess.run([sys.executable, "-c", code % mode], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        got[mode] = np.array(json.loads(proc.stdout))
    compiled, plain = got["True"], got["False"]
    assert plain.shape[0] == 2 * compiled.shape[0] and np.abs(compiled[:, 0]).max() > 0.9
    for part in (plain[:5], plain[5:]):  # the one-epoch twin, the stacked one
        np.testing.assert_allclose(part, compiled, rtol=1e-12, atol=1e-22)
