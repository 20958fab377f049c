"""Runs of the study: one fresh simulation and survey per (configuration, seed),
spread over a process pool, evaluated like ``insd simulate`` does."""

from __future__ import annotations

from concurrent.futures import as_completed
from dataclasses import replace

import numpy as np

from ins.config import Strategy

from .configs import RunConfig
from .pool import executor
from .progress import Progress

TRACK_STEP = 25  # samples: trajectories kept for the figures at 20 Hz
ROUTE_LENGTH = 164.0  # m, only to order the runs longest first


def accel_variant(name: str):
    """The accelerometer models of the study: the JA-5V preset, and the same with a
    1 % scale-factor error on every axis (the gravity-source comparison)."""
    from hal.sim.sensors import ja5v

    if name == "ja5v":
        return ja5v()
    if name == "ja5v-sf1":
        return replace(ja5v(), name="ja5v-sf1", scale_factor=[0.01, 0.01, 0.01])
    raise ValueError(f"unknown accelerometer variant {name!r}")


def nav_config(c: RunConfig):
    """The navigator's configuration of a run (a filtering strategy is told the
    simulated sensors' noise by ``simulate_survey``)."""
    from ins.config import NavConfig

    return NavConfig(strategy=c.strategy, bias_correction=c.bias_correction, gravity=c.gravity)


def run_one(config: RunConfig, seed: int, track: bool = False) -> dict:
    """One survey: the configuration's columns, seed, eps_h, eps_v, max_h,
    duration; with ``track`` also decimated estimated and true trajectories."""
    from daq.post.simulation import simulate_survey, summary

    sim, marks, result = simulate_survey(
        nav_config(config),
        speed=config.speed,
        interval=config.interval,
        gyro=config.gyro,
        accel=accel_variant(config.accel),
        seed=seed,
        mark_error=config.mark_error,
    )
    s = summary(sim, marks, result)
    k = result.end_index(sim.marks)
    out = {
        "config": config,
        "seed": seed,
        "eps_h": s["eps_h"],
        "eps_v": s["eps_v"],
        "max_h": s["max_h"],
        "duration": s["duration_s"],
        "segments": s["segments"],
    }
    if track:
        est = result.corrected if config.strategy != Strategy.NONSTOP else result.states.pos
        sl = slice(0, k + 1, TRACK_STEP)
        out["track"] = {
            "t": np.array(sim.t[sl]),
            "est": np.array(est[sl]),
            "true": np.array(sim.truth.r[sl]),
        }
    return out


def _cost(c: RunConfig) -> float:
    """Rough survey duration (s): the longest runs go first so the pool ends evenly."""
    t = ROUTE_LENGTH / c.speed
    if c.interval is not None:
        t += (ROUTE_LENGTH / c.interval) * (5.0 + 2.0 * c.speed / 0.8)
    return t


def run_all(
    configs,
    seeds,
    jobs: int = 2,
    tracked=frozenset(),
    progress: bool = True,
    dask: str | None = None,
) -> list[dict]:
    """Every configuration for every seed; ``tracked`` configurations keep the
    trajectory of their first seed. Results in (configuration, seed) order, the same
    in this process, a pool of ``jobs`` processes or on the Dask cluster ``dask``."""
    seeds = list(seeds)
    tasks = [(c, s, c in tracked and s == seeds[0]) for c in configs for s in seeds]
    order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i][0]))
    bar = Progress(len(tasks), "study ") if progress else None
    results: list[dict | None] = [None] * len(tasks)
    try:
        with executor(jobs, dask) as pool:
            if pool is None:
                for i in order:
                    results[i] = run_one(*tasks[i])
                    if bar:
                        bar.update()
            else:
                futures = {pool.submit(run_one, *tasks[i]): i for i in order}
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    if bar:
                        bar.update()
    finally:
        if bar:
            bar.close()
    return results  # type: ignore[return-value]
