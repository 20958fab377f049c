"""A walking foot: the high-dynamics motion of a foot-mounted IMU, in closed form.

The trailer's stops are long and still and its turns slow; a foot's stances are short
(0.6 s) and never quite still, and its swings reach 4 g and 500 deg/s. A filter that
only met the trailer learns things a foot breaks (the stationarity detector agreeing
with every stay, zero rate at every stay); this motion is the simulator's way to show
it.

The foot walks ``route`` (``hal.sim.route``): it stands on the route at arc lengths
0, L, 2L, ... (L the ``stride``: how far one foot moves each swing) and swings from
one to the next along the route:

- swing k, ``swing`` s: the arc length s(t) = kL + L mj(τ), τ = (t - t_k) / swing,
  mj(τ) = 10 τ^3 - 15 τ^4 + 6 τ^5 (minimum jerk: speed, acceleration zero at both
  ends; peak speed 1.875 L / swing, peak acceleration 5.77 L / swing^2); the foot
  lifted by ``lift`` sin^4(π τ) above the route and pitched by
  -``pitch`` sin(2π τ) sin^2(π τ) (toe down at toe-off, up at heel strike); its heading
  the route's at s(t), so a tight bend of the route is a fast turn of the foot;
- stance, ``stance`` s: standing on the route, rocking heel to toe by ``rock``
  sin^4(π u) (u through the stance) and swaying by ``sway`` (m/s, rms) about the
  spot: the sensor's velocity at a stance is not zero, only small, and its rate is
  not the Earth's.

Every quantity is analytic, derivatives included; the truth is the route's r(s), its
tangent and curvature through the chain rule (``v = ṡ r' + ...``), the attitude
C = Rz(ψ) Ry(-θ) (roll 0), and the sensors read w_ib = w_eb + C^T ω and
f = C^T (a + 2 ω × v - g(r)), as for the trailer (``hal.sim.truth``). Marks: a go at
each swing's start, a stop at its end (where the foot is known to stand).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ins.attitude import dcm_from_euler, quat_from_euler
from ins.earth import Earth

from .route import Route
from .truth import Truth

_TWO_PI = 2.0 * math.pi
# the stance's sway: three incommensurate frequencies per axis (Hz) and their phases
_SWAY_HZ = np.array([[2.3, 3.7, 5.9], [2.9, 4.3, 6.7], [1.9, 3.1, 5.3]])
_SWAY_PHASE = np.array([[0.3, 1.7, 4.1], [2.2, 0.9, 5.0], [1.1, 3.6, 2.5]])


@dataclass(frozen=True)
class Gait:
    """How the foot walks (defaults: a brisk walk of 1.3 m/s)."""

    stride: float = 1.4  # m each swing carries the foot
    swing: float = 0.45  # s
    stance: float = 0.6  # s
    lift: float = 0.1  # m, the swing's apex
    pitch: float = 40.0  # deg, the swing's pitch amplitude
    rock: float = 4.0  # deg, the stance's heel-to-toe rock
    sway: float = 0.004  # m/s rms per axis, the stance's sway

    def __post_init__(self) -> None:
        for name in ("stride", "swing", "stance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"gait.{name}: must be > 0, got {getattr(self, name)!r}")
        for name in ("lift", "pitch", "rock", "sway"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"gait.{name}: must be >= 0, got {getattr(self, name)!r}")


class FootProfile:
    """The foot's walk over ``route``: ``align`` s standing before the first swing,
    as many swings of ``gait.stride`` as fit the route, ``final_stay`` s standing at
    the end. The face ``hal.sim`` takes of a profile: ``duration``, ``marks``,
    ``truth(route, earth, t)``."""

    def __init__(
        self, length: float, gait: Gait | None = None, align: float = 10.0, final_stay: float = 10.0
    ) -> None:
        self.gait = g = gait or Gait()
        self.length = float(length)
        self.steps = int(math.floor(self.length / g.stride + 1e-9))
        if self.steps < 1:
            raise ValueError(f"route of {length:.2f} m is shorter than one stride ({g.stride} m)")
        self.align, self.final_stay = float(align), float(final_stay)
        self.cycle = g.swing + g.stance
        # swing k from t0[k] to t0[k] + swing; stance k (after it) to t0[k + 1]
        self.t0 = self.align + self.cycle * np.arange(self.steps)

    @property
    def duration(self) -> float:
        return float(self.t0[-1] + self.gait.swing + self.final_stay)

    @property
    def marks(self) -> list[tuple[str, float]]:
        out = []
        for t in self.t0:
            out += [("go", float(t)), ("stop", float(t + self.gait.swing))]
        return out

    # ------------------------------------------------------------------ the motion
    def _phases(self, t: np.ndarray):
        """Per time: the step k whose swing or stance it is in, swinging or not, and
        the fraction τ of that swing (or u of the stance; of the standstill before the
        first swing and after the last one: 0)."""
        g = self.gait
        k = np.clip(np.searchsorted(self.t0, t, side="right") - 1, -1, self.steps - 1)
        since = t - self.t0[np.maximum(k, 0)]
        swinging = (k >= 0) & (since < g.swing)
        tau = np.where(swinging, since / g.swing, 0.0)
        u = np.where((k >= 0) & ~swinging & (k < self.steps - 1), (since - g.swing) / g.stance, 0.0)
        return k, swinging, np.clip(tau, 0.0, 1.0), np.clip(u, 0.0, 1.0)

    def truth(self, route: Route, earth: Earth, t) -> Truth:
        """Truth and ideal sensor signals at times ``t`` (s)."""
        g = self.gait
        t = np.asarray(t, dtype=float)
        k, swinging, tau, u = self._phases(t)
        sw = swinging.astype(float)
        T, L = g.swing, g.stride
        # arc length along the route and its time derivatives (min jerk in the swing)
        mj = tau**3 * (10 - 15 * tau + 6 * tau**2)
        mj1 = 30 * tau**2 * (1 - tau) ** 2
        mj2 = 60 * tau * (1 - 3 * tau + 2 * tau**2)
        s = L * (np.maximum(k, 0) + np.where(k >= 0, np.where(swinging, mj, 1.0), 0.0))
        s = np.minimum(s, self.length)
        sd = sw * L * mj1 / T
        sdd = sw * L * mj2 / T**2
        rs = route.evaluate(s)
        v = sd[:, None] * rs.tangent
        a = sdd[:, None] * rs.tangent + (sd**2)[:, None] * rs.dtangent
        r = rs.r.copy()
        # the swing's lift: lift sin^4(pi tau), along Z (its acceleration zero at both
        # ends too, as the min-jerk advance's: no step in the specific force)
        pt = math.pi * tau
        sn, cs = np.sin(pt), np.cos(pt)
        lz = g.lift * sn**4
        lz1 = 4 * g.lift * math.pi * sn**3 * cs / T
        lz2 = 4 * g.lift * math.pi**2 * (3 * sn**2 * cs**2 - sn**4) / T**2
        r[:, 2] += sw * lz
        v[:, 2] += sw * lz1
        a[:, 2] += sw * lz2
        # the stance's sway (zero at its ends: an envelope sin^2(pi u))
        stance = (~swinging) & (u > 0)
        if g.sway > 0 and stance.any():
            dp, dv, da = self._sway(t, u, stance)
            r += dp
            v += dv
            a += da
        # the foot's pitch relative to the route's grade: the swing's and the stance's
        # (each of them and its first two derivatives zero at the phase's ends: the rate
        # and its change are continuous, so an integrator sees no step)
        p = math.radians(g.pitch)
        ps = -p * np.sin(2 * pt) * sn**2
        ps1 = -p * math.pi * (2 * np.cos(2 * pt) * sn**2 + np.sin(2 * pt) * 2 * sn * cs) / T
        ro = math.radians(g.rock)
        pu = math.pi * u
        su, cu = np.sin(pu), np.cos(pu)
        rk = ro * su**4
        rk1 = 4 * ro * math.pi * su**3 * cu / g.stance
        st = stance.astype(float)
        theta = rs.pitch + sw * ps + st * rk
        theta_dot = sd * rs.pitch_s + sw * ps1 + st * rk1
        psi = rs.heading
        psi_dot = sd * rs.heading_s
        roll = np.zeros_like(t)
        C = dcm_from_euler(roll, theta, psi)
        w_eb_b = np.column_stack([psi_dot * np.sin(theta), -theta_dot, psi_dot * np.cos(theta)])
        omega = earth.omega
        w_ib_b = w_eb_b + np.einsum("nji,j->ni", C, omega)
        f_f = a + 2.0 * np.cross(omega, v) - earth.gravity(r)
        f_b = np.einsum("nji,nj->ni", C, f_f)
        return Truth(
            t=t,
            s=s,
            speed=np.linalg.norm(v, axis=1),
            r=r,
            v=v,
            a=a,
            q=quat_from_euler(roll, theta, psi),
            euler=np.column_stack([roll, theta, psi]),
            C=C,
            w_eb_b=w_eb_b,
            w_ib_b=w_ib_b,
            f_b=f_b,
            moving=swinging,
        )

    def _sway(self, t, u, stance):
        """The stance's sway: position, velocity, acceleration (n, 3), an envelope
        e(u) = sin^4(pi u) times sums of sines of ``_SWAY_HZ``, scaled to ``sway`` m/s
        rms at the envelope's peak."""
        g = self.gait
        w = _TWO_PI * _SWAY_HZ  # (3 axes, 3 sines) rad/s
        amp = g.sway * math.sqrt(2.0 / 3.0) / w  # each sine's velocity amplitude: rms sway
        ph = w[None] * t[:, None, None] + _SWAY_PHASE[None]
        x = (amp * np.sin(ph)).sum(-1)
        x1 = (amp * w * np.cos(ph)).sum(-1)
        x2 = (-amp * w**2 * np.sin(ph)).sum(-1)
        c = math.pi / g.stance
        su, cu = np.sin(math.pi * u), np.cos(math.pi * u)
        e = su**4
        e1 = 4 * c * su**3 * cu
        e2 = 4 * c**2 * (3 * su**2 * cu**2 - su**4)
        m = stance.astype(float)[:, None]
        return (
            m * e[:, None] * x,
            m * (e1[:, None] * x + e[:, None] * x1),
            m * (e2[:, None] * x + 2 * e1[:, None] * x1 + e[:, None] * x2),
        )
