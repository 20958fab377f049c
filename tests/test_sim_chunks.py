"""The survey made chunk by chunk: the chunks put together are simulate()'s survey,
bit for bit, whatever the chunk length; the random streams and filters run on."""

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hal.sim import (
    Scenario,
    SensorModel,
    Vibration,
    simulate,
    simulate_chunks,
    simulate_scenario,
    simulate_scenario_chunks,
)
from hal.sim.route import Route
from hal.sim.sensors import PRESETS, sensor_model
from hal.sim.signal import AR1, LowPass, ar1, lowpass

from .test_imu import MEMS_TOML

ROOT = Path(__file__).resolve().parents[1]
SHORT = Route.from_dict(
    {
        "name": "short",
        "waypoint": [
            {"x": 0, "y": 0, "z": 0},
            {"x": 30, "y": 0, "z": 0.5},
            {"x": 45, "y": 20, "z": 1},
        ],
    }
)


def _together(chunks):
    """The chunks' arrays concatenated, and their starts."""
    cs = list(chunks)
    starts = [c.start for c in cs]
    out = {
        "samples": np.concatenate([c.samples for c in cs]),
        "vibration": np.concatenate([c.vibration for c in cs]),
    }
    for k in vars(cs[0].truth):
        out[f"truth.{k}"] = np.concatenate([getattr(c.truth, k) for c in cs])
    sat = {s: sum(c.saturated[s] for c in cs) for s in ("accel", "gyro")}
    return out, starts, sat


def _assert_same_survey(kw, chunk_sizes):
    whole = simulate(**kw)
    n = len(whole.samples)
    ref = {
        "samples": whole.samples,
        "vibration": whole.vibration,
        **{f"truth.{k}": v for k, v in vars(whole.truth).items()},
    }
    for chunk in chunk_sizes:
        chunk = n - 1 if chunk == "n-1" else chunk  # the last chunk one sample
        sim = simulate_chunks(**kw, chunk=chunk)
        assert sim.n == n and len(sim) == -(-n // chunk)
        got, starts, sat = _together(sim)
        assert starts == list(range(0, n, chunk))
        for k, v in ref.items():
            assert got[k].dtype == v.dtype and np.array_equal(got[k], v), (kw, chunk, k)
        for s in ("accel", "gyro"):
            np.testing.assert_array_equal(sat[s], whole.saturated[s])
            np.testing.assert_array_equal(sim.saturated[s], whole.saturated[s])
        assert sim.marks == whole.marks and sim.rate == whole.rate
        for a, b in ((sim.accel, whole.accel), (sim.gyro, whole.gyro)):
            assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in vars(a))
    return whole


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    p = tmp_path_factory.mktemp("imu") / "box.toml"
    p.write_text(MEMS_TOML)  # per-axis correlation times, random walks, a 50 Hz filter
    return str(p)


CASES = {
    "default": {},
    "seed 7, vibration gyro, mems accel": dict(seed=7, gyro="vibration", accel="mems"),
    "no vibration, fog": dict(vibration=False, seed=2),
    "tactical, drawn": dict(gyro="tactical", accel="tactical", residuals="drawn", seed=5),
    "mems, drawn, 200 Hz": dict(gyro="mems", accel="mems", residuals="drawn", rate=200.0),
    "perfect sensors, the road only": dict(gyro="perfect", accel="perfect", seed=3),
    "nonstop": dict(interval=None, seed=9),
}


@pytest.mark.parametrize("kw", CASES.values(), ids=CASES.keys())
def test_the_chunks_together_are_the_whole_survey(kw):
    _assert_same_survey({"route": SHORT, **kw}, [1000, 4097, 65536, "n-1"])


def test_an_imu_file_and_the_paper_route_in_chunks(box):
    _assert_same_survey(dict(gyro=box, accel=box, seed=4), [4097, 65536])
    _assert_same_survey(
        dict(gyro=box, accel=box, seed=4, residuals="drawn", vibration=False), [65536]
    )


def test_saturation_counts_add_up_over_the_chunks():
    # a z accelerometer clipping at 1 g: gravity plus the road's jitter crosses it often
    clip = SensorModel(name="clip", range=9.80665, noise_density=1e-3)
    whole = _assert_same_survey(dict(route=SHORT, accel=clip), [1000, 4097])
    assert 0 < whole.saturated["accel"][2] < len(whole.samples)


def test_a_scenario_in_chunks():
    sc = Scenario(seed=6, interval=20.0, gyro="mems")
    whole = simulate_scenario(sc)
    sim = simulate_scenario_chunks(sc, chunk=7000)
    assert np.array_equal(np.concatenate([c.samples for c in sim]), whole.samples)
    assert sim.gyro.name == "mems" and sim.marks == whole.marks


def test_known_before_the_first_chunk_and_made_afresh_each_time():
    sim = simulate_chunks(route=SHORT, chunk=5000, seed=11)
    assert sim.marks == sim.profile.marks and sim.marks[0] == ("go", 10.0)
    assert sim.duration == pytest.approx(sim.profile.duration, abs=1 / sim.rate)
    assert sim.accel.name == "ja5v" and sim.gyro.name == "fog"
    first = [c.samples for c in sim]
    assert [len(s) for s in first[:-1]] == [5000] * (len(sim) - 1)
    again = [c.samples for c in sim]
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    with pytest.raises(ValueError, match="chunk"):
        simulate_chunks(route=SHORT, chunk=0)


@pytest.mark.parametrize("kind, name", [(k, n) for k, ps in PRESETS.items() for n in ps])
def test_a_sensor_in_pieces_is_the_sensor_at_once(kind, name):
    rng = np.random.default_rng(3)
    x = rng.standard_normal((6000, 3)) * (3.0 if kind == "accel" else 0.3)
    v = rng.standard_normal((6000, 3)) * 0.1
    f = rng.standard_normal((6000, 3)) * 3.0  # the specific force on a g-sensitive gyro
    cuts = [0, 1, 2, 3, 500, 501, 4097, 5999, 6000]  # lone samples go through BLAS apart
    # unquantised too: the ADC's step would hide a last-bit difference; and warming up
    base = sensor_model(name, kind)
    for m in (base, base.without("resolution"), replace(base, warm_up=5.0, warm_up_tau=3.0)):
        y, sat = m.apply(x, 500.0, seed=8, stream=1, vibration=v, force=f)
        st = m.stream(500.0, seed=8, stream=1)
        got = np.concatenate(
            [st(x[a:b], v[a:b], f[a:b])[0] for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        )
        assert np.array_equal(got, y), m.name
        np.testing.assert_array_equal(st.saturated, sat)


def test_the_road_in_pieces_is_the_road_at_once():
    vib, rate = Vibration(), 500.0
    speed = np.concatenate([np.zeros(3000), np.full(70000, 1.4), np.zeros(2000)])
    f, w = vib.generate(speed, rate, seed=5)
    road = vib.stream(rate, seed=5)
    cuts = [0, 1, 2, 1000, 28673, 28674, 60000, len(speed)]  # across the FFT blocks
    parts = [road(speed[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    assert np.array_equal(np.concatenate([p[0] for p in parts]), f)
    assert np.array_equal(np.concatenate([p[1] for p in parts]), w)
    assert np.all(f[speed == 0] == 0) and np.all(w[speed == 0] == 0)


def test_the_road_is_band_limited_with_the_rms_asked_for():
    vib, rate, n = Vibration(), 500.0, 1 << 19
    f, w = vib.generate(np.full(n, vib.ref_speed), rate, seed=2)
    x = np.column_stack([f, w])
    rms = np.concatenate([vib.accel_rms, vib.gyro_rms])
    np.testing.assert_allclose(x.std(axis=0) / rms, 1.0, atol=0.02)
    p = (np.abs(np.fft.rfft(x / rms, axis=0)) ** 2).sum(axis=1)
    fr = np.fft.rfftfreq(n, 1 / rate)
    inside = (fr > 3.5) & (fr < 39.5)
    assert p[(fr < 2.5) | (fr > 41.0)].sum() < 1e-5 * p.sum()  # nothing outside
    lo, hi = p[inside & (fr < 20)].mean(), p[inside & (fr > 20)].mean()
    assert abs(lo / hi - 1.0) < 0.02  # flat inside


def test_the_filters_in_pieces_are_the_filters_at_once():
    x = np.random.default_rng(1).standard_normal((5000, 3))
    cuts = [0, 1, 2, 777, 4096, 4999, 5000]
    lp, ar = LowPass(0.9, 0.95), AR1(0.999)
    y = np.concatenate([lp(x[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
    b = np.concatenate([ar(x[a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
    assert np.array_equal(y, lowpass(x, 0.9, 0.95)) and np.array_equal(b, ar1(x, 0.999))
    assert lp(np.empty((0, 3))).shape == (0, 3)


_PIECES = """
import json, sys
import numpy as np
from hal.sim.signal import AR1, LowPass
x = np.random.default_rng(2).standard_normal((3000, 3))
lp, ar = LowPass(0.8, 0.9), AR1(0.99)
out = [np.concatenate([f(x[a:b]) for a, b in ((0, 1), (1, 1234), (1234, 3000))])
       for f in (lp, ar)]
print(json.dumps([o.tobytes().hex() for o in out]))
"""


def test_the_filters_in_pieces_compiled_and_by_python_alike():
    def run(pure):
        env = dict(os.environ, PYTHONPATH=str(ROOT), INSD_PURE="1" if pure else "0")
        proc = subprocess.run(
            [sys.executable, "-c", _PIECES],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    assert run(False) == run(True)
