"""Truth of a simulated survey and the ideal inertial signals it implies.

Everything is analytic in time: the route gives r(s), dr/ds, d²r/ds², heading
ψ(s), pitch θ(s) and their s-derivatives in closed form (or quadrature at 1e-12 m),
the profile gives s(t), ṡ, s̈, and the chain rule gives

    v = ṡ r',  a = s̈ r' + ṡ² r'',  ψ̇ = ṡ ψ',  θ̇ = ṡ θ'.

Attitude: roll 0 (no crossfall), pitch θ = atan(grade), yaw ψ = plan heading, so
C_b^f = Rz(ψ) Ry(-θ) and the body rate relative to the fixed frame is

    w_eb^b = (ψ̇ sin θ, -θ̇, ψ̇ cos θ).

The fixed frame turns with the Earth, so ideal sensors read

    w_ib^b = w_eb^b + C_f^b ω,   f^b = C_f^b (a + 2 ω × v - g(r)),

ω the Earth rate and g(r) the gravity field (with centrifugal) of ``ins.earth``.
No finite differences: a perfect strap-down mechanization of these samples
reproduces r, v and C to its own integration error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ins.attitude import dcm_from_euler, quat_from_euler
from ins.earth import Earth

from .profile import Profile
from .route import Route


@dataclass(frozen=True)
class Truth:
    """True motion at sample times ``t`` (s), n samples, fixed frame Σ(XYZ).

    ``s`` (n,) inclined distance along the route, m; ``speed`` (n,) ds/dt, m/s;
    ``r``, ``v``, ``a`` (n,3) position m, velocity m/s, acceleration m/s² relative
    to the fixed frame; ``q`` (n,4) quaternion [w,x,y,z] of C_b^f; ``euler`` (n,3)
    roll, pitch, yaw rad; ``C`` (n,3,3) C_b^f; ``w_eb_b`` (n,3) body rate relative
    to Σ(XYZ) in body axes, rad/s; ``w_ib_b`` (n,3) ideal gyro output (with the
    Earth rate), rad/s; ``f_b`` (n,3) ideal accelerometer output (specific force,
    body axes), m/s²; ``moving`` (n,) True strictly between a go and its stop.
    """

    t: np.ndarray
    s: np.ndarray
    speed: np.ndarray
    r: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q: np.ndarray
    euler: np.ndarray
    C: np.ndarray
    w_eb_b: np.ndarray
    w_ib_b: np.ndarray
    f_b: np.ndarray
    moving: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def compute_truth(route: Route, profile: Profile, earth: Earth, t: np.ndarray) -> Truth:
    """Truth and ideal sensor signals of ``route`` driven by ``profile`` at times ``t``."""
    t = np.asarray(t, dtype=float)
    m = profile.evaluate(t)
    g = route.evaluate(m.s)
    sd, sdd = m.s_dot[:, None], m.s_ddot[:, None]
    v = sd * g.tangent
    a = sdd * g.tangent + sd**2 * g.dtangent
    psi_dot = m.s_dot * g.heading_s
    theta_dot = m.s_dot * g.pitch_s
    roll = np.zeros_like(t)
    euler = np.column_stack([roll, g.pitch, g.heading])
    C = dcm_from_euler(roll, g.pitch, g.heading)
    w_eb_b = np.column_stack([psi_dot * np.sin(g.pitch), -theta_dot, psi_dot * np.cos(g.pitch)])
    omega = earth.omega
    w_ib_b = w_eb_b + np.einsum("nji,j->ni", C, omega)
    f_f = a + 2.0 * np.cross(omega, v) - earth.gravity(g.r)
    f_b = np.einsum("nji,nj->ni", C, f_f)
    return Truth(
        t=t,
        s=m.s,
        speed=m.s_dot,
        r=g.r,
        v=v,
        a=a,
        q=quat_from_euler(roll, g.pitch, g.heading),
        euler=euler,
        C=C,
        w_eb_b=w_eb_b,
        w_ib_b=w_ib_b,
        f_b=f_b,
        moving=m.moving,
    )
