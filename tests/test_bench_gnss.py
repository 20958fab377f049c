"""``insd bench daemon --gnss``: the fake board's own receiver (its UTC the host's at the
board's first frame plus the board time) read by the daemon as NMEA or through a real
gpsd; the fixes are the survey's, so the daemon uses them, none gated or dropped, and the
figures count them. Not a timed test: the budgets are the bench's, not asserted here."""

from __future__ import annotations

import shutil

import pytest

from daq.bench import daemon as bench_daemon
from daq.cli.bench import rows


@pytest.mark.timeout(300)
@pytest.mark.parametrize(("gnss", "rate"), [("nmea", 5.0), ("gpsd", 2.0)])
def test_the_bench_with_gnss_runs_and_the_daemon_uses_the_surveys_fixes(gnss, rate):
    if gnss == "gpsd" and shutil.which("gpsd") is None:
        pytest.skip("gpsd not installed (Debian: apt-get install gpsd)")
    r = bench_daemon.run(seconds=8.0, warmup=1.0, web="off", gnss=gnss, gnss_rate=rate)
    g = r["gnss"]
    assert r["pos_messages"] > 100 and r["drops"] == 0
    assert g["source"] == gnss and g["state"] == "connected" and g["quality"] == "rtk-fixed"
    # the fixes the receiver wrote while measured reached the daemon (counted between
    # the first and the last status of the window, a second or so inside each end; a
    # loaded machine's late status may take one more), all used
    assert g["fixes_in_window"] >= rate * (r["seconds"] - 4.0), g
    assert g["used"] >= g["fixes_in_window"] and g["gated"] == 0 and g["dropped"] == 0, g
    assert g["used"] + g["pending"] + g["late"] == g["fixes"] and g["not_used"] == 0, g
    # no gnss event of trouble (the first fix's may be out before the subscriber joins)
    assert not {"gated", "dropped", "GNSS lost"} & set(g["events"]), g["events"]
    assert g["events"].get("first fix", 1) == 1, g["events"]
    assert (r["gpsd_cpu_percent"] is not None) == (gnss == "gpsd")
    table = {row[0]: row for row in rows({"daemon": r})}
    assert table["GNSS fixes used"][1] == f"{g['used']:d}"
    assert table["GNSS fixes gated"][1] == "0"
    assert table["GNSS fixes received"][3].startswith(f"{gnss}, rtk-fixed; ")


def test_without_gnss_the_figures_have_none_and_bad_options_are_refused(monkeypatch):
    base = {"cpu_percent": 1.0, "peak_rss_mb": 50.0, "latency_ms_p50": 1.0}
    base |= {"latency_ms_p99": 2.0, "drops": 0, "gnss": None, "gpsd_cpu_percent": None}
    assert not [r for r in rows({"daemon": base}) if r[0].startswith(("GNSS", "gpsd"))]
    with pytest.raises(ValueError, match="one of off, nmea, gpsd"):
        bench_daemon.check(gnss="ublox")
    with pytest.raises(ValueError, match="1 to 10 fixes a second"):
        bench_daemon.check(gnss="nmea", gnss_rate=20.0)
    monkeypatch.setattr(bench_daemon.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match="gpsd is not installed"):
        bench_daemon.check(gnss="gpsd")
    bench_daemon.check(gnss="nmea")  # no gpsd needed
