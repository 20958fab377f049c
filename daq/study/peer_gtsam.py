"""The peer of the adjustment study: a GTSAM factor-graph smoother over a whole survey,
on the table ``insd simulate --known-ends --out`` writes (samples, marks, truth).

A script of its own, importing nothing of insd (numpy and gtsam only), run in-process
where gtsam imports or in a Python that has it (``pip install gtsam==4.3.0``) as

    python peer_gtsam.py JOB.json

JOB.json: {"table": CSV, "latitude": deg, "heading": deg clockwise from X, "heading_sigma":
deg, "known": [[t s, x, y, z m, sigma m]], "imu": {"accel_noise", "gyro_noise" (per
sqrt(Hz)), "accel_walk", "gyro_walk" (per sqrt(s)), "accel_bias", "gyro_bias" (turn-on
1-sigma)}, "keyframe_s"}. What it prints: one JSON object, {"gtsam", "keyframes",
"seconds", "stops": [[t_stop, t_go, x, y, z], ...] (each stay's mean keyframe position,
fixed frame m), "peak_rss_mb"}.

The graph, in insd's fixed frame (X north, Y west, Z up; GTSAM's Z-up gravity, the
magnitude the alignment measures; the Earth's rate as its ``omegaCoriolis``):
- ``CombinedImuFactor`` (preintegration, the biases a random walk) between keyframes
  every ``keyframe_s`` s;
- in every stay (the marks; 0.3 s after the stop to 0.1 s before the go) a zero-velocity
  prior at each keyframe and a tight identity ``BetweenFactorPose3`` between its
  consecutive keyframes (zero velocity and zero rate, as insd's ZUPT and ZARU);
- the start: a pose prior at the origin, levelled from the alignment's mean specific
  force, the heading given (its sigma); the biases' turn-on priors;
- each known point a ``GPSFactor`` at the keyframe at its time.
Solved incrementally (ISAM2, each keyframe's guess predicted from the estimate so far,
as GTSAM's own IMU examples do: a batch started from the dead-reckoned guess of a
10-minute traverse does not converge), then relinearised to convergence at the end.
"""

from __future__ import annotations

import csv
import json
import math
import resource
import sys
import time

import numpy as np

OMEGA_E = 7.292115e-5  # rad/s
ZUPT_SIGMA = 2e-3  # m/s
STILL_SIGMA = (2e-5, 2e-4)  # rad, m between two keyframes of a stay


def read_table(path: str) -> dict:
    """The columns the peer reads, as arrays; the marks as [(kind, t)]."""
    want = ("t", "ax", "ay", "az", "gx", "gy", "gz")
    with open(path, newline="") as fh:
        rd = csv.reader(fh)
        head = next(rd)
        idx = [head.index(c) for c in want]
        im = head.index("mark")
        vals, marks = [], []
        for row in rd:
            vals.append([float(row[i]) for i in idx])
            if row[im]:
                marks.append((row[im], vals[-1][0]))
    a = np.array(vals)
    return {"t": a[:, 0], "acc": a[:, 1:4], "gyr": a[:, 4:7], "marks": marks}


def run(job: dict) -> dict:
    import gtsam
    from gtsam.symbol_shorthand import B, V, X

    t0 = time.perf_counter()
    d = read_table(job["table"])
    t, acc, gyr = d["t"], d["acc"], d["gyr"]
    gos = [tm for k, tm in d["marks"] if k == "go"]
    stops = [tm for k, tm in d["marks"] if k == "stop"]
    stays = [(0.0, gos[0])] + list(zip(stops, gos[1:] + [float(t[-1])], strict=True))
    lat = math.radians(job["latitude"])
    w_ie = np.array([OMEGA_E * math.cos(lat), 0.0, OMEGA_E * math.sin(lat)])

    # levelled from the alignment, the heading given
    al = t < gos[0] - 0.5
    f0 = acc[al].mean(axis=0)
    g = float(np.linalg.norm(f0))
    roll = math.atan2(f0[1], f0[2])
    pitch = math.atan2(-f0[0], math.hypot(f0[1], f0[2]))
    r0 = gtsam.Rot3.Ypr(-math.radians(job["heading"]), pitch, roll)
    wb0 = gyr[al].mean(axis=0) - r0.unrotate(gtsam.Point3(*w_ie))
    imu = job["imu"]
    p = gtsam.PreintegrationCombinedParams.MakeSharedU(g)
    p.setAccelerometerCovariance(np.eye(3) * imu["accel_noise"] ** 2)
    p.setGyroscopeCovariance(np.eye(3) * imu["gyro_noise"] ** 2)
    p.setIntegrationCovariance(np.eye(3) * 1e-10)
    p.setBiasAccCovariance(np.eye(3) * imu["accel_walk"] ** 2)
    p.setBiasOmegaCovariance(np.eye(3) * imu["gyro_walk"] ** 2)
    p.setOmegaCoriolis(w_ie)

    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    pose0 = gtsam.Pose3(r0, gtsam.Point3(0.0, 0.0, 0.0))
    hs = math.radians(job["heading_sigma"])
    graph.add(
        gtsam.PriorFactorPose3(
            X(0), pose0, gtsam.noiseModel.Diagonal.Sigmas(np.array([0.02, 0.02, hs] + [1e-3] * 3))
        )
    )
    graph.add(gtsam.PriorFactorVector(V(0), np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)))
    bias0 = gtsam.imuBias.ConstantBias(np.zeros(3), wb0)
    graph.add(
        gtsam.PriorFactorConstantBias(
            B(0),
            bias0,
            gtsam.noiseModel.Diagonal.Sigmas(
                np.array([imu["accel_bias"]] * 3 + [imu["gyro_bias"]] * 3)
            ),
        )
    )
    for key, v in ((X(0), pose0), (V(0), np.zeros(3)), (B(0), bias0)):
        init.insert(key, v)
    ip = gtsam.ISAM2Params()
    ip.setFactorization("QR")  # the stays' tight factors: Cholesky finds them indeterminate
    isam = gtsam.ISAM2(ip)
    isam.update(graph, init)
    graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
    bias = bias0

    def stay_of(tm):
        for j, (a, b) in enumerate(stays):
            if a + 0.3 <= tm <= b - 0.1:
                return j
        return None

    zupt = gtsam.noiseModel.Isotropic.Sigma(3, ZUPT_SIGMA)
    still = gtsam.noiseModel.Diagonal.Sigmas(np.array([STILL_SIGMA[0]] * 3 + [STILL_SIGMA[1]] * 3))
    known = sorted(job.get("known", []))
    at_known = {int(np.searchsorted(t, k[0])): k for k in known}
    pim = gtsam.PreintegratedCombinedMeasurements(p, bias)
    nav = gtsam.NavState(pose0, np.zeros(3))
    key_t, k, next_t, last_stay = [float(t[0])], 0, t[0] + job["keyframe_s"], stay_of(t[0])
    for i in range(1, len(t)):
        pim.integrateMeasurement(acc[i - 1], gyr[i - 1], t[i] - t[i - 1])
        if t[i] + 1e-9 < next_t and i not in at_known:
            continue
        k += 1
        graph.add(gtsam.CombinedImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(k - 1), B(k), pim))
        pred = pim.predict(nav, bias)
        for key, v in ((X(k), pred.pose()), (V(k), pred.velocity()), (B(k), bias)):
            init.insert(key, v)
        s = stay_of(t[i])
        if s is not None:
            graph.add(gtsam.PriorFactorVector(V(k), np.zeros(3), zupt))
            if s == last_stay:
                graph.add(gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(), still))
        if i in at_known:
            _, x, y, z, sig = at_known[i]
            noise = gtsam.noiseModel.Isotropic.Sigma(3, sig)
            graph.add(gtsam.GPSFactor(X(k), gtsam.Point3(x, y, z), noise))
        last_stay = s
        isam.update(graph, init)
        graph, init = gtsam.NonlinearFactorGraph(), gtsam.Values()
        nav = gtsam.NavState(isam.calculateEstimatePose3(X(k)), isam.calculateEstimateVector(V(k)))
        bias = isam.calculateEstimateConstantBias(B(k))
        pim.resetIntegrationAndSetBias(bias)
        key_t.append(float(t[i]))
        next_t = t[i] + job["keyframe_s"]
    for _ in range(5):  # the closure's relinearisation, to convergence
        isam.update()
    res = isam.calculateEstimate()
    pos = np.array([res.atPose3(X(j)).translation() for j in range(k + 1)])
    kt = np.array(key_t)
    out = []
    for a, b in stays[1:]:
        sel = (kt >= a + 0.3) & (kt <= b - 0.1)
        if sel.any():
            out.append([a, b, *pos[sel].mean(axis=0).tolist()])
    return {
        "gtsam": getattr(gtsam, "__version__", "4.3.0"),
        "keyframes": k + 1,
        "seconds": time.perf_counter() - t0,
        "stops": out,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


if __name__ == "__main__":
    with open(sys.argv[1]) as fh:
        print(json.dumps(run(json.load(fh))))
