"""The IMU description (ins.imu, docs/imu.md): the schema, what the filter and the
detector derive from it, the simulator drawing from it, and where it is configured
(--imu, --gyro/--accel FILE, [navigation.imu], old snapshots upgraded)."""

import gzip
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from daq.cli import main
from daq.config import ConfigError, load_config, parse_config, upgrade
from hal.imufile import load_spec, resolve_imu
from hal.sim.sensors import ACCEL_PRESETS, GYRO_PRESETS, SensorModel
from ins.config import NavConfig
from ins.imu import DYNAMIC_TAU, ImuSpec, SensorSpec
from ins.imupresets import ACCELEROMETERS, GYROS, PAPER_IMU, preset_spec

DATA = Path(__file__).parent / "data"

MEMS_TOML = """\
[imu]
name = "box-17"
rate_hz = 200.0
[imu.accel]
noise_density = 1.8e-3
bias_instability = [3e-4, 3e-4, 4e-4]
bias_tau = 100.0
rate_random_walk = 1e-5
turn_on_bias = 0.3
scale_factor = 5e-3
misalignment = 1e-3
range = 156.9
resolution = 4.8e-3
bandwidth = 50.0
[imu.gyro]
noise_density = 1.2e-4
bias_instability = 2.4e-5
bias_tau = [90.0, 100.0, 110.0]
rate_random_walk = 4e-7
turn_on_bias = 1e-2
range = 34.9
bandwidth = 75.0
"""


@pytest.fixture
def box(tmp_path):
    p = tmp_path / "box.toml"
    p.write_text(MEMS_TOML)
    return p


def test_the_default_is_the_paper_instrument_the_presets_describe():
    assert NavConfig().imu == PAPER_IMU == preset_spec("ja5v", "fog")
    # every preset is a description (ins.imupresets) and the simulator's model of one
    # unit of it: the model's class is the description, to the bit
    for presets, models in ((ACCELEROMETERS, ACCEL_PRESETS), (GYROS, GYRO_PRESETS)):
        assert presets.keys() == models.keys()
        for name, make in models.items():
            m = make()
            s = m.spec()
            assert s == presets[name].spec, name
            assert s.noise_density == tuple(m.noise_density)
            assert s.turn_on_bias == (float(np.abs(m.bias).max()),) * 3, name
            assert s.range == (None if m.range is None else (m.range,) * 3)
            assert np.array_equal(m.bias, presets[name].bias)


def test_a_number_or_three_per_axis_and_the_errors_name_the_field(box):
    spec = load_spec(box)
    assert spec.accel.noise_density == (1.8e-3,) * 3
    assert spec.accel.bias_instability == (3e-4, 3e-4, 4e-4)
    assert spec.gyro.bias_tau == (90.0, 100.0, 110.0)
    bad = {"accel": {"noise_density": [1e-3, 2e-3]}, "gyro": {"noise_density": 1e-4}}
    with pytest.raises(ValidationError, match="accel.noise_density") as e:
        ImuSpec.model_validate(bad)
    assert "a number or a list of 3" in str(e.value)
    with pytest.raises(ValidationError, match="bias_tau: required with a bias_instability"):
        SensorSpec(noise_density=1e-3, bias_instability=1e-4)
    with pytest.raises(ValidationError, match="must be >= 0"):
        SensorSpec(noise_density=-1e-3)
    with pytest.raises(ValidationError, match="extra_forbidden|Extra inputs"):
        SensorSpec(noise_density=1e-3, noise=1.0)


def test_the_filter_and_detector_figures_are_derived_once():
    g = SensorSpec(
        noise_density=1e-4,
        bias_instability=2e-5,
        bias_tau=50.0,
        rate_random_walk=3e-6,
        bandwidth=40.0,
    )
    a = SensorSpec(noise_density=2e-3)  # no output filter: the rate's whole band
    imu = ImuSpec(accel=a, gyro=g)
    v = imu.vector()
    assert v[3] == pytest.approx(1e-8)  # gyro density^2
    assert v[9] == pytest.approx(2 * (2e-5) ** 2 / 50.0 + (3e-6) ** 2)  # GM + RRW
    sa, sg = imu.sample_sigma(200.0)
    assert sg == pytest.approx(1e-4 * math.sqrt(math.pi * 40.0))
    assert sa == pytest.approx(2e-3 * math.sqrt(200.0))  # N / sqrt(dt)
    # the screen's bounds: the range with its margin, or absurd values only
    lim = load_spec_text(MEMS_TOML).limits()
    assert lim[0] == pytest.approx(156.9 * 1.05) and lim[3] == pytest.approx(34.9 * 1.05)
    assert imu.limits()[0] == 1e4


def load_spec_text(text):
    import tomllib

    return ImuSpec.model_validate(tomllib.loads(text)["imu"])


def test_the_simulator_draws_an_instrument_from_a_description(box):
    spec = load_spec(box)
    models = [SensorModel.from_spec(spec.accel, seed=s, stream=0) for s in range(200)]
    biases = np.array([m.bias for m in models])
    assert biases.std() == pytest.approx(0.3, rel=0.1)  # turn-on 1-sigma
    assert np.all(np.abs([m.scale_factor for m in models]) <= 5e-3)
    assert np.all(np.abs([m.misalignment for m in models]) <= 1e-3)
    assert np.array_equal(models[3].bias, SensorModel.from_spec(spec.accel, 3, 0).bias)
    gyro = SensorModel.from_spec(spec.gyro, seed=1, stream=1)
    # the noise it makes is the described one: white noise through its filter, the
    # wander with its per-axis correlation times
    rate, n = 200.0, 200_000
    y, _ = gyro.without("bias", "scale_factor", "misalignment", "bias_gm", "bias_rw").apply(
        np.zeros((n, 3)), rate, seed=2
    )
    assert y.std() == pytest.approx(1.2e-4 * math.sqrt(math.pi * 75.0), rel=0.05)
    assert gyro.spec().bias_tau == (90.0, 100.0, 110.0)
    wander, _ = gyro.only("bias_gm").apply(np.zeros((n, 3)), rate, seed=2)
    assert wander.std() == pytest.approx(2.4e-5, rel=0.5)


def test_simulate_takes_a_sensor_file_and_the_navigator_is_told_its_class(box, capsys):
    assert (
        main(
            [
                "simulate",
                "--route",
                "paper",
                "--interval",
                "30",
                "--gyro",
                str(box),
                "--accel",
                str(box),
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["segments"] == 6 and math.isfinite(out["eps_h"])
    bad = box.with_name("bad.toml")
    bad.write_text("[imu.gyro]\nnoise_density = 'loud'\n")
    with pytest.raises(SystemExit):
        main(["simulate", "--gyro", str(bad)])
    err = capsys.readouterr().err
    assert "argument --gyro" in err and "imu.gyro.noise_density" in err, err


def test_imu_flag_on_replay_and_run_and_in_the_daemon_config(box, tmp_path, capsys):
    csv = tmp_path / "run.csv"
    assert main(["simulate", "--interval", "30", "--json", "--out", str(csv)]) == 0
    capsys.readouterr()
    assert main(["replay", str(csv), "--json"]) == 0
    paper = json.loads(capsys.readouterr().out)
    assert main(["replay", str(csv), "--json", "--imu", "mems"]) == 0
    mems = json.loads(capsys.readouterr().out)
    assert mems["eps_h"] != paper["eps_h"]  # told another instrument, it filters otherwise
    with pytest.raises(SystemExit):
        main(["replay", str(csv), "--imu", "banana"])
    assert "argument --imu: 'banana' is not an IMU .toml file" in capsys.readouterr().err
    assert main(["run", "--imu", str(box), "--print-config", "--check"]) == 0
    nav = json.loads(capsys.readouterr().out)["navigation"]
    assert nav["imu"]["name"] == "box-17" and nav["imu"]["gyro"]["bias_tau"] == [90, 100, 110]
    # [navigation.imu]: a table, or a name (a file beside the config, or presets)
    cfg = tmp_path / "insd.toml"
    shutil.copy(box, tmp_path / "imus.toml")
    cfg.write_text('[navigation]\nimu = "imus.toml"\n')
    assert load_config(cfg).navigation.imu.name == "box-17"
    assert parse_config({"navigation": {"imu": "tactical"}}).navigation.imu == resolve_imu(
        "tactical+tactical"
    )
    with pytest.raises(ConfigError, match="navigation.imu.gyro.noise_density"):
        parse_config(
            {
                "navigation": {
                    "imu": {"accel": {"noise_density": 1e-3}, "gyro": {"noise_density": "x"}}
                }
            }
        )
    with pytest.raises(ConfigError, match="noise: replaced by imu"):
        parse_config({"navigation": {"strategy": "smoother", "noise": 1}})


def test_an_old_noise_snapshot_upgrades_to_the_same_filter():
    old = json.loads((DATA / "recording-0.1" / "config.json").read_text())["daemon"]
    noise = old["navigation"]["noise"]
    imu = parse_config(upgrade(old)).navigation.imu
    # ImuNoise's vector and priors, to the bit (its own formulas, written out)
    dens_a, dens_g = np.array(noise["accel_density"]), np.array(noise["gyro_density"])
    # the dynamic error's (ImuSpec.dynamic_var): a column's scale and two misalignments
    sf, mis = noise["accel_scale"] * math.sqrt(3.0), noise["accel_misalignment"] * math.sqrt(3.0)
    dyn = (sf**2 + 2.0 * mis**2) / 3.0 * DYNAMIC_TAU
    vec = np.concatenate(
        [
            dens_a**2,
            dens_g**2,
            2.0 * np.square(noise["accel_instability"]) / noise["accel_tau"],
            2.0 * np.square(noise["gyro_instability"]) / noise["gyro_tau"],
            [1.0 / noise["accel_tau"], 1.0 / noise["gyro_tau"]],
            [dyn] * 3,
        ]
    )
    np.testing.assert_allclose(imu.vector(), vec, rtol=1e-12, atol=0)
    assert imu.residual_sigma() == (noise["accel_scale"], noise["accel_misalignment"])
    assert imu.accel.range is None  # the old navigator screened no range


def test_an_old_noise_snapshot_leaving_out_a_default_takes_the_papers():
    """ImuNoise's defaults were the paper's instrument: a snapshot written without them
    filters as that instrument does, to the bit."""
    old = {"navigation": {"noise": {"gyro_tau": 50.0}}}
    imu = parse_config(upgrade(old)).navigation.imu
    paper = PAPER_IMU.model_copy(
        update={"gyro": PAPER_IMU.gyro.model_copy(update={"bias_tau": (50.0,) * 3})}
    )
    assert np.array_equal(imu.vector(), paper.vector())
    for a, b in zip(imu.turn_on_sigma(), paper.turn_on_sigma(), strict=True):
        assert np.array_equal(a, b)
    assert imu.residual_sigma() == paper.residual_sigma()
    assert imu.sample_sigma(500.0) == paper.sample_sigma(500.0)


def test_a_recording_of_insd_0_1_replays_byte_for_byte(tmp_path):
    """A survey recorded by the daemon before the IMU description (its snapshot has
    navigation.noise, epoch_samples, detector_window): replayed today, its messages are
    those that version published, one for one, the navigation within a millimetre of
    it (today's filter takes the calibration residuals as dynamic noise too: its bits
    moved by less than that)."""
    from daq.post.playback import replay_messages

    src = DATA / "recording-0.1"
    rec = tmp_path / "survey"
    rec.mkdir()
    for name in ("config.json", "meta.json"):
        shutil.copy(src / name, rec / name)
    with gzip.open(src / "stream.rec.gz", "rb") as f:
        (rec / "stream.rec").write_bytes(f.read())
    expected = json.loads((src / "expected.json").read_text())
    msgs = list(replay_messages(rec, ("pos", "seg", "event")))
    counts: dict = {}
    for t, _ in msgs:
        counts[t] = counts.get(t, 0) + 1
    assert counts == expected["counts"]

    def close(got, want):
        if isinstance(want, float | int) and not isinstance(want, bool):
            return abs(got - want) <= 1e-3
        if isinstance(want, list):
            return len(got) == len(want) and all(map(close, got, want))
        return got == want

    segs = [json.loads(m) for t, m in msgs if t == "seg"]
    for got, want in zip(segs, expected["seg"], strict=True):
        assert all(close(got[k], v) for k, v in want.items()), (got, want)
    # (insd.pos/2 added the UTC and WGS84 fields and computes utc anew: the positions,
    # velocities, attitude and flags are what that version published)
    last = [json.loads(m) for t, m in msgs if t == "pos"][-1]
    want = {k: v for k, v in expected["last_pos"].items() if k not in ("schema", "utc")}
    assert all(close(last[k], v) for k, v in want.items()), (last, want)


def standstill(rate=100.0, minutes=10.0, seed=1):
    """A box standing still, mems presets: (n, 7) samples."""
    from hal.sim.sensors import mems_accel, mems_gyro
    from ins.earth import G0

    n = int(minutes * 60 * rate)
    f = np.zeros((n, 3))
    f[:, 2] = G0
    acc, _ = mems_accel().apply(f, rate, seed=seed, stream=0)
    gyr, _ = mems_gyro().apply(np.zeros((n, 3)), rate, seed=seed, stream=1)
    return np.column_stack([np.arange(n) / rate, acc, gyr])


def test_calibrate_noise_writes_the_imu_toml_and_the_plot_from_a_csv(tmp_path, capsys):
    from daq.record.tables import SAMPLE_COLUMNS, write_table

    s = standstill()
    csv = tmp_path / "still.csv"
    write_table(csv, {c: s[:, i] for i, c in enumerate(SAMPLE_COLUMNS)})
    toml, png = tmp_path / "box.toml", tmp_path / "allan.png"
    assert (
        main(
            ["calibrate", "noise", str(csv), "-o", str(toml), "--plot", str(png), "--base", "mems"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "ARW" in out and f"wrote {toml}" in out
    spec = load_spec(toml)  # what it writes is an IMU description the navigator takes
    assert spec.name == "still"
    # the white noise measured: the preset's 0.007 deg/s/sqrt(Hz), raised by the band
    # above Nyquist folding back (the point-sampled 75 Hz filter at 100 Hz: the factor
    # of hal.sim.sensors' note, 1.56 here)
    fc, dt = 75.0, 1 / 100.0
    a = math.exp(-2 * math.pi * fc * dt)
    fold = math.sqrt(math.pi * fc * dt * (1 + a) / (1 - a))
    assert spec.gyro.noise_density[0] == pytest.approx(0.007 * math.pi / 180 * fold, rel=0.05)
    assert spec.gyro.range == preset_spec("mems", "mems").gyro.range  # from the base
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["replay", str(csv), "--imu", str(toml), "--align-seconds", "5", "--json"]) == 0


def test_calibrate_noise_reads_a_recording_directory(tmp_path, capsys):
    from daq.record.recorder import Recorder
    from hal.calibration import Calibration
    from hal.frames import FrameBlock

    rate = 100.0
    s = standstill(rate, minutes=4.0, seed=2)
    cal = Calibration()
    counts = cal.to_counts(s[:, 1:])
    rec = Recorder(
        tmp_path / "still",
        {"survey": "still", "rate_hz": rate},
        {
            "daemon": {"source": {"rate_hz": rate}},
            "calibration": cal.config.model_dump(mode="json"),
        },
        unique=False,
    )
    n = len(s)
    for a in range(0, n, 1000):
        b = min(a + 1000, n)
        rec.frames_block(
            FrameBlock(
                np.arange(a, b, dtype=np.int64),
                np.arange(a, b) / rate,
                counts[a:b],
                np.zeros(b - a, np.uint16),
            )
        )
    rec.close()
    got = noisecal_load(tmp_path / "still")
    assert got.shape == s.shape and np.allclose(got[:, 0], s[:, 0])
    assert np.allclose(got[:, 1:], s[:, 1:], atol=2 * float(cal.resolution().max()))
    assert main(["calibrate", "noise", str(tmp_path / "still")]) == 0
    assert "0.07 h at 100 Hz (24000 samples)" in capsys.readouterr().out
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["calibrate", "noise", str(empty)]) == 2
    assert "no stream.rec" in capsys.readouterr().err


def noisecal_load(path):
    from daq.post import noisecal

    return noisecal.load_samples(path)
