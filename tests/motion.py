"""Analytic motions and the perfect sensor readings they cause, for testing the
mechanization against closed-form truth (fixed frame, SI)."""

from __future__ import annotations

import numpy as np

from ins.attitude import dcm_from_euler, quat_from_euler
from ins.earth import Earth

RATE = 500.0


def sensors(t, pos, vel, acc, dcm, w_eb_b, earth: Earth, coriolis=True) -> np.ndarray:
    """(n, 7) samples: f_b = C^T (a + 2 Ω x v - g(r)), w_b = w_eb_b + C^T Ω."""
    c_fb = np.transpose(dcm, (0, 2, 1))
    f_f = acc + coriolis * 2.0 * np.cross(earth.omega, vel) - earth.gravity(pos)
    f_b = np.einsum("nij,nj->ni", c_fb, f_f)
    w_b = w_eb_b + c_fb @ earth.omega
    return np.column_stack([t, f_b, w_b])


def rest(duration, earth, roll=0.0, pitch=0.0, yaw=0.0, t0=0.0, at=(0.0, 0.0, 0.0)):
    t = t0 + np.arange(int(round(duration * RATE)) + 1) / RATE
    n = len(t)
    c = np.broadcast_to(dcm_from_euler(roll, pitch, yaw), (n, 3, 3))
    z = np.zeros((n, 3))
    return sensors(t, z + np.asarray(at), z, z, c, z, earth)


def straight(duration, accel, earth, pitch=0.0, yaw=0.0, t0=0.0, v0=0.0, coriolis=True, s0=0.0):
    """Constant acceleration ``accel`` along the body x axis, on a slope ``pitch``."""
    t = np.arange(int(round(duration * RATE)) + 1) / RATE
    n = len(t)
    c = dcm_from_euler(0.0, pitch, yaw)
    axis = c[:, 0]
    s = s0 + v0 * t + 0.5 * accel * t * t
    pos, vel = s[:, None] * axis, (v0 + accel * t)[:, None] * axis
    acc = np.broadcast_to(accel * axis, (n, 3))
    truth = {"t": t + t0, "pos": pos, "vel": vel, "quat": quat_from_euler(0.0, pitch, yaw)}
    c = np.broadcast_to(c, (n, 3, 3))
    return sensors(t + t0, pos, vel, acc, c, np.zeros((n, 3)), earth, coriolis), truth


def turn(duration, speed, yaw_rate, earth, t0=0.0):
    """A level circle at constant ``speed`` (m/s) turning at ``yaw_rate`` (rad/s,
    positive toward west), starting at the origin heading north."""
    t = np.arange(int(round(duration * RATE)) + 1) / RATE
    n = len(t)
    psi = yaw_rate * t
    rad = speed / yaw_rate
    pos = np.column_stack([rad * np.sin(psi), rad * (1 - np.cos(psi)), np.zeros(n)])
    vel = speed * np.column_stack([np.cos(psi), np.sin(psi), np.zeros(n)])
    acc = speed * yaw_rate * np.column_stack([-np.sin(psi), np.cos(psi), np.zeros(n)])
    c = dcm_from_euler(np.zeros(n), np.zeros(n), psi)
    w = np.column_stack([np.zeros(n), np.zeros(n), np.full(n, yaw_rate)])
    truth = {"t": t + t0, "pos": pos, "vel": vel, "quat": quat_from_euler(0.0, 0.0, psi)}
    return sensors(t + t0, pos, vel, acc, c, w, earth), truth


def spin(duration, angle, earth, t0=0.0, yaw0=0.0):
    """Turn in place by ``angle`` (rad, about Z) over ``duration``, smoothly."""
    t = np.arange(int(round(duration * RATE)) + 1) / RATE
    n = len(t)
    x = np.pi * t / duration
    psi = yaw0 + angle * (1 - np.cos(x)) / 2
    rate = angle * np.pi / duration * np.sin(x) / 2
    c = dcm_from_euler(np.zeros(n), np.zeros(n), psi)
    z = np.zeros((n, 3))
    w = np.column_stack([z[:, :2], rate])
    return sensors(t + t0, z, z, z, c, w, earth)


def chain(*blocks):
    """Concatenate sample blocks, each re-timed to follow the previous at RATE."""
    out, t_next = [], 0.0
    for b in blocks:
        b = b.copy()
        b[:, 0] += t_next - b[0, 0]
        out.append(b)
        t_next = b[-1, 0] + 1.0 / RATE
    return np.vstack(out)
