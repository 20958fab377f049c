"""``insd status``: the daemon's state, from its control socket."""

from __future__ import annotations

import json
import sys

from daq.client import CONTROL


def register(sub) -> None:
    p = sub.add_parser("status", help="show the running daemon's status")
    p.add_argument(
        "--endpoint",
        "-e",
        default=CONTROL,
        help="the daemon's control socket (default: %(default)s)",
    )
    p.add_argument("--timeout", type=float, default=2.0, help="s to wait for the daemon")
    p.add_argument("--json", action="store_true", help="print the status as JSON")
    from daq.cli.keys import add_curve_arguments

    add_curve_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from daq.cli.keys import curve_kwargs
    from daq.client import Control, DaemonUnreachable

    try:
        s = Control(args.endpoint, args.timeout, **curve_kwargs(args)).status()
    except DaemonUnreachable as e:
        print(f"insd: {e} (is the daemon running?)", file=sys.stderr)
        return 3
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    x, y, z = s["position"]
    print(
        f"survey    {s['survey']}  ({s['phase']}, segment {s['segment']}"
        f"{'' if s['valid'] else ', positions INVALID'})"
    )
    print(f"position  northing {x:.3f} m  westing {y:.3f} m  elevation {z:.3f} m")
    print(
        f"device    {s['device']}  {s['sample_rate']:.0f} Hz  frames {s['frames']}  "
        f"crc errors {s['crc_errors']}  gaps {s['gaps']} ({s['lost_frames']} lost)  "
        f"reconnects {s['reconnects']}"
    )
    print(
        f"ring      {100 * s['ring_fill']:.1f} % full, {s['ring_overflows']} overflowed; "
        f"stream drops {s['pub_drops']}"
    )
    print(f"marks     {s['marks']} ({s['marks_rejected']} rejected)   uptime {s['uptime']:.0f} s")
    free = s.get("disk_free_mb")
    disk = f"  ({free:,.0f} MB free)" if free is not None else ""
    print(f"recording {s['recording'] or 'none'}{disk}")
    if s.get("recording_error"):
        print(f"          {s['recording_error']}")
    g = s.get("gnss")
    if g:
        print(f"gnss      {gnss_line(g)}")
    return 0


def gnss_line(g: dict) -> str:
    """One line of the GNSS status: the source, the fix, its age and sigma, the counts."""
    if g.get("state") != "connected":
        why = f" ({g['error']})" if g.get("error") else ""
        head = f"{g.get('source', '?')} {g.get('state', '?')}{why}"
    else:
        mode = {1: "no fix", 2: "2-D", 3: "3-D"}.get(g.get("mode"), "no report")
        sats = g.get("satellites")
        head = f"{mode} {g.get('quality') or ''}".rstrip()
        if isinstance(sats, int) and sats >= 0:
            head += f", {sats} satellites"
        if g.get("age") is not None:
            head += f", age {g['age']:.1f} s"
        if g.get("sigma_h") is not None:
            head += f", 1-sigma {g['sigma_h']:.3f} m h {g.get('sigma_v') or 0:.3f} m v"
        if g.get("lost"):
            head += ", LOST"
    dropped = g.get("dropped_late", 0) + g.get("dropped_ahead", 0) + g.get("dropped_early", 0)
    return (
        f"{head}; fixes {g.get('fixes', 0)}: used {g.get('used', 0)}, dropped {dropped}, "
        f"gated {g.get('gated', 0)}, not used {g.get('not_used', 0)}"
    )
