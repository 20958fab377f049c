"""How well the noise calibration recovers known terms (docs/imu.md):

    python -m daq.study.noise --rate 50 --hours 3 --terms 5e-4,1e-3,2,3e-4 --tau-min 0.25 --seeds 8

simulates standstills whose six channels carry white noise N, a Gauss-Markov bias
(sigma q, correlation time T) and a rate random walk K (``--terms N,q,T,K``, SI, the
same on every channel, no output filter), analyses each with ``daq.post.noisecal`` and
prints, per term, how often it was determined, its error (mean, rms, largest) and
the stated 1-sigma beside it; "z std" is the spread of error / stated sigma (of the
logarithms): 1 when the stated confidence is right.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from daq.post import noisecal
from hal.sim.sensors import SensorModel


def recovery(rate: float, hours: float, terms, tau_min: float, seeds) -> dict:
    """{term: [(relative error or nan, stated 1-sigma or nan), ...]} over seeds x 6."""
    n_, q, t, k = terms
    model = SensorModel(noise_density=n_, bias_gm_sigma=q, bias_gm_tau=t, bias_rw=k)
    truth = dict(zip(noisecal.TERMS, (n_, q, t, k), strict=True))
    n = int(hours * 3600 * rate)
    out = {name: [] for name in truth}
    for seed in seeds:
        acc, _ = model.apply(np.zeros((n, 3)), rate, seed=seed, stream=0)
        gyr, _ = model.apply(np.zeros((n, 3)), rate, seed=seed, stream=1)
        fit = noisecal.analyse(np.column_stack([np.arange(n) / rate, acc, gyr]), tau_min=tau_min)
        for c in fit.channels:
            for name, value in truth.items():
                term = c.term(name)
                out[name].append(
                    (term.value / value - 1, term.rel_sigma)
                    if term.determined
                    else (math.nan, math.nan)
                )
    return out


def report(rows: dict) -> str:
    lines = []
    for name, v in rows.items():
        v = np.array(v)
        ok = np.isfinite(v[:, 0])
        if not ok.any():
            lines.append(f"{name:17s} never determined")
            continue
        e, s = v[ok, 0], v[ok, 1]
        z = np.log1p(e) / s
        lines.append(
            f"{name:17s} determined {ok.sum():3d}/{len(v)}  error mean {100 * e.mean():+5.1f} % "
            f"rms {100 * np.sqrt(np.mean(e**2)):5.1f} % max {100 * np.abs(e).max():5.1f} %  "
            f"stated 1-sigma median {100 * np.median(s):5.1f} %  z std {z.std():.2f}"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=float, default=50.0, help="Hz")
    p.add_argument("--hours", type=float, default=3.0)
    p.add_argument("--terms", default="5e-4,1e-3,2,3e-4", help="N,q,T,K (SI)")
    p.add_argument("--tau-min", type=float, default=1.0, help="s")
    p.add_argument("--seeds", type=int, default=4)
    a = p.parse_args(argv)
    terms = [float(x) for x in a.terms.split(",")]
    t0 = time.perf_counter()
    rows = recovery(a.rate, a.hours, terms, a.tau_min, range(a.seeds))
    print(
        f"{a.seeds} seeds x 6 channels, {a.hours:g} h at {a.rate:g} Hz, N q T K = "
        f"{a.terms}, tau_min {a.tau_min:g} s ({time.perf_counter() - t0:.0f} s)"
    )
    print(report(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
