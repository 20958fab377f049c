"""The insd command line: simulate, replay, bench (real subprocess for one)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from daq.cli import main


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_json_summary(capsys):
    out = run_json(capsys, "simulate", "--route", "paper", "--interval", "20", "--json")
    for key in ("eps_h", "eps_v", "max_h", "distance_m", "duration_s", "samples"):
        assert key in out
    assert 160 < out["distance_m"] < 168
    assert out["segments"] == 9  # 164 m in 20 m stops, the last one short
    assert out["eps_h"] < out["max_h"] + 1e-9


def test_simulate_out_then_replay_gives_the_same_survey(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    sim = run_json(capsys, "simulate", "--seed", "4", "--json", "--out", str(csv))
    pos = tmp_path / "pos.csv"
    rep = run_json(capsys, "replay", str(csv), "--json", "--out", str(pos))
    assert rep["eps_h"] == pytest.approx(sim["eps_h"], abs=1e-6)
    assert rep["segments"] == sim["segments"]
    assert rep["duration_s"] == sim["duration_s"] < rep["samples"] / 500.0 - 10  # go to stop
    from daq.outputs.export import CSV_COLUMNS, read_csv

    header = pos.read_text().splitlines()[0].split(",")
    assert header == [c[0] for c in CSV_COLUMNS]  # the one trajectory format
    track = read_csv(pos)
    assert len(track) == rep["samples"]
    # the corrected trajectory: the summary's end estimate (at the final stop) is on it
    assert np.linalg.norm(track.xyz - rep["end_estimate"], axis=1).min() < 1e-3
    assert np.all(np.isfinite(track.att)) and np.all(track.att[:, 2] < 360.0)


def test_replay_strategy_switch_changes_the_result(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    run_json(capsys, "simulate", "--json", "--out", str(csv))
    sg = run_json(capsys, "replay", str(csv), "--json")
    ns = run_json(capsys, "replay", str(csv), "--json", "--strategy", "nonstop")
    assert ns["eps_h"] > 5 * sg["eps_h"]


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty file"),
        ("t,ax,ay,az,gx,gy\n", "missing column(s) gz"),
        ("t,ax,ay,az,gx,gy,gz\n0,1,2,x,4,5,6\n", "line 2: column 'az': 'x' is not a number"),
        ("t,ax,ay,az,gx,gy,gz,mark\n0,0,0,9.8,0,0,0,halt\n", "'halt' is not 'stop' or 'go'"),
        (
            "t,ax,ay,az,gx,gy,gz,mark\n0,0,0,9.8,0,0,0,go\n0.002,0,0,9.8,0,0,0,stop\n"
            "0.004,0,0,9.8,0,0,0,stop\n",
            "stop without a go",
        ),
    ],
)
def test_replay_bad_csv_is_a_clear_error(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    assert main(["replay", str(path)]) == 2
    assert message in capsys.readouterr().err


def test_replay_flags_nan_samples_without_crashing(tmp_path, capsys):
    lines = ["t,ax,ay,az,gx,gy,gz,mark"]
    for i in range(2000):
        mark = "go" if i == 1000 else ""
        ax = "nan" if i == 1500 else "0"
        lines.append(f"{i / 500},{ax},0,9.8,0,0,0,{mark}")
    path = tmp_path / "nan.csv"
    path.write_text("\n".join(lines) + "\n")
    out = run_json(capsys, "replay", str(path), "--json")
    assert out["rejected"] == 1
    assert all(np.isfinite(out["end_estimate"]))


def test_console_script_runs_as_a_real_process():
    proc = subprocess.run(
        [sys.executable, "-m", "daq.cli", "simulate", "--interval", "30", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(proc.stdout)["samples"] > 50_000


def with_point_column(src, dst, name, at_time):
    """Copy a simulate CSV, naming a known point on the sample at ``at_time``."""
    lines = src.read_text().splitlines()
    t_col = lines[0].split(",").index("t")
    out = [lines[0] + ",point"]
    for line in lines[1:]:
        t = float(line.split(",")[t_col])
        out.append(line + ("," + name if abs(t - at_time) < 1e-6 else ","))
    dst.write_text("\n".join(out) + "\n")


def test_replay_with_a_known_end_point_closes_on_it(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    sim = run_json(
        capsys, "simulate", "--seed", "2", "--interval", "30", "--json", "--out", str(csv)
    )
    data = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding=None)
    stop_t = data["t"][data["mark"] == "stop"][-1]
    t_end = data["t"][-1]
    with_point_column(csv, tmp_path / "kp.csv", "END", min(stop_t + 1.0, t_end))
    end = sim["end_true"]
    (tmp_path / "points.toml").write_text(
        f"[points.END]\nnorth = {end[0]}\nwest = {end[1]}\nup = {end[2]}\nsigma = 0.003\n"
    )
    free = run_json(capsys, "replay", str(csv), "--json", "--strategy", "smoother")
    fixed = run_json(
        capsys,
        "replay",
        str(tmp_path / "kp.csv"),
        "--json",
        "--strategy",
        "smoother",
        "--known-points",
        str(tmp_path / "points.toml"),
    )
    assert fixed["eps_h"] < 0.02 < free["eps_h"]
    # a point the file names but the table lacks is a clear error
    (tmp_path / "other.toml").write_text("[points.BM7]\nnorth = 0\nwest = 0\nup = 0\n")
    assert (
        main(
            [
                "replay",
                str(tmp_path / "kp.csv"),
                "--strategy",
                "smoother",
                "--known-points",
                str(tmp_path / "other.toml"),
            ]
        )
        == 2
    )
    assert "no known point named END" in capsys.readouterr().err


def test_simulate_with_auto_marks_finds_the_stops(capsys):
    button = run_json(capsys, "simulate", "--strategy", "smoother", "--interval", "30", "--json")
    auto = run_json(
        capsys,
        "simulate",
        "--strategy",
        "smoother",
        "--interval",
        "30",
        "--marks",
        "auto",
        "--json",
    )
    assert auto["segments"] == button["segments"]
    assert auto["eps_h"] < 1.5 * button["eps_h"] + 0.05


def test_experiment_smoother_compares_the_methods(tmp_path, capsys):
    out = run_json(
        capsys,
        "experiment",
        "smoother",
        "--seeds",
        "1",
        "--intervals",
        "50",
        "--json",
        "--out",
        str(tmp_path),
    )
    assert (tmp_path / "summary.md").exists() and (tmp_path / "eps_h.png").exists()
    assert list(out) == ["fixed", "drawn"] and list(out["drawn"]["table"]) == ["50.0"]
    assert out["fixed"]["nees_h_mean"] > 0 and out["drawn"]["nees_h_mean"] > 0
    rows = json.loads((tmp_path / "rows.json").read_text())
    by = {
        (r["strategy"], r["nhc"]): r["eps_h"]
        for r in rows
        if r["jitter"] == 0.0 and r["residuals"] == "fixed"
    }
    drawn = {
        r["strategy"]: r["eps_h"] for r in rows if r["jitter"] == 0.0 and r["residuals"] == "drawn"
    }
    assert drawn["smoother"] < drawn["stop-and-go"] / 3
    # at 50 m stops the filter and smoother beat the paper's ZUPT by far, with or without NHC
    assert by[("smoother", True)] < by[("stop-and-go", None)] / 3
    assert by[("smoother", False)] < by[("stop-and-go", None)] / 3


def test_the_navigation_flags_come_from_the_one_config_definition(capsys):
    from ins.config import NavConfig, Origin

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    fields = {**NavConfig.model_fields, **Origin.model_fields}  # the origin's flattened
    for name, field in fields.items():
        if name in ("imu", "origin"):
            continue
        flag = "--" + name.replace("_", "-")
        assert flag in helptext, flag
        default = field.get_default(call_default_factory=True)
        shown = getattr(default, "value", "none" if default is None else default)
        assert f"(default: {shown})" in helptext, (flag, shown)
    # the daemon takes the same flags, over its config's [navigation]
    assert (
        main(
            [
                "run",
                "--strategy",
                "stop-and-go",
                "--no-nhc",
                "--detector-threshold",
                "40",
                "--print-config",
                "--check",
            ]
        )
        == 0
    )
    nav = json.loads(capsys.readouterr().out)["navigation"]
    assert (nav["strategy"], nav["nhc"], nav["detector_threshold"]) == ("stop-and-go", False, 40.0)


@pytest.mark.parametrize(
    "argv, flag, says",
    [
        (["simulate", "--gyro", "banana"], "--gyro", "not a preset: fog"),
        (["simulate", "--accel", "nope"], "--accel", "not a preset: ja5v"),
        (["simulate", "--speed", "0"], "--speed", "greater than 0"),
        (["simulate", "--speed", "-1"], "--speed", "greater than 0"),
        (["simulate", "--interval", "0"], "--interval", "greater than 0"),
        (["simulate", "--stay", "-3"], "--stay", "greater than or equal to 0"),
        (["simulate", "--route", "nope.toml"], "--route", "no such route file"),
        (["simulate", "--latitude", "95"], "--latitude", "less than or equal to 90"),
        (["replay", "x.csv", "--known-points", "nope.toml"], "--known-points", "no such file"),
        (
            ["replay", "x.csv", "--gyro", "banana"],
            "--gyro",
            "not a preset: fog, mems, perfect, tactical, vibration",
        ),
        (["run", "--accel", "nope"], "--accel", "not a preset: ja5v, mems, perfect, tactical"),
        (["replay", "x.csv", "--accel", "none.toml"], "--accel", "no such IMU file"),
    ],
)
def test_a_bad_value_is_refused_at_the_parser_naming_the_flag(capsys, argv, flag, says):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}" in err and says in err and "Traceback" not in err, err


def test_version_is_the_package_s(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"insd {version('insd')}"


def test_bench_prints_a_table_and_json_for_machines(capsys):
    assert main(["bench", "decoders"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["what", "figure", "unit"]
    rows = {ln.split("  ")[0].strip(): ln for ln in out[1:]}
    assert set(rows) == {"decoder binary", "decoder ascii", "decoder can"}
    assert all("frames/s" in r and "{" not in r for r in rows.values())
    assert main(["bench", "decoders", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["decoders"]["binary"]["frames_per_s"] > 1000
    with pytest.raises(SystemExit) as e:
        main(["bench", "nonsense"])
    assert e.value.code == 2


def test_run_check_says_what_it_checked(capsys):
    assert main(["run", "--check", "--fake-button", "off", "--strategy", "stop-and-go"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("insd: configuration OK (the embedded default config)")
    for part in (
        "source: fake the simulated trailer over serial, realtime, button off, 500 Hz",
        "navigation: stop-and-go, bias correction on",
        "start point lat 35.7, lon 139.7, h 40 m",
        "stream: tcp://127.0.0.1:5557",
        "control: tcp://",
        "nmea: tcp://127.0.0.1:10110",
        "recording: ",
    ):
        assert part in out, part


def test_a_fake_board_with_its_button_off_presses_nothing():
    from hal.fake import FakeBoard
    from hal.sim import Scenario

    on = FakeBoard.from_sim(scenario=Scenario(seed=1))
    off = FakeBoard.from_sim(scenario=Scenario(seed=1), button="off")
    assert on.din.any() and not off.din.any()
    assert (on.counts == off.counts).all()  # the same survey, only no presses
    pytest.importorskip("gpiod")
    assert on.gpio_events() and not off.gpio_events()


def test_fake_button_is_for_the_fake_board_only(tmp_path, capsys):
    cfg = tmp_path / "serial.toml"
    cfg.write_text('[source]\nkind = "serial"\nport = "/dev/ttyUSB0"\n')
    assert main(["run", "--check", "-c", str(cfg), "--fake-button", "off"]) == 2
    assert "--fake-button: only for the fake board" in capsys.readouterr().err


def test_bench_with_no_argument_runs_the_navigator_and_the_decoders(capsys):
    # the bare command a newcomer types (and `make bench`) was refused by argparse
    from daq.cli import build_parser

    args = build_parser(["bench"]).parse_args(["bench"])
    assert args.what == ["nav", "decoders"]
    assert build_parser(["bench"]).parse_args(["bench", "files", "day"]).what == ["files", "day"]
    with pytest.raises(SystemExit):
        build_parser(["bench"]).parse_args(["bench", "nav", "nonsense"])
    assert "'nonsense': not one of nav, decoders" in capsys.readouterr().err


def test_bench_daemon_refuses_a_bad_priority_before_running_anything(capsys):
    for argv, what in (
        (["--subscriber-rt", "200"], "subscriber rt 200"),
        (["--rt", "-1"], "rt -1"),
        (["--web", "off", "--rt", "100"], "rt 100"),
    ):
        assert main(["bench", "nav", "daemon", *argv]) == 2
        err = capsys.readouterr()
        assert f"insd bench: error: {what}: a SCHED_FIFO priority 1 .. 99" in err.err
        assert "Traceback" not in err.err and err.out == ""  # nav did not run either


def test_bench_daemon_rows_say_how_the_daemon_and_its_subscriber_were_scheduled():
    from daq.cli.bench import rows

    base = {
        "nice": 0,
        "cpu_percent": 3.1,
        "peak_rss_mb": 62.0,
        "latency_ms_p50": 2.5,
        "latency_ms_p99": 9.0,
        "drops": 0,
        "targets": {"cpu_percent": 5.0},
    }

    def cpu_note(**d):
        return next(r[3] for r in rows({"daemon": base | d}) if r[0] == "daemon CPU")

    assert cpu_note(busy=0, rt=0) == "target <= 5"
    loaded = cpu_note(busy=2, rt=0, subscriber_rt=0)
    assert "2 busy processes" in loaded and "normal scheduling" in loaded
    assert "--rt 10" in loaded  # the unit's policy, to compare with
    rt = cpu_note(
        busy=2, rt=10, subscriber_rt=0, scheduling="fifo 10", subscriber_scheduling="other"
    )
    assert rt.endswith("the daemon fifo 10, the subscriber other") and "normal" not in rt


def test_bench_publish_feeds_the_daemons_pipeline_in_its_blocks():
    """insd bench publish: every pos message of the 50 Hz and every 5 Hz fix of the
    seconds measured are counted, and each part of the wake-up has a cost."""
    from daq.bench import publish as bench_publish

    r = bench_publish.run(seconds=4.0, warmup=2.0)
    # the default read period's blocks: 4 s are 2000 frames, 1 in 10 published
    assert r["block_frames"] == 25 and r["wakeups_hz"] == 20
    assert r["blocks"] == 80 and r["pos_messages"] == 200
    assert 19 <= r["nmea_fixes"] <= 21
    assert all(
        r[k] > 0
        for k in (
            "block_us",
            "navigator_us",
            "publish_us",
            "nmea_us",
            "pos_message_us",
            "send_us",
            "nmea_fix_us",
        )
    )
    assert r["block_us"] > r["navigator_us"] + r["publish_us"]


@pytest.mark.timeout(600)
def test_bench_files_puts_each_replay_beside_pandas_reads_of_its_own(tmp_path):
    """insd bench files: each strategy's replay (a process of its own, the best of two)
    over the best of the two pandas reads made beside it, not one read made before all."""
    from daq.bench.benchmarks import bench_files

    r = bench_files(1, tmp_path)
    rp = r["replay"]
    assert set(rp) == {"stop-and-go", "smoother"} and r["samples"] > 10_000
    for x in rp.values():
        assert x["seconds"] > 0 and x["peak_rss_mb"] > 20
        assert x["seconds_per_million"] == pytest.approx(x["seconds"] * 1e6 / r["samples"])
    read = r["read_seconds_per_million"]
    assert {"insd csv", "insd parquet"} <= set(read)
    if "pandas csv" not in read:  # pandas not installed: no ratio
        assert all(x["x_pandas"] is None for x in rp.values())
        return
    for x in rp.values():
        assert x["x_pandas"] == pytest.approx(x["seconds"] / x["pandas_seconds"])
    best = min(x["pandas_seconds"] for x in rp.values())
    assert read["pandas csv"] == pytest.approx(best * 1e6 / r["samples"])


def test_subscribe_with_no_daemon_says_so_and_a_timeout_is_an_error():
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "daq.cli",
            "subscribe",
            "-e",
            f"tcp://127.0.0.1:{port}",
            "--timeout",
            "3.5",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 1 and proc.stdout == ""
    err = proc.stderr.splitlines()
    assert err == [
        f"insd subscribe: nothing from tcp://127.0.0.1:{port} in 3 s: is the daemon "
        "running (insd status)? waiting ...",
        f"insd subscribe: no message from tcp://127.0.0.1:{port} in 3.5 s",
    ]


def test_subscribe_prints_what_a_publisher_sends_without_the_hint():
    import threading
    import time

    import zmq

    ctx = zmq.Context.instance()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    stop = threading.Event()

    def publish():
        while not stop.is_set():
            pub.send_multipart([b"status", b'{"schema": "x", "seq": 1}'])
            time.sleep(0.05)

    t = threading.Thread(target=publish, daemon=True)
    t.start()
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "daq.cli",
                "subscribe",
                "-e",
                f"tcp://127.0.0.1:{port}",
                "-n",
                "2",
            ],
            capture_output=True,
            text=True,
            timeout=30,
        )
    finally:
        stop.set()
        t.join()
        pub.close()
    assert proc.returncode == 0 and proc.stderr == ""
    lines = [json.loads(x) for x in proc.stdout.splitlines()]
    assert lines == [{"topic": "status", "payload": {"schema": "x", "seq": 1}}] * 2


def _options(parser, path=("insd",)):
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _options(sub, (*path, name))
        elif a.option_strings and not isinstance(a, argparse._HelpAction):
            yield " ".join(path), parser, a


def test_every_option_says_what_it_does_and_its_default():
    from daq.cli import build_parser

    bad, seen = [], 0
    for where, parser, action in _options(build_parser()):
        text = parser._get_formatter()._get_help_string(action)
        seen += 1
        if not text:
            bad.append((where, action.option_strings[-1], "no help"))
        elif action.default not in (None, False) and "default" not in text:
            bad.append((where, action.option_strings[-1], "no default"))
        if "issue" in text:
            bad.append((where, action.option_strings[-1], text))
    assert seen > 150 and bad == []
    out = subprocess.run(
        [sys.executable, "-m", "daq.cli", "experiment", "smoother", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "seeds per configuration (default: 10)" in " ".join(out.split())
    assert "stop intervals, m (default: 10,20,30,50)" in " ".join(out.split())


def test_a_reader_that_goes_away_is_no_traceback():
    # `insd bench decoders | head -1`: the pipe is closed before the table is printed
    proc = subprocess.Popen(
        [sys.executable, "-m", "daq.cli", "bench", "decoders"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_simulate_imu_draws_the_sensors_from_that_description(capsys):
    def run(*flags):
        assert main(["simulate", "--seed", "3", "--interval", "10", "--json", *flags]) == 0
        return json.loads(capsys.readouterr().out)

    default, imu, pair = run(), run("--imu", "mems"), run("--accel", "mems", "--gyro", "mems")
    assert imu["eps_h"] == pair["eps_h"] != default["eps_h"]  # was ignored: the default's run
    assert imu["gyro"] == pair["gyro"] == "mems" and imu["imu"] == "mems+mems"
    # both: the sensors as --gyro says, the navigator told --imu (a mismatch on purpose)
    told = run("--imu", "tactical", "--gyro", "fog")
    assert told["gyro"] == "fog" and told["imu"] == "tactical+tactical"
    assert told["eps_h"] != default["eps_h"]


def test_gyro_and_accel_describe_each_triad_over_imu_on_replay_and_run(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    run_json(capsys, "simulate", "--seed", "5", "--interval", "30", "--json", "--out", str(csv))

    def end(*flags):
        out = run_json(capsys, "replay", str(csv), "--json", *flags)
        return out["end_estimate"], out["sigma_h"]

    default = end()
    assert end("--gyro", "fog", "--accel", "ja5v") == default  # the default's two triads
    assert end("--imu", "tactical", "--gyro", "fog", "--accel", "ja5v") == default  # over --imu
    pair = end("--imu", "tactical+fog")
    assert end("--accel", "tactical") == pair != default  # the default's gyros kept
    # the daemon: over its config's [navigation.imu], the other triad kept
    from ins.imupresets import FOG, JA5V, MEMS_GYRO

    assert main(["run", "--gyro", "mems", "--print-config", "--check"]) == 0
    imu = json.loads(capsys.readouterr().out)["navigation"]["imu"]
    assert imu["name"] == "ja5v+mems"
    assert imu["gyro"] == MEMS_GYRO.spec.model_dump(mode="json")
    assert imu["accel"] == JA5V.spec.model_dump(mode="json")
    assert (
        main(
            [
                "run",
                "--imu",
                "mems",
                "--accel",
                "ja5v",
                "--gyro",
                "fog",
                "--print-config",
                "--check",
            ]
        )
        == 0
    )
    imu = json.loads(capsys.readouterr().out)["navigation"]["imu"]
    assert imu["name"] == "ja5v+fog" and imu["gyro"] == FOG.spec.model_dump(mode="json")
