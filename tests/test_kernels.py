"""The compiled loops (ins.kernels): built in this install, the same bits as their
source run by Python, never stale, and no compiler in the daemon."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ins import kernels

ROOT = Path(__file__).resolve().parents[1]

# a short survey (two segments) with corrupt samples, navigated in random batches
_SURVEY = """
import json, sys
import numpy as np
from hal.sim import simulate
from hal.sim.route import Route
from ins.config import NavConfig
from ins.navigator import make_navigator
from hal.sim.sensors import imu_spec
route = Route.from_dict({"name": "short", "waypoint": [{"x": 0, "y": 0, "z": 0},
                          {"x": 8, "y": 4, "z": 0.3}]})
strategy = sys.argv[1]
sim = simulate(route=route, interval=4.5, stay=2.0, align=3.0, final_stay=2.0, seed=3)
s = sim.samples.copy()
s[700, 2] = np.nan             # a corrupt sample while aligning
s[2500:2503, 5] = np.inf       # and a few while moving
s[4000, 0] = s[3990, 0]        # a time stamp going backwards
cfg = NavConfig(strategy=strategy, imu=imu_spec(sim.accel, sim.gyro))
nav = make_navigator(cfg, sim.earth)
for kind, t in sim.marks:
    nav.mark(kind, t)
rng = np.random.default_rng(1)
i, pos, flags = 0, [], 0
while i < len(s):
    n = int(rng.integers(1, 400))
    out = nav.process(s[i:i + n])
    pos.append(out.pos.copy()); flags += int((out.flags != 0).sum())
    i += n
if hasattr(nav, "finish"):
    nav.finish()
segs = nav.pop_segments()
print(json.dumps({"pos": np.concatenate(pos).tobytes().hex(), "flags": flags,
                  "segs": [seg.pos.tobytes().hex() for seg in segs],
                  "samples": int(len(s))}))
"""


def _source(name):
    """A module of ``kernels.MODULES`` run from its source, beside the compiled one."""
    import importlib.util

    path = ROOT / (name.replace(".", "/") + ".py")
    # a module of the same package (its relative imports resolve), under a name of its own
    pkg, _, mod = name.rpartition(".")
    spec = importlib.util.spec_from_file_location(f"{pkg}._{mod}_source", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _survey(strategy, pure):
    env = dict(os.environ, PYTHONPATH=str(ROOT), INSD_PURE="1" if pure else "0")
    proc = subprocess.run(
        [sys.executable, "-c", _SURVEY, strategy],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_the_loops_are_compiled_in_this_install():
    # CI installs with a C compiler at hand: a build that failed would run the source
    # silently tens of times slower
    assert kernels.compiled() == {m: True for m in kernels.MODULES}


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother"])
def test_the_source_run_by_python_gives_the_compiled_loops_bits(strategy):
    compiled, source = _survey(strategy, False), _survey(strategy, True)
    assert compiled["flags"] == source["flags"] >= 5  # the bad samples were flagged, alike
    assert len(compiled["segs"]) >= 2
    assert compiled == source


def test_a_compiled_module_older_than_its_source_is_not_used(tmp_path):
    # an edit not rebuilt: the sources run, with a warning, never stale C
    for pkg in ("ins", "hal"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg)
    shutil.copy(ROOT / "setup.py", tmp_path)  # a source tree
    (tmp_path / "ins" / "strapdown.py").touch()
    code = "import warnings; warnings.simplefilter('error'); import ins.strapdown"
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode != 0 and "older than strapdown.py" in proc.stderr
    code = "import ins.strapdown as s, ins.eskf as e; print(s.__file__, e.__file__)"
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    ).stdout.split()
    assert out[0].endswith("strapdown.py") and out[1].endswith("eskf.py")  # all, or none


def test_an_installed_package_runs_compiled_whatever_its_files_times(tmp_path):
    # pip unpacks a wheel's files in its own order, each with the time it was written:
    # a source a moment newer than its extension is no edit there (the trailer's install,
    # docs/daemon.md, ran every loop as Python before this)
    site = tmp_path / "site-packages"
    for pkg in ("ins", "hal"):
        shutil.copytree(ROOT / pkg, site / pkg, ignore=shutil.ignore_patterns("*.c"))
    for name in kernels.MODULES:
        (site / (name.replace(".", "/") + ".py")).touch()
    code = (
        "import warnings; warnings.simplefilter('error'); from ins import kernels; "
        "print(all(kernels.compiled().values()))"
    )
    env = dict(os.environ, PYTHONPATH=str(site))
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


def test_the_daemon_loads_no_compiler():
    # numba and LLVM took a small board about 120 MB: nothing of the kind is loaded now
    code = """
import sys
import numpy as np
import daq.cli.run, daq.daemon.service, daq.post.playback
from ins.config import NavConfig
from ins.navigator import make_navigator
s = np.zeros((2000, 7)); s[:, 0] = np.arange(2000) / 500.0; s[:, 3] = 9.8
make_navigator(NavConfig(strategy="smoother")).process(s)
print(sorted(m for m in ("numba", "llvmlite", "Cython") if m in sys.modules))
"""
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_a_client_imports_neither_the_navigation_nor_numpy():
    # an app subscribing to the stream needs zmq, nothing of the daemon's
    code = (
        "import sys; from daq.client import subscribe, Control; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('ins', 'hal', 'numpy', 'numba', 'pydantic', 'matplotlib')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        check=True,
    ).stdout.strip()
    assert out == "[]"


def test_the_daemon_imports_no_study_and_no_plotting():
    code = (
        "import sys; import daq.daemon.service, daq.cli.run, daq.post.playback; "
        "print(sorted(m for m in sys.modules if m.startswith(('daq.study', 'matplotlib'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        check=True,
    ).stdout.strip()
    assert out == "[]"


def test_the_wire_scan_gives_its_sources_frames_on_a_damaged_stream():
    """hal.wire compiled and its source run by Python: the same frames, counts and
    leftovers on a stream with garbage, flipped bits, dropped bytes and a counter jump."""
    import numpy as np

    from hal import wire
    from hal.protocol_binary import encode_frames, frame_length

    source = _source("hal.wire")
    assert wire.__file__ != source.__file__  # compiled here (the test above)
    rng = np.random.default_rng(7)
    n = 400
    counter = np.r_[np.arange(200) + (1 << 32) - 100, np.arange(200) + 5000]
    counts = rng.integers(-(1 << 23), 1 << 23, (n, 6))
    counts[:6] = [-(1 << 23), (1 << 23) - 1, -1, 0, 1, 2]
    data = bytearray(encode_frames(counter, rng.integers(0, 1 << 16, n), counts))
    for at in rng.integers(0, len(data), 40):  # bit flips
        data[at] ^= 1 << int(rng.integers(0, 8))
    for at in sorted(rng.integers(0, len(data), 10), reverse=True):  # drops, garbage
        del data[at]
        data[at:at] = bytes(rng.integers(0, 256, int(rng.integers(0, 5)), dtype=np.uint8))
    outs = []
    for mod in (wire, source):
        cap = len(data) // frame_length(6) + 1
        raw, din = np.zeros(cap, np.uint32), np.zeros(cap, np.uint16)
        cnt = np.zeros((cap, 6), np.int32)
        res = mod.scan(data, data, len(data) - 7, 6, raw, din, cnt)  # a partial frame left
        outs.append((res, raw.tobytes(), din.tobytes(), cnt.tobytes()))
    assert outs[0] == outs[1]
    k, used, bad, crcerr, steady = outs[0][0]
    assert 300 < k < n and crcerr > 0 and bad > 0 and steady == 0
    assert used < len(data) - 7


def test_the_geodetic_loop_gives_its_sources_bits_and_nan_where_it_has_no_value():
    """ins.geodetic compiled and its source run by Python: the same bits on points from
    a mine to orbit, the poles and the antimeridian; NaN (not an exception, not a
    number) for NaN and infinite input and near the Earth's centre."""
    import numpy as np

    from ins import geodetic

    source = _source("ins.geodetic")
    assert geodetic.__file__ != source.__file__
    rng = np.random.default_rng(11)
    ecef = rng.normal(0.0, 1.0, (5000, 3))
    ecef *= (6.4e6 + rng.uniform(-3e3, 4e7, (5000, 1))) / np.linalg.norm(ecef, axis=1)[:, None]
    ecef[:8] = [
        [0, 0, 6.36e6],
        [0, 0, -6.36e6],
        [-6.378e6, 0.0, 0.0],
        [-6.378e6, -1e-9, 0.0],
        [np.nan, 0, 0],
        [np.inf, 0, 0],
        [0, 0, 0],
        [1e4, 2e4, -3e4],
    ]
    xyz = rng.normal(0.0, 1.0, (5000, 3)) * 10.0 ** rng.uniform(-3, 4.5, (5000, 1))
    outs = []
    for mod in (geodetic, source):
        a = np.empty_like(ecef)
        mod.ecef_to_geodetic(ecef, a)
        plane = mod.TangentPlane(0.1, 0.99, 0.8, 0.6, -0.5, 0.86, -3.9e6, 3.3e6, 3.7e6)
        b = np.empty_like(xyz)
        plane.arrays(xyz, b)
        c = np.array([plane.point(*r) for r in xyz[:50].tolist()])
        assert np.array_equal(c, b[:50])  # a point has the bits it has in an array
        outs.append((a.tobytes(), b.tobytes()))
    assert outs[0] == outs[1]
    assert np.all(np.isnan(a[4:7])) and np.all(np.isnan(a[7]))  # NaN, inf, the centre
    assert a[0, 0] == 90.0 and a[1, 0] == -90.0 and a[2, 1] == a[3, 1] == -180.0
    assert np.all(np.isfinite(a[np.r_[0:4, 8:5000]]))
    assert np.all((a[:, 1] >= -180.0) & (a[:, 1] < 180.0) | np.isnan(a[:, 1]))


def test_the_calibration_loop_gives_its_sources_bits_whatever_the_batch():
    """hal.affine compiled and its source run by Python: the same bits, whatever the
    rows are cut into, and the calibration's model as numpy's products give it."""
    import numpy as np

    from hal import affine
    from hal.calibration import Calibration

    source = _source("hal.affine")
    assert affine.__file__ != source.__file__
    cal = Calibration()
    rng = np.random.default_rng(5)
    counts = rng.integers(-(1 << 23), 1 << 23, (600, 8)).astype(np.int32)
    counts[:2] = [[-(1 << 23)] * 8, [(1 << 23) - 1] * 8]
    whole = cal.apply(counts)
    pieces = np.empty((600, 9))
    i = 0
    while i < 600:  # cut at random, written from column 2 as the pipeline does from 1
        j = min(600, i + int(rng.integers(1, 40)))
        cal.apply_into(counts[i:j], pieces[i:j], 2)
        i = j
    assert whole.tobytes() == np.ascontiguousarray(pieces[:, 2:8]).tobytes()
    src = np.empty((600, 6))
    source.triads(counts, cal._chans, cal._G, cal._h, src, 0)
    assert src.tobytes() == whole.tobytes()
    # the model, by numpy's matrix product
    for k, (ch, G, h) in enumerate(zip(cal._chans, cal._G, cal._h, strict=True)):
        want = counts[:, ch].astype(np.float64) @ G.T + h
        np.testing.assert_allclose(whole[:, 3 * k : 3 * k + 3], want, rtol=1e-14, atol=1e-12)


def test_the_quaternion_loops_give_their_sources_bits_and_numpys():
    """ins.strapdown's quaternion product and matrix, the one formula of each in ins/ (the
    kernel's step, the filter's, ins.attitude's over arrays), compiled and run by Python:
    the same bits, which numpy's elementwise arithmetic of the formulas gives too."""
    import numpy as np

    from ins import strapdown

    source = _source("ins.strapdown")
    assert strapdown.__file__ != source.__file__
    rng = np.random.default_rng(13)
    a, b = rng.normal(size=(500, 4)), rng.normal(size=(500, 4))
    a[:4] = [[1.0, 0, 0, 0], [np.nan, 0, 0, 1], [1e200, -1e-200, 3, 0], [0.0, -0.0, np.inf, 1]]
    # the rows of inf and nan make nan, as they must (numpy's scalars would say so)
    with np.errstate(invalid="ignore", over="ignore"):
        _quaternions_alike(source, a, b)


def _quaternions_alike(source, a, b):
    import numpy as np

    from ins import attitude, strapdown

    outs = []
    for mod in (strapdown, source):
        c, p = np.empty((500, 3, 3)), np.empty((500, 4))
        mod.quat_matrices(a, c)
        mod.quat_products(a, b, p)
        outs.append((c.tobytes(), p.tobytes()))
        with pytest.raises(ValueError):
            mod.quat_matrices(a, np.empty((499, 3, 3)))
        with pytest.raises(ValueError):
            mod.quat_products(a, b[:3], p)
    assert outs[0] == outs[1]
    w, x, y, z = a.T
    c = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        -1,
    )
    bw, bx, by, bz = b.T
    p = np.stack(
        [
            w * bw - x * bx - y * by - z * bz,
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw,
        ],
        -1,
    )
    assert (c.tobytes(), p.tobytes()) == outs[0]
    # ins.attitude's faces over any stack, broadcast
    assert attitude.dcm_from_quat(a.reshape(5, 100, 4)).tobytes() == c.tobytes()
    assert attitude.dcm_from_quat(a[7]).shape == (3, 3)
    assert attitude.quat_mul(a, b).tobytes() == p.tobytes()
    assert (
        attitude.quat_mul(a[0], b[:2]).tobytes()
        == p[:1].tobytes() + attitude.quat_mul(a[0], b[1]).tobytes()
    )
