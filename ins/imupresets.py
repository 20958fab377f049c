"""The IMU presets: the instruments insd knows by name, as IMU descriptions (docs/imu.md).

A preset triad (:class:`Preset`) is one instrument of its class. ``spec`` describes
the class (``ins.imu.SensorSpec``: its noise, bias wander, range, resolution and
bandwidth, and the bounds of its turn-on bias and calibration residuals); ``bias``,
``scale_factor`` and ``misalignment`` are the constant errors of the one unit the
simulator builds, within those bounds (the description's turn-on bias and bounds are
the largest of the unit's). These are the presets' only figures: ``hal.sim.sensors``
makes its sensor models of them, a navigator told a preset by name (``--imu mems``,
``[navigation.imu]``) gets its ``spec``, and :data:`PAPER_IMU`, every command's
default, is the paper's pair.

Each preset's ``about`` gives its figures' sources and says which are assumed. Units
as in ``ins.imu``: SI, accelerometer terms in m/s^2, gyro terms in rad/s.

About "resolution": the paper's 0.06 °/s (FOG) and 0.1 °/s (vibration gyro) are
resolutions of analogue-output sensors read by a 24-bit ADC. Read as a
quantisation step, 0.06 °/s would hide the Earth rate (0.004 °/s) and the FOG's
z bias entirely, yet the paper measured that bias to 0.001 °/s by averaging; so
the physical reading is a noise floor: the 1-sigma output noise within the
sensor's band. The presets take it so (``noise_density = resolution /
sqrt(pi * bandwidth)``), and quantise only at the ADC step (2 range / 2^24),
where the noise dithers it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ins.earth import G0
from ins.imu import DEG, ImuSpec, SensorSpec

ADC_BITS = 24
DEG_H = DEG / 3600.0  # rad/s per deg/h, the unit of a gyro's bias instability
UG = 1e-6 * G0  # m/s^2 per micro-g

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Preset:
    """One instrument of a class: the class's description and the unit's own constant
    errors, per axis x, y, z (``bias`` in the triad's unit q, ``scale_factor`` as
    fractions, ``misalignment`` (3, 3) rad, off-diagonal: row i is axis i's sensitivity
    to the other axes; a gyro's ``g_sensitivity`` (3, 3) rad/s per m/s^2, row i its
    axis i's rate per unit of specific force on each body axis; ``tempco`` (3,) q per
    kelvin, the bias's change with the sensor's temperature); ``about``: where the
    figures come from. The simulator's IMU description has neither of the last two: the
    navigator is not told of them, as a datasheet's typical values seldom reach one."""

    name: str
    spec: SensorSpec
    bias: Vec3 = (0.0, 0.0, 0.0)
    scale_factor: Vec3 = (0.0, 0.0, 0.0)
    misalignment: tuple[Vec3, Vec3, Vec3] = ((0.0,) * 3,) * 3
    about: str = field(default="", repr=False, compare=False)
    g_sensitivity: tuple[Vec3, Vec3, Vec3] = ((0.0,) * 3,) * 3
    tempco: Vec3 = (0.0, 0.0, 0.0)


def _preset(
    name: str,
    about: str,
    bias=(0.0,) * 3,
    scale_factor=(0.0,) * 3,
    misalignment=((0.0,) * 3,) * 3,
    g_sensitivity=((0.0,) * 3,) * 3,
    tempco=(0.0,) * 3,
    **spec,
) -> Preset:
    """A preset of the unit's errors and the class's other figures (``SensorSpec``'s
    keys); the class's turn-on bias and residual bounds are the largest of the unit's."""
    bias = tuple(float(b) for b in bias)
    scale_factor = tuple(float(s) for s in scale_factor)
    misalignment = tuple(
        tuple(0.0 if i == j else float(m) for j, m in enumerate(row))
        for i, row in enumerate(misalignment)
    )
    spec = SensorSpec(
        turn_on_bias=max(abs(b) for b in bias),
        scale_factor=max(abs(s) for s in scale_factor),
        misalignment=max(abs(m) for row in misalignment for m in row),
        **spec,
    )
    g = tuple(tuple(float(v) for v in row) for row in g_sensitivity)
    return Preset(
        name, spec, bias, scale_factor, misalignment, about, g, tuple(float(v) for v in tempco)
    )


def _adc_step(full_range: float) -> float:
    """One count of the 24-bit ADC over +-``full_range``."""
    return 2.0 * full_range / 2**ADC_BITS


def _count(full_range: float, bits: int = 16) -> float:
    """One count of a ``bits``-bit output over +-``full_range``."""
    return 2.0 * full_range / 2**bits


def _from_resolution(sigma: float, bandwidth: float) -> float:
    """Noise density (q/sqrt(Hz)) whose output through a first-order filter at
    ``bandwidth`` Hz has 1-sigma ``sigma``: sigma^2 = N^2 pi f_c."""
    return sigma / math.sqrt(math.pi * bandwidth)


JA5V = _preset(
    "ja5v",
    about="""\
JA-5V servo accelerometer triad (paper table 1 and table 4).

From the paper: biases 0.005, 0.020, -0.002 m/s² (table 4); range ±2 G;
resolution < 1e-4 G "with LP filter", read as the 1-sigma output noise in the
band of that filter. Assumed: the LP filter (the anti-alias filter ahead of
the 500 Hz ADC) at 50 Hz, hence noise density 1e-4 G/sqrt(pi*50) = 8 µg/√Hz,
typical of a servo (force-balance) accelerometer; bias instability 20 µg over
a 300 s correlation time, typical of the class over minutes; scale-factor
residual after calibrating the 5 V/G ±3% sensitivity: ≤0.1%; misalignment
≤0.5 mrad (mounting of the hand-built box, plus the < 0.01% lateral
sensitivity of table 1); quantisation at the 24-bit ADC step over ±2 G.
""",
    bias=(0.005, 0.020, -0.002),
    bias_instability=20e-6 * G0,
    bias_tau=300.0,
    noise_density=_from_resolution(1e-4 * G0, 50.0),
    scale_factor=(8e-4, -5e-4, 3e-4),
    misalignment=((0, 3e-4, -2e-4), (-4e-4, 0, 5e-4), (2e-4, -3e-4, 0)),
    bandwidth=50.0,
    resolution=_adc_step(2.0 * G0),
    range=2.0 * G0,
)

FOG = _preset(
    "fog",
    about="""\
JG-35FD fiber-optic gyro triad (paper table 3 and table 4).

From the paper: biases 0.053, 0.018, 0.004 °/s (table 4); DC-20 Hz (first
order at 20 Hz); range ±90 °/s; resolution 0.06 °/s, read as the 1-sigma output
noise within the 20 Hz band (see the module note), hence noise density
0.06/sqrt(pi*20) = 0.0076 °/s/√Hz = 0.45 °/√h, a plausible angle random walk
for an open-loop FOG of this class. Assumed: bias instability 3 °/h over 100 s
(typical of low-grade open-loop FOGs, 1-10 °/h); scale-factor residual ≤0.1%;
misalignment ≤1 mrad (mounting); quantisation at the 24-bit ADC step.
""",
    bias=(0.053 * DEG, 0.018 * DEG, 0.004 * DEG),
    bias_instability=3.0 / 3600.0 * DEG,
    bias_tau=100.0,
    noise_density=_from_resolution(0.06 * DEG, 20.0),
    scale_factor=(5e-4, -8e-4, 1e-3),
    misalignment=((0, 8e-4, -5e-4), (-6e-4, 0, 1e-3), (4e-4, -7e-4, 0)),
    bandwidth=20.0,
    resolution=_adc_step(90.0 * DEG),
    range=90.0 * DEG,
)

VIBRATION_GYRO = _preset(
    "vibration",
    about="""\
ENV-05A piezoelectric vibrating gyro triad (paper table 2 and table 4).

From the paper: biases 0.788, 0.639, 0.082 °/s (table 4); DC-7 Hz (first order
at 7 Hz); range ±90 °/s; resolution 0.1 °/s, read as the 1-sigma output noise
within the 7 Hz band, hence 0.1/sqrt(pi*7) = 0.021 °/s/√Hz = 1.3 °/√h.
Assumed: bias instability 0.03 °/s over 100 s (vibrating gyros of this class
drift with temperature by far more; over a few minutes at constant
temperature a few hundredths of °/s); scale-factor residual ≤1% after
calibration (its sensitivity tolerance is tens of percent); misalignment and
cross-axis sensitivity ≤5 mrad; quantisation at the 24-bit ADC step.
""",
    bias=(0.788 * DEG, 0.639 * DEG, 0.082 * DEG),
    bias_instability=0.03 * DEG,
    bias_tau=100.0,
    noise_density=_from_resolution(0.1 * DEG, 7.0),
    scale_factor=(1e-2, -7e-3, 5e-3),
    misalignment=((0, 4e-3, -3e-3), (-5e-3, 0, 2e-3), (3e-3, -4e-3, 0)),
    bandwidth=7.0,
    resolution=_adc_step(90.0 * DEG),
    range=90.0 * DEG,
)

MEMS_ACCEL = _preset(
    "mems",
    about="""\
Consumer 6-axis MEMS accelerometer triad, the BMI160 / ICM-20602 class.

From the datasheets: output noise density 180 µg/√Hz (BMI160, typical; the
ICM-20602 gives 100 µg/√Hz), taken at the class's worse figure; range ±16 g, the
largest full-scale setting of both, with a 16-bit output, hence one count
2 × 16 g / 2^16 = 0.49 mg; turn-on bias: one instrument's, 25-35 mg per axis,
within the BMI160's zero-g offset of ±40 mg (typical).
Assumed (no datasheet gives them): bias instability 40 µg (the class measures
tens of µg at the Allan minimum) as a Gauss-Markov wander over 200 s; rate
random walk 1 µg/√s; output low-pass first order at 80 Hz, the order of both
chips' filters at a 200 Hz output data rate; scale-factor residual ≤1% and
misalignment (with cross-axis sensitivity) ≤10 mrad, the order of the chips'
sensitivity and cross-axis tolerances, since a consumer chip is seldom
calibrated.
Simulated only (the navigator's description has no such term): the zero-g
offset's temperature drift, ±1 mg/K (BMI160, typical), the unit's 0.6-1.0 mg/K
per axis, which the simulator applies with ``--warm-up K``.
""",
    bias=(0.25, -0.35, 0.30),
    rate_random_walk=1.0 * UG,
    bias_instability=40.0 * UG,
    bias_tau=200.0,
    noise_density=180.0 * UG,
    scale_factor=(6e-3, -8e-3, 1e-2),
    misalignment=((0, 6e-3, -4e-3), (-8e-3, 0, 1e-2), (5e-3, -7e-3, 0)),
    bandwidth=80.0,
    resolution=_count(16.0 * G0),
    range=16.0 * G0,
    tempco=(0.6e-3 * G0, -1.0e-3 * G0, 0.8e-3 * G0),
)

MEMS_GYRO = _preset(
    "mems",
    about="""\
Consumer 6-axis MEMS gyro triad, the BMI160 / ICM-20602 class.

From the datasheets: output noise density 0.007 °/s/√Hz (BMI160, typical; the
ICM-20602 gives 0.004), taken at the class's worse figure, an angle random walk
of 0.007 × 60 = 0.42 °/√h; range ±2000 °/s with a 16-bit output (16.4 LSB per
°/s), hence one count 0.061 °/s; scale-factor error ≤1% (ICM-20602
"sensitivity error" ±1%); turn-on bias: one instrument's, 0.3-0.8 °/s per axis,
within the BMI160's zero-rate offset of ±3 °/s (typical).
Assumed (no datasheet gives them): bias instability 5 °/h (the class measures a
few °/h at the Allan minimum) as a Gauss-Markov wander over 100 s; rate random
walk 5 °/h/√h; output low-pass first order at 75 Hz, the order of both chips'
filters at a 200 Hz output data rate; misalignment with cross-axis sensitivity
≤10 mrad.
Simulated only (the navigator's description has no such terms): the rate's
sensitivity to acceleration, 0.1 °/s/g (BMI160, typical, all three axes), the
unit's 0.02-0.1 °/s/g per element; the zero-rate offset's temperature drift,
±0.05 °/s/K (BMI160, typical), the unit's 0.03-0.05 °/s/K per axis, applied with
``--warm-up K``.
""",
    bias=(0.5 * DEG, -0.8 * DEG, 0.3 * DEG),
    rate_random_walk=5.0 * DEG_H / 60.0,
    bias_instability=5.0 * DEG_H,
    bias_tau=100.0,
    noise_density=0.007 * DEG,
    scale_factor=(7e-3, -1e-2, 5e-3),
    misalignment=((0, 7e-3, -5e-3), (-6e-3, 0, 1e-2), (4e-3, -9e-3, 0)),
    bandwidth=75.0,
    resolution=_count(2000.0 * DEG),
    range=2000.0 * DEG,
    g_sensitivity=tuple(
        tuple(v * DEG / G0 for v in row)
        for row in ((0.06, -0.03, 0.1), (0.04, 0.08, -0.05), (-0.02, 0.05, 0.07))
    ),
    tempco=(0.03 * DEG, -0.05 * DEG, 0.04 * DEG),
)

TACTICAL_ACCEL = _preset(
    "tactical",
    about="""\
Tactical-grade accelerometer triad of a 1 °/h MEMS/FOG IMU (STIM300 class).

From the STIM300 datasheet (10 g accelerometers): velocity random walk
0.06 m/s/√h, i.e. a noise density of 0.06/60 = 1e-3 m/s²/√Hz (102 µg/√Hz);
bias instability 0.05 mg, taken as the Gauss-Markov sigma as the other presets
take their figures; bias on/off repeatability ±0.75 mg, of which the turn-on
bias, 0.4-0.7 mg per axis, is one instrument's draw; scale-factor accuracy
300 ppm; misalignment 1 mrad; range ±10 g.
Assumed: the bias instability's correlation time 300 s; rate random walk
0.2 µg/√s; output low-pass first order at 66 Hz (one of the unit's settable
-3 dB frequencies, low enough that the simulated output, sampled at 500 Hz,
keeps its low-frequency density within 3 %); quantisation at the 24-bit ADC
step over ±10 g.
""",
    bias=(0.5 * 1e-3 * G0, -0.7 * 1e-3 * G0, 0.4 * 1e-3 * G0),
    rate_random_walk=0.2 * UG,
    bias_instability=0.05e-3 * G0,
    bias_tau=300.0,
    noise_density=0.06 / 60.0,
    scale_factor=(3e-4, -2e-4, 2.5e-4),
    misalignment=((0, 8e-4, -5e-4), (-6e-4, 0, 1e-3), (4e-4, -7e-4, 0)),
    bandwidth=66.0,
    resolution=_adc_step(10.0 * G0),
    range=10.0 * G0,
)

TACTICAL_GYRO = _preset(
    "tactical",
    about="""\
Tactical-grade gyro triad of the 1 °/h MEMS/FOG class (STIM300, HG1700).

Bias instability 1 °/h, the class's figure (the STIM300 datasheet gives 0.5 °/h),
as a Gauss-Markov wander. From the STIM300 datasheet: angle random walk
0.15 °/√h, i.e. a noise density of 0.15/60 = 0.0025 °/s/√Hz; scale-factor
accuracy 500 ppm; misalignment 1 mrad; range ±400 °/s.
Assumed: the bias instability's correlation time 300 s; turn-on bias 3-6 °/h
per axis (the datasheet bounds the bias only by its ±250 °/h range); rate random
walk 0.3 °/h/√h; output low-pass first order at 66 Hz; quantisation at the
24-bit ADC step over ±400 °/s.
""",
    bias=(5.0 * DEG_H, -4.0 * DEG_H, 6.0 * DEG_H),
    rate_random_walk=0.3 * DEG_H / 60.0,
    bias_instability=1.0 * DEG_H,
    bias_tau=300.0,
    noise_density=0.15 / 60.0 * DEG,
    scale_factor=(5e-4, -3e-4, 4e-4),
    misalignment=((0, 8e-4, -5e-4), (-6e-4, 0, 1e-3), (4e-4, -7e-4, 0)),
    bandwidth=66.0,
    resolution=_adc_step(400.0 * DEG),
    range=400.0 * DEG,
)

PERFECT = _preset(
    "perfect", about="No errors at all: the output is the ideal signal.", noise_density=0.0
)

ACCELEROMETERS = {"ja5v": JA5V, "mems": MEMS_ACCEL, "tactical": TACTICAL_ACCEL, "perfect": PERFECT}
GYROS = {
    "fog": FOG,
    "vibration": VIBRATION_GYRO,
    "mems": MEMS_GYRO,
    "tactical": TACTICAL_GYRO,
    "perfect": PERFECT,
}
PRESETS = {"accel": ACCELEROMETERS, "gyro": GYROS}
_WHAT = {"accel": "accelerometer", "gyro": "gyro"}


def preset(kind: str, name: str) -> Preset:
    """The ``kind`` ("accel" or "gyro") preset called ``name``; ValueError naming the
    presets there are."""
    presets = PRESETS[kind]
    try:
        return presets[str(name)]
    except KeyError:
        raise ValueError(
            f"unknown {_WHAT[kind]} preset {name!r} (have: {sorted(presets)})"
        ) from None


def preset_spec(accel: str = "ja5v", gyro: str = "fog") -> ImuSpec:
    """The IMU description of a pair of presets, named ``accel+gyro``."""
    return ImuSpec(
        name=f"{accel}+{gyro}", accel=preset("accel", accel).spec, gyro=preset("gyro", gyro).spec
    )


PAPER_IMU = preset_spec("ja5v", "fog")
"""The paper's instrument (JA-5V accelerometers, JG-35FD fiber-optic gyros), the default
of every command: a CSV or recording carries no description, and the study's sensors
are these."""
