"""The peer of the real-data study on the foot: gaitmap's RtsKalman (an error-state Kalman
filter with zero-velocity updates and a Rauch-Tung-Striebel smoother), run on one of
``daq.post.realdata``'s foot tables.

A script of its own, importing nothing of insd: gaitmap 2.6.0 pins numpy < 2.1 and
pandas < 2.4, so it runs in a Python of its own (``python3.11 -m venv .venv-peer;
.venv-peer/bin/pip install gaitmap==2.6.0``) as

    .venv-peer/bin/python peer_gaitmap.py JOBS.json

(JOBS.json: a list of {"table", "out", "heading", "rate"}: one process for them all, since
numba compiles gaitmap's filter again in each, ~20 s), or in-process (:func:`run`) where
gaitmap imports. What it runs is gaitmap's example
trajectory_reconstruction_region.py: ``RegionLevelTrajectory(trajectory_method=RtsKalman(),
ori_method=None, pos_method=None)`` over one region holding the whole table, every
default (initial orientation from gravity alone; zupt_variance 10e-8,
velocity_error_variance 10e5, orientation_error_variance 10e-2, level_walking with its
variance 10e-8; NormZuptDetector on the gyro, 0.05 s windows, 50 % overlap, max |gyr| <=
34 deg/s: the rule the table's marks come from).

gaitmap's global frame has x along the sensor's x as levelled at the start; the positions
are turned about z so that the sensor's start heading is the one insd is given
(``heading``, deg clockwise from X), into insd's fixed frame. Each ``out``: a CSV of t (s),
x, y, z (m), one row per sample; what is printed: a JSON list of {"zupts", "gaitmap",
"rows"}, one per job.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np

VERSION = "2.6.0"  # the gaitmap the pins of the foot recordings came with


def run(table: str, heading_deg: float, rate_hz: float) -> dict:
    """{"t", "pos" (n, 3) in insd's fixed frame, "zupts" (regions), "gaitmap" (version)}."""
    import gaitmap
    import pandas as pd
    from gaitmap.trajectory_reconstruction import RegionLevelTrajectory, RtsKalman
    from scipy.spatial.transform import Rotation

    df = pd.read_csv(table, usecols=["t", "ax", "ay", "az", "gx", "gy", "gz"])
    data = pd.DataFrame(
        {
            "acc_x": df["ax"],
            "acc_y": df["ay"],
            "acc_z": df["az"],
            "gyr_x": np.degrees(df["gx"]),
            "gyr_y": np.degrees(df["gy"]),
            "gyr_z": np.degrees(df["gz"]),
        }
    )
    region = pd.DataFrame([[0, len(data)]], columns=["start", "end"]).rename_axis("gs_id")
    traj = RegionLevelTrajectory(trajectory_method=RtsKalman(), ori_method=None, pos_method=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj.estimate(data=data, regions_of_interest=region, sampling_rate_hz=rate_hz)
    # n + 1 rows, the initial state first
    pos = traj.position_.loc[0][["pos_x", "pos_y", "pos_z"]].to_numpy()[1:]
    quat = traj.orientation_.loc[0][["q_x", "q_y", "q_z", "q_w"]].to_numpy()
    bx = Rotation.from_quat(quat[0]).apply([1.0, 0.0, 0.0])
    yaw = -np.radians(heading_deg) - np.arctan2(bx[1], bx[0])
    c, s = np.cos(yaw), np.sin(yaw)
    xy = pos[:, :2] @ np.array([[c, -s], [s, c]]).T
    zupts = traj.trajectory_method.zupt_detector.clone().detect(data, sampling_rate_hz=rate_hz)
    return {
        "t": df["t"].to_numpy(),
        "pos": np.column_stack([xy, pos[:, 2]]),
        "zupts": int(len(zupts.zupts_)),
        "gaitmap": gaitmap.__version__,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("jobs", help='JSON: a list of {"table", "out", "heading", "rate"}')
    a = p.parse_args(argv)
    with open(a.jobs) as fh:
        jobs = json.load(fh)
    done = []
    for job in jobs:
        r = run(job["table"], float(job["heading"]), float(job["rate"]))
        np.savetxt(
            job["out"],
            np.column_stack([r["t"], r["pos"]]),
            delimiter=",",
            header="t,x,y,z",
            comments="",
            fmt="%.9g",
        )
        done.append({"zupts": r["zupts"], "gaitmap": r["gaitmap"], "rows": len(r["t"])})
    json.dump(done, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
