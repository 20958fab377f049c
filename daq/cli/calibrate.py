"""``insd calibrate accel|gyro``: fit the calibration file from a board or a recording.

    insd calibrate accel --port /dev/serial/by-id/usb-insd_ADC6-if00 -o calibration.toml
    insd calibrate accel --from session.npz --latitude 35.69
    insd calibrate accel --fake                 # a simulated board with known errors
    insd calibrate gyro --from turn.npz --axis z --angle 360
    insd calibrate gyro --port /dev/serial/by-id/... --bias-only

On a live board the accelerometer procedure is guided: it names the face to put up,
shows progress while it collects, and repeats a face if the board was not still or the
wrong face was up. Recordings: ``.npz`` with ``counts`` (n, nch) (optionally
``rate_hz``), ``.npy`` counts, or a binary-protocol byte log (``.bin``).
"""

from __future__ import annotations

import math
import sys
import time

from daq.post.calsession import (
    FACE_WORDS,
    collect,
    fake_counts,
    guided_six_position,
    load_recording,
)
from hal.calfit import CalibrationError, fit_accel_from_counts, fit_gyro_bias, fit_gyro_scale
from hal.calibration import Calibration
from hal.frames import DEFAULT_RATE_HZ
from ins.earth import G0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="fit accelerometer / gyro calibration, measure the noise"
    )
    sub = p.add_subparsers(dest="sensor", metavar="SENSOR", required=True)
    n = sub.add_parser(
        "noise",
        help="the IMU's noise terms from a standstill (Allan "
        "deviation): writes the IMU TOML of docs/imu.md",
        description="Measure the noise of a box standing still (1 to 12 "
        "hours, after its warm-up): the overlapping Allan deviation of each "
        "channel, the white noise, bias instability and rate random walk "
        "fitted with their confidence, the IMU TOML and the Allan plot.",
    )
    n.add_argument(
        "source", help="a CSV (t, ax, ay, az, gx, gy, gz) or a recording directory of insd run"
    )
    n.add_argument("-o", "--output", metavar="FILE.toml", help="write the IMU description")
    n.add_argument("--name", help="the IMU's name in the TOML (default: the source's)")
    n.add_argument(
        "--base",
        help="the figures a standstill cannot give (turn-on bias, "
        "residual bounds, range, resolution, bandwidth) from this IMU TOML or "
        "preset, as --imu takes them (ja5v+fog, mems), or one triad's (fog: the "
        "gyros only) (default: left out)",
    )
    n.add_argument("--plot", metavar="FILE.png", help="draw the Allan deviation")
    n.add_argument(
        "--rate",
        type=float,
        help="sample rate, Hz (default: from the time column, which must agree with it to 1 %%)",
    )
    n.add_argument(
        "--tau-min", type=float, default=1.0, help="shortest tau fitted, s (default: %(default)s)"
    )
    n.set_defaults(func=noise)
    for name, hlp in (("accel", "six-position accelerometer fit"), ("gyro", "gyro bias / scale")):
        q = sub.add_parser(name, help=hlp)
        src = q.add_mutually_exclusive_group(required=True)
        src.add_argument(
            "--port", help="live serial board (binary protocol), e.g. /dev/serial/by-id/..."
        )
        src.add_argument(
            "--from", dest="recording", help="recording: .npz / .npy counts or .bin log"
        )
        src.add_argument("--fake", action="store_true", help="a simulated board with known errors")
        q.add_argument("--baud", type=int, default=460800, help="live: the serial line's baud")
        q.add_argument(
            "--rate",
            type=float,
            default=DEFAULT_RATE_HZ,
            help="sample rate, Hz (default: %(default)s)",
        )
        q.add_argument(
            "--calibration", help="start from this TOML (default: the nominal calibration)"
        )
        q.add_argument("-o", "--output", help="write the fitted calibration here")
        q.add_argument("--seconds", type=float, default=5.0, help="live: seconds to collect")
        q.add_argument("--yes", action="store_true", help="live: do not wait for Enter")
        if name == "accel":
            g = q.add_mutually_exclusive_group()
            g.add_argument("--g-local", type=float, help="local gravity, m/s^2")
            g.add_argument("--latitude", type=float, help="degrees; local gravity from it")
        else:
            q.add_argument(
                "--axis", default="z", choices=["x", "y", "z"], help="the body axis turned about"
            )
            q.add_argument("--angle", type=float, default=360.0, help="turn, deg (right-handed)")
            q.add_argument("--bias-only", action="store_true", help="standstill bias only")
        q.set_defaults(func=run)


def _g_local(args) -> float:
    if getattr(args, "g_local", None):
        return args.g_local
    if getattr(args, "latitude", None) is not None:
        from ins.earth import normal_gravity

        return normal_gravity(math.radians(args.latitude))
    return G0


def _bar(fraction: float) -> None:
    bar = int(30 * fraction)
    end = "\n" if fraction >= 1.0 else ""
    print(f"\r  [{'#' * bar}{'.' * (30 - bar)}] {int(100 * fraction):3d} %", end=end, flush=True)


def _guided_accel(args, cal: Calibration):
    """The six-position session on a live board: the crew is told each face and presses
    Enter once the board rests (``--yes``: half a second)."""
    from hal.source import open_source

    def ready(face):
        print(f"Put the board with its {FACE_WORDS[face]} and hold it still.")
        if args.yes:
            time.sleep(0.5)
        else:
            input("  press Enter when it rests ... ")

    src = open_source({"kind": "serial", "port": args.port, "baud": args.baud})
    try:
        return guided_six_position(
            src,
            cal,
            args.rate,
            args.seconds,
            _g_local(args),
            ready,
            lambda text: print(f"  {text}"),
            _bar,
        )
    finally:
        src.close()


def run(args) -> int:
    try:
        cal = Calibration.load(args.calibration)
        if args.sensor == "accel" and args.port:
            fitted, report = _guided_accel(args, cal)
        else:
            if args.fake:
                counts, true = fake_counts(
                    cal,
                    args.sensor,
                    args.rate,
                    _g_local(args),
                    getattr(args, "axis", "z"),
                    getattr(args, "angle", 360.0),
                )
                rate = args.rate
                print(
                    f"fake board: true accel sensitivity {true.config.accel.sensitivity} "
                    f"V/G, gyro {true.config.gyro.sensitivity} V/(deg/s)"
                )
            elif args.recording:
                counts, rate = load_recording(args.recording)
                rate = rate or args.rate
            else:
                from hal.source import open_source

                src = open_source({"kind": "serial", "port": args.port, "baud": args.baud})
                try:
                    what = (
                        "stand still"
                        if args.bias_only
                        else (f"still 3 s, turn {args.angle:g} deg about {args.axis}, still 3 s")
                    )
                    print(f"Gyro: {what}. Collecting {args.seconds:g} s.")
                    if not args.yes:
                        input("  press Enter to start ... ")
                    counts, rate = collect(src, args.seconds, args.rate, _bar), args.rate
                finally:
                    src.close()
            if args.sensor == "accel":
                fitted, report = fit_accel_from_counts(cal, counts, rate, _g_local(args))
            elif args.bias_only:
                fitted, report = fit_gyro_bias(cal, counts)
            else:
                fitted, report = fit_gyro_scale(cal, counts, args.axis, args.angle, rate)
    except (CalibrationError, OSError, ValueError) as e:
        print(f"insd calibrate: {e}", file=sys.stderr)
        return 1
    print(report)
    if args.output:
        header = f"written by insd calibrate {args.sensor} on {time.strftime('%Y-%m-%d %H:%M')}\n"
        Calibration(fitted).save(args.output, header + str(report))
        print(f"wrote {args.output}")
    return 0


def noise(args) -> int:
    """``insd calibrate noise SOURCE``: analyse, print, write the TOML and the plot."""
    from pathlib import Path

    from daq.extras import need
    from daq.post import noisecal
    from daq.record.tables import TableError

    if args.plot:  # before the analysis: MissingExtra, exit 2
        need("matplotlib", "--plot", extra="noise")
    try:
        noisecal.check_base(args.base)  # before hours of samples are read
        samples = noisecal.load_samples(args.source)
        fit = noisecal.analyse(samples, args.rate, tau_min=args.tau_min)
        name = args.name or Path(args.source).stem
        text = fit.to_toml(name, base=args.base)
    except (TableError, noisecal.NoiseCalError, OSError) as e:
        print(f"insd calibrate noise: {e}", file=sys.stderr)
        return 2
    print(fit.summary())
    if args.output:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}")
    if args.plot:
        try:
            noisecal.plot(fit, args.plot)
        except noisecal.NoiseCalError as e:
            print(f"insd calibrate noise: {e}", file=sys.stderr)
            return 2
        print(f"wrote {args.plot}")
    return 0
