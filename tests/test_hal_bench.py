"""``insd bench`` decoder figures exist and are sane (the speed itself is not asserted)."""

from hal.bench import run_bench


def test_run_bench_reports_every_decoder():
    r = run_bench(n=2000)
    assert set(r) == {"binary", "ascii", "can"}
    assert all(v["frames_per_s"] > 500 for v in r.values())
