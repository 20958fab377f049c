"""Noise calibration from a standstill: simulated recordings with known terms."""

import math
import tomllib

import numpy as np
import pytest

from daq.post import noisecal
from daq.post.noisecal import NoiseCalError, analyse, load_samples, plot
from daq.record.tables import TableError
from hal.sim.sensors import DEG, SensorModel, mems_gyro
from ins.earth import G0

RATE = 50.0
HOURS = 3.0
# The terms of the simulated box, SI (m/s^2 or rad/s). Their corners are placed so
# that each term carries the Allan deviation over a decade or more of the 3 h:
# white noise up to 1 s, the Gauss-Markov hump at 2-20 s, the rate random walk from
# 30 s on (the Allan deviation is scale-free: the same problem as a 12 h recording
# of terms four times slower, with each corner a quarter as far from 1 s).
TRUTH = {
    "accel": {
        "noise_density": 5e-4,
        "bias_instability": 1e-3,
        "bias_tau": 2.0,
        "rate_random_walk": 3e-4,
    },
    "gyro": {
        "noise_density": 5e-5,
        "bias_instability": 1e-4,
        "bias_tau": 2.0,
        "rate_random_walk": 3e-5,
    },
}
TAU_MIN = 0.25  # no output filter in the simulated box: its short taus are white


def _box(sensor: str) -> SensorModel:
    t = TRUTH[sensor]
    return SensorModel(
        noise_density=t["noise_density"],
        bias_gm_sigma=t["bias_instability"],
        bias_gm_tau=t["bias_tau"],
        bias_rw=t["rate_random_walk"],
    )


def standstill(seconds: float, rate: float = RATE, seed: int = 7) -> np.ndarray:
    """(n, 7) samples of the box level and still: gravity up on z, the Earth's rate
    ignored (a constant, which the Allan deviation does not see)."""
    n = int(seconds * rate)
    f = np.zeros((n, 3))
    f[:, 2] = G0
    acc, _ = _box("accel").apply(f, rate, seed=seed, stream=0)
    gyr, _ = _box("gyro").apply(np.zeros((n, 3)), rate, seed=seed, stream=1)
    return np.column_stack([np.arange(n) / rate, acc, gyr])


@pytest.fixture(scope="module")
def still():
    return standstill(HOURS * 3600)


@pytest.fixture(scope="module")
def fit(still):
    return analyse(still, tau_min=TAU_MIN)


@pytest.fixture(scope="module")
def short():
    """Ten minutes: enough for the white noise, too little for the bias terms."""
    return analyse(standstill(10 * 60, seed=3), tau_min=TAU_MIN)


def test_recovers_the_simulated_terms_within_ten_percent(fit):
    assert fit.rate_hz == pytest.approx(RATE)
    assert fit.duration_s == pytest.approx(HOURS * 3600)
    for c in fit.channels:
        for term, truth in TRUTH[c.sensor].items():
            t = c.term(term)
            assert t.determined, (c.channel, term, t.reason)
            err = t.value / truth - 1
            # the correlation time is read off the hump's position, less sharply
            assert abs(err) < (0.3 if term == "bias_tau" else 0.1), (c.channel, term, err)
            # and the stated confidence holds the error (3 sigma of the log)
            assert abs(math.log1p(err)) < 3 * t.rel_sigma, (c.channel, term, err, t.rel_sigma)
    # the white noise is the tightest: thousands of clusters at 1 s
    assert all(c.noise_density.rel_sigma < 0.02 for c in fit.channels)


def test_allan_deviation_at_octaves_with_error_bars(fit):
    c = fit.channel("gx")
    assert np.allclose(np.diff(np.log2(c.taus[c.taus >= 1])), 1.0)
    assert 1.0 in c.taus and c.taus[-1] <= fit.duration_s / 4
    assert np.all(c.adev_lo < c.adev) and np.all(c.adev < c.adev_hi)
    # fewer clusters, wider bars
    rel = (c.adev_hi - c.adev_lo) / c.adev
    assert rel[-1] > 5 * rel[c.taus == 1.0][0]
    # at 1 s the measured deviation is the truth's: N^2 + q^2 g(1 s / T) + K^2 / 3
    t = TRUTH["gyro"]
    x = 1.0 / t["bias_tau"]
    g = (2 * x - 3 + 4 * math.exp(-x) - math.exp(-2 * x)) / x**2
    sigma = math.sqrt(
        t["noise_density"] ** 2 + t["bias_instability"] ** 2 * g + t["rate_random_walk"] ** 2 / 3
    )
    assert c.adev[c.taus == 1.0][0] == pytest.approx(sigma, rel=0.03)


def test_a_short_recording_reports_the_bias_terms_not_determined(short):
    assert any("20 min" in n for n in short.notes)
    for c in short.channels:
        truth = TRUTH[c.sensor]
        assert c.noise_density.value == pytest.approx(truth["noise_density"], rel=0.1)
        for term in ("bias_instability", "bias_tau", "rate_random_walk"):
            t = c.term(term)
            assert not t.determined and t.value is None
            assert "the recording is 10.0 min, under the 20 min" in t.reason
        # the data still bound what they cannot measure
        assert c.rate_random_walk.upper >= truth["rate_random_walk"]
        assert c.bias_instability.upper >= truth["bias_instability"]
    assert "not determined" in short.summary()


def test_a_white_noise_box_has_no_bias_terms_to_report():
    rate = 20.0
    n = int(25 * 60 * rate)
    rng = np.random.default_rng(1)
    s = np.column_stack([np.arange(n) / rate, rng.standard_normal((n, 6)) * 1e-3])
    fit = analyse(s)
    for c in fit.channels:
        assert c.noise_density.value == pytest.approx(1e-3 / math.sqrt(rate), rel=0.05)
        assert not c.bias_instability.determined and not c.rate_random_walk.determined
        assert "never carries half the Allan variance" in c.rate_random_walk.reason


def test_the_mems_preset_reads_back_its_datasheet_density():
    # a consumer chip's output filter, counts and turn-on bias, at the sample rate of
    # the board: from 1 s up the white noise is the preset's 0.007 deg/s/sqrt(Hz)
    # (raised 3.6 % by the folding of the point-sampled band, hal/sim/sensors.py)
    rate, n = 500.0, int(20 * 60 * 500.0)
    g = mems_gyro()
    w, _ = g.apply(np.zeros((n, 3)), rate, seed=2)
    s = np.column_stack([np.arange(n) / rate, np.tile([0.0, 0.0, G0], (n, 1)), w])
    fit = analyse(s, rate_hz=rate)
    a = math.exp(-2 * math.pi * g.bandwidth / rate)
    alias = math.sqrt(math.pi * g.bandwidth / rate * (1 + a) / (1 - a))
    for c in fit.sensor("gyro"):
        assert c.noise_density.value / DEG == pytest.approx(0.007 * alias, rel=0.05)


def test_the_gauss_markov_peak_constants():
    x = np.geomspace(0.01, 100, 200001)
    g = np.sqrt(noisecal._gm(x))
    k = int(np.argmax(g))
    assert x[k] == pytest.approx(noisecal.GM_PEAK_X, rel=1e-4)
    assert g[k] == pytest.approx(noisecal.GM_PEAK, rel=1e-5)
    # and the two limits: a rate random walk 2 x / 3 below T, white noise 2 / x above
    assert noisecal._gm(1e-4) == pytest.approx(2e-4 / 3, rel=1e-4)
    assert noisecal._gm(1e4) == pytest.approx(2e-4, rel=1e-3)


# --- refused recordings -------------------------------------------------------------


def test_without_the_noise_extra_the_message_says_what_to_install(still, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "allantools" else real(name, *a),
    )
    with pytest.raises(NoiseCalError, match=r"needs allantools: pip install 'insd\[noise\]'"):
        analyse(still[:10000])


def test_a_box_that_moved_is_refused(still):
    s = still[: int(30 * 60 * RATE)].copy()
    k = int(600 * RATE)
    s[k:, 1] += G0 * math.sin(math.radians(2.0))  # tipped by 2 degrees at t = 600 s
    with pytest.raises(NoiseCalError, match=r"the box moved: .* first at t = 600 s \(ax step"):
        analyse(s)
    with pytest.raises(
        NoiseCalError,
        match=r"longest still stretch is t = 601 to 1800 s "
        r"\(20.0 min\)",
    ):
        analyse(s)


def test_a_box_that_was_handled_is_refused(still):
    s = still[: int(30 * 60 * RATE)].copy()
    k = int(900 * RATE)
    rng = np.random.default_rng(0)
    s[k : k + int(3 * RATE), 5] += rng.standard_normal(int(3 * RATE)) * 0.2  # shaken 3 s
    with pytest.raises(NoiseCalError, match=r"first at t = 900 s \(gy .*scattering"):
        analyse(s)


def test_nan_samples_are_refused_naming_the_first(still):
    s = still[: int(30 * 60 * RATE)].copy()
    s[1234, 6] = np.nan
    s[2000, 1] = np.inf
    with pytest.raises(
        NoiseCalError,
        match=r"2 of 90000 samples are NaN or infinite, "
        r"the first at sample 1234 \(t = 24.68 s\) in gz",
    ):
        analyse(s)


def test_a_clock_that_jumps_is_refused(still):
    s = still[: int(30 * 60 * RATE)].copy()
    with pytest.raises(NoiseCalError, match=r"1 gaps .* after t = 100 s \(0.22 s without"):
        analyse(np.delete(s, range(5001, 5011), axis=0))
    s[3000, 0] = s[2999, 0]
    with pytest.raises(
        NoiseCalError,
        match=r"goes back or stands still 1 times, first at "
        r"sample 3000",
    ):
        analyse(s)


def test_rate_must_agree_with_the_time_column(still):
    s = still[: int(30 * 60 * RATE)]
    with pytest.raises(NoiseCalError, match="the time column says 50 Hz, rate_hz says 100 Hz"):
        analyse(s, rate_hz=100.0)
    with pytest.raises(NoiseCalError, match=r"too short to measure even the white noise"):
        analyse(s[: int(90 * RATE)])
    with pytest.raises(NoiseCalError, match=r"must be \(n, 7\)"):
        analyse(s[:, :4])


def test_a_dead_channel_is_reported_not_fitted(still):
    s = still[: int(30 * 60 * RATE)].copy()
    s[:, 4] = 0.0
    fit = analyse(s, tau_min=TAU_MIN)
    gx = fit.channel("gx")
    assert not gx.noise_density.determined and "does not vary" in gx.noise_density.reason
    assert fit.channel("gy").noise_density.determined
    text = fit.to_toml("dead")
    assert "# noise_density left out (measured y " in text
    assert "#   not determined on x: the channel does not vary" in text
    assert "noise_density = [" in text[: text.index("[imu.gyro]")]  # the accelerometers' are


# --- the IMU TOML -------------------------------------------------------------------


def test_toml_holds_the_fitted_figures_with_their_units_and_confidence(fit):
    text = fit.to_toml("box-7")
    doc = tomllib.loads(text)["imu"]
    assert doc["name"] == "box-7" and doc["rate_hz"] == pytest.approx(RATE)
    for sensor in ("accel", "gyro"):
        fits = fit.sensor(sensor)
        for term in noisecal.TERMS:
            np.testing.assert_allclose(
                doc[sensor][term], [c.term(term).value for c in fits], rtol=1e-5
            )
        for key in noisecal.NOT_MEASURABLE:
            assert key not in doc[sensor]
    assert "left out: turn_on_bias, scale_factor, misalignment, range, resolution" in text
    accel, gyro = text[: text.index("[imu.gyro]")], text[text.index("[imu.gyro]") :]
    line = next(x for x in accel.splitlines() if x.startswith("noise_density = ["))
    assert "# ug/sqrt(Hz): 51" in line and "±" in line  # 5e-4 m/s^2/sqrt(Hz) = 51 ug
    line = next(x for x in gyro.splitlines() if x.startswith("noise_density = ["))
    assert "# deg/sqrt(h): 0.17" in line  # 5e-5 rad/s/sqrt(Hz) = 0.172 deg/sqrt(h)
    assert "deg/h:" in gyro and "deg/h/sqrt(h):" in gyro


def test_toml_takes_the_unmeasurable_from_a_base_preset_or_file(fit, tmp_path):
    doc = tomllib.loads(fit.to_toml("box", base="mems"))["imu"]
    assert doc["accel"]["range"] == pytest.approx(16 * G0)
    assert doc["gyro"]["range"] == pytest.approx(2000 * DEG)
    # the preset as a class (SensorModel.spec): its instrument's largest bias for 1-sigma
    assert doc["gyro"]["turn_on_bias"] == pytest.approx(np.abs(mems_gyro().bias).max(), rel=1e-5)
    assert doc["gyro"]["bandwidth"] == 75.0
    # the measured figures stay the measured ones
    assert doc["gyro"]["noise_density"][0] == pytest.approx(
        fit.channel("gx").noise_density.value, rel=1e-5
    )
    base = tmp_path / "base.toml"
    base.write_text('[imu]\nname = "datasheet"\n[imu.accel]\nrange = 78.5\nscale_factor = 2e-3\n')
    doc = tomllib.loads(fit.to_toml("box", base=base))["imu"]
    assert doc["accel"]["range"] == 78.5 and doc["accel"]["scale_factor"] == 2e-3
    assert "range" not in doc["gyro"]
    with pytest.raises(NoiseCalError, match="unknown base 'laser'"):
        fit.to_toml("box", base="laser")


def test_the_project_s_own_preset_pair_is_a_base_and_one_triad_s_is_said_so(fit):
    """--base ja5v+fog was refused (neither preset list has the pair); --base fog gave
    [imu.accel] none of the base's fields under a header saying they came from it."""
    from hal.imufile import resolve_imu

    text = fit.to_toml("box", base="ja5v+fog")
    doc = tomllib.loads(text)["imu"]
    spec = resolve_imu("ja5v+fog")
    for sensor in ("accel", "gyro"):
        table = getattr(spec, sensor).model_dump(exclude_none=True)
        for key in noisecal.NOT_MEASURABLE:
            assert np.allclose(doc[sensor][key], table[key], rtol=1e-9), (sensor, key)
    assert 'taken from the base "ja5v+fog" where it has them: turn_on_bias' in text
    text = fit.to_toml("box", base="fog")
    doc = tomllib.loads(text)["imu"]
    assert "turn_on_bias" in doc["gyro"] and "turn_on_bias" not in doc["accel"]
    assert 'from the base "fog" for the gyros where it has them' in text
    assert "# the accelerometers' figures are left out (the base has none)" in text


def test_a_base_that_cannot_be_read_is_said_before_the_recording_is(tmp_path, capsys):
    from daq.cli import main

    missing = tmp_path / "twelve-hours.csv"  # never read: the base is refused first
    assert main(["calibrate", "noise", str(missing), "--base", "ja5v+laser"]) == 2
    err = capsys.readouterr().err
    assert "unknown base 'ja5v+laser'" in err and "ja5v+fog" in err and "No such" not in err


def test_an_undetermined_axis_takes_the_base_or_is_left_out(short):
    text = short.to_toml("short")
    doc = tomllib.loads(text)["imu"]
    assert "rate_random_walk" not in doc["accel"]
    assert (
        "# rate_random_walk left out:\n#   not determined on x y z: the recording is 10.0 min, "
        "under the 20 min this term needs; at most x "
    ) in text
    doc = tomllib.loads(short.to_toml("short", base="tactical"))["imu"]
    np.testing.assert_allclose(doc["gyro"]["bias_tau"], 300.0)
    assert doc["gyro"]["noise_density"][2] == pytest.approx(
        short.channel("gz").noise_density.value, rel=1e-5
    )


# --- the plot -----------------------------------------------------------------------


def test_plot_writes_a_png(fit, tmp_path):
    import matplotlib.image

    path = plot(fit, tmp_path / "allan.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    h, w, _ = matplotlib.image.imread(path).shape
    assert w > 1200 and h > 700


# --- the CSV reader -----------------------------------------------------------------


def _write(path, rows, header="t,ax,ay,az,gx,gy,gz", bom=False):
    text = header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


@pytest.fixture
def reader(table_reader):
    """load_samples through Arrow's reader, and through the exact line-by-line one."""
    return load_samples


def test_csv_round_trip(reader, still, tmp_path):
    data = still[:500]
    path = tmp_path / "s.csv"
    np.savetxt(
        path,
        data,
        delimiter=",",
        header=",".join(noisecal.SAMPLE_COLUMNS),
        comments="",
        fmt="%.17g",
    )
    np.testing.assert_array_equal(reader(path), data)


def test_csv_bom_extra_columns_any_order_and_empty_cells(reader, tmp_path):
    path = _write(
        tmp_path / "s.csv",
        [
            ["go", 1, 0, 0.1, 0.2, 9.8, 1e-3, 2e-3, 3e-3],
            ["", "", 0.01, 0.1, "nan", 9.8, 1e-3, 2e-3, 3e-3],
        ],
        header="mark,x_true,t,ax,ay,az,gx,gy,gz",
        bom=True,
    )
    data = reader(path)
    np.testing.assert_array_equal(data[0], [0.0, 0.1, 0.2, 9.8, 1e-3, 2e-3, 3e-3])
    assert math.isnan(data[1, 2]) and data[1, 0] == 0.01


def test_csv_empty_cell_reads_as_nan_and_analyse_names_it(reader, tmp_path):
    rows = [[i / 50, 0, 0, 9.8, 0, 0, 0] for i in range(4)]
    rows[2][5] = ""
    data = reader(_write(tmp_path / "s.csv", rows))
    assert math.isnan(data[2, 5]) and np.isfinite(np.delete(data, 2, axis=0)).all()


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,6\n0.02,1,2,x3,4,5,6\n",
            r"s.csv: line 3: column 'az': 'x3' is not a number",
        ),
        (
            "t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,6\n0.02,1,2\n",
            r"s.csv: line 3: 3 fields, the header has 7",
        ),
        ("t,ax,ay,gx,gy,gz\n0,1,2,4,5,6\n", r"s.csv: line 1: missing column\(s\) az"),
        ("", r"s.csv: empty file"),
        ("t,ax,ay,az,gx,gy,gz\n", r"s.csv: no data rows"),
    ],
)
def test_csv_errors_name_file_line_and_column(reader, tmp_path, text, message):
    path = tmp_path / "s.csv"
    path.write_text(text)
    with pytest.raises(TableError, match=message):
        reader(path)


def test_csv_binary_or_missing_file(reader, tmp_path):
    path = tmp_path / "frames.csv"
    path.write_bytes(b"\x00\x01\x02binary\xff\xfe" * 10)
    with pytest.raises(TableError, match="frames.csv: not a text CSV"):
        reader(path)
    with pytest.raises(TableError, match="nothing.csv: no such file"):
        reader(tmp_path / "nothing.csv")
