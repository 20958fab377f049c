"""The survey report: figures, tables and one self-contained HTML page.

:func:`write_report` turns a :class:`daq.outputs.export.Track` into

- ``plan.png``: the plan view on **true-north** axes (east to the right, north up, m from
  the start point; turned from the fixed frame's magnetic north by the declination), the
  1-sigma horizontal band, the stops and the known points (known mark, estimate, and the
  residual between them);
- ``profile.png``: elevation (Z, m from the start point) against horizontal distance
  along the line (the form of the paper's figs. 3 and 4), with the 1-sigma vertical band,
  the stops and the known points;
- ``uncertainty.png``: sigma_h and sigma_v along the line;
- ``stops.csv``, ``known_points.csv``: the tables;
- ``report.html``: all of it in one file, the figures embedded as base64 PNG and no
  external resource, that opens on any laptop.

A band too thin to see at the plot's scale is widened by a stated factor (the legend says
``x20`` for instance); nothing is scaled silently. Without an origin the plan is drawn
on magnetic axes and says so.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from daq.extras import need
from daq.outputs.export import Track
from daq.outputs.geodesy import grid_name, local_to_geodetic, local_to_grid, plan_axes

FIGSIZE = (8.0, 6.0)  # in
DPI = 130
LINE, BAND, STOP, KNOWN, ESTIMATE = "#1f5fa8", "#7fb0e0", "#202020", "#c0392b", "#e67e22"


# -- tables ----------------------------------------------------------------------------


def _distance(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the drawable samples, horizontal distance along the line at each, m)."""
    from ins.metrics import horizontal_distance

    idx = np.flatnonzero(track.usable())
    if idx.size == 0:
        return idx, np.zeros(0)
    return idx, horizontal_distance(track.xyz[idx])


def _distance_at(track: Track, t: float, idx: np.ndarray, dist: np.ndarray) -> float:
    if idx.size == 0:
        return math.nan
    j = int(np.clip(np.searchsorted(track.t[idx], t), 0, idx.size - 1))
    if j > 0 and abs(track.t[idx[j - 1]] - t) < abs(track.t[idx[j]] - t):
        j -= 1
    return float(dist[j])


def _sigma_at(track: Track, t: float) -> tuple[float, float]:
    if not len(track):
        return math.nan, math.nan
    i = int(np.clip(np.searchsorted(track.t, t), 0, len(track) - 1))
    return float(track.sigma_h[i]), float(track.sigma_v[i])


def _declination(track: Track) -> float:
    return track.origin.declination if track.origin is not None else 0.0


def _utc_text(utc: float) -> str:
    if not math.isfinite(utc):
        return ""
    return datetime.fromtimestamp(utc, UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + "Z"


def tables(track: Track) -> dict[str, list[dict]]:
    """The report's tables as rows of plain numbers (m, s, deg):

    ``stops``: per stop its segment, time, UTC, fixed-frame and true-north position,
    geodetic position (with an origin), distance along the line, 1-sigma;
    ``known_points``: per known point the known and estimated positions, the residual
    (estimated - known) north/west/up, horizontal and vertical, and the horizontal
    residual in units of the 1-sigma the navigator claimed;
    ``closures``: the residuals' count, RMS and maximum, horizontal and vertical.
    """
    idx, dist = _distance(track)
    dec = _declination(track)
    stops = []
    for k, (seg, t, p) in enumerate(track.stops):
        e, n = plan_axes(p, dec)
        sh, sv = _sigma_at(track, t)
        row = {
            "stop": k + 1,
            "segment": seg,
            "t_s": t,
            "utc": _utc_text(track.utc_at(t)[0]),
            "northing_m": p[0],
            "westing_m": p[1],
            "elevation_m": p[2],
            "east_true_m": float(e[0]),
            "north_true_m": float(n[0]),
            "distance_m": _distance_at(track, t, idx, dist),
            "sigma_h_m": sh,
            "sigma_v_m": sv,
        }
        if track.origin is not None:
            lat, lon, h = local_to_geodetic(p, track.origin)
            row.update(lat_deg=float(lat[0]), lon_deg=float(lon[0]), h_m=float(h[0]))
            if track.origin.grid:
                ge, gn = local_to_grid(p, track.origin)
                row.update(grid_easting=float(ge[0]), grid_northing=float(gn[0]))
        stops.append(row)
    known = []
    for r in track.residuals():
        sh, sv = _sigma_at(track, r["t"])
        known.append(
            {
                "name": r["name"],
                "t_s": r["t"],
                "known_northing_m": float(r["known"][0]),
                "known_westing_m": float(r["known"][1]),
                "known_elevation_m": float(r["known"][2]),
                "est_northing_m": float(r["estimated"][0]),
                "est_westing_m": float(r["estimated"][1]),
                "est_elevation_m": float(r["estimated"][2]),
                "d_north_m": r["d_north"],
                "d_west_m": r["d_west"],
                "d_up_m": r["d_up"],
                "horizontal_m": r["horizontal"],
                "vertical_m": r["vertical"],
                "sigma_h_m": sh,
                "sigma_v_m": sv,
                "horizontal_over_sigma": r["horizontal"] / sh if sh > 0 else math.nan,
            }
        )
    closures = []
    if known:
        hz = np.array([r["horizontal_m"] for r in known])
        vt = np.array([r["vertical_m"] for r in known])
        closures.append(
            {
                "known_points": len(known),
                "rms_horizontal_m": float(np.sqrt(np.mean(hz**2))),
                "max_horizontal_m": float(hz.max()),
                "rms_vertical_m": float(np.sqrt(np.mean(vt**2))),
                "max_vertical_m": float(vt.max()),
            }
        )
    return {"stops": stops, "known_points": known, "closures": closures}


def summary(track: Track) -> list[tuple[str, str]]:
    """The survey in a few lines: (label, text)."""
    idx, dist = _distance(track)
    out = [("samples", f"{len(track)} ({int(track.usable().sum())} valid)")]
    if len(track):
        out.append(
            (
                "board time",
                f"{track.t[0]:.3f} .. {track.t[-1]:.3f} s ({track.t[-1] - track.t[0]:.1f} s)",
            )
        )
        if np.isfinite(track.utc).any():
            u = track.utc[np.isfinite(track.utc)]
            out.append(("UTC", f"{_utc_text(u[0])} .. {_utc_text(u[-1])}"))
    out.append(("segments", str(int(np.unique(track.segment).size) if len(track) else 0)))
    out.append(("stops", str(len(track.stops))))
    if idx.size:
        end = track.xyz[idx[-1]]
        out.append(("horizontal length", f"{dist[-1]:.3f} m"))
        out.append(
            (
                "end point",
                f"N {end[0]:.3f}  W {end[1]:.3f}  Z {end[2]:.3f} m "
                "(fixed frame: magnetic north, west, up)",
            )
        )
        z = track.xyz[idx, 2]
        lo, hi = (round(float(v), 3) + 0.0 for v in (z.min(), z.max()))  # no "-0.000"
        out.append(("elevation range", f"{lo:.3f} .. {hi:.3f} m"))
    o = track.origin
    if o is not None:
        out.append(
            (
                "origin",
                f"{o.latitude:.9f}, {o.longitude:.9f} (WGS84), h {o.height:.3f} m ellipsoidal",
            )
        )
        out.append(("declination", f"{o.declination:+.2f} deg (east positive)"))
        if o.grid:
            out.append(("grid", f"{o.grid} ({grid_name(o)})"))
    else:
        out.append(("origin", "none given: local coordinates only, plan on magnetic north"))
    return out


def _flatten(meta, prefix="") -> list[tuple[str, str]]:
    rows = []
    for k, v in (meta or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows.extend(_flatten(v, key + "."))
        else:
            rows.append((key, str(v)))
    return rows


# -- figures ---------------------------------------------------------------------------


def _exaggeration(sigma_max: float, extent: float) -> float:
    """A round factor (1, 2, 5 x 10^k) that makes a band of half-width ``sigma_max`` about
    3 % of ``extent`` wide at its widest, or 1 when it is already visible."""
    if not (sigma_max > 0 and extent > 0) or sigma_max >= 0.01 * extent:
        return 1.0
    want = 0.03 * extent / sigma_max
    k = 10.0 ** math.floor(math.log10(want))
    return max(f * k for f in (1.0, 2.0, 5.0) if f * k <= want)


def _band_label(what: str, factor: float) -> str:
    return f"1-sigma {what} band" + ("" if factor == 1 else f" (x{factor:g} to be visible)")


def _offset_band(e, n, half):
    """Polygon of the band of half-width ``half`` (m, per point) about the polyline."""
    de, dn = np.gradient(e), np.gradient(n)
    norm = np.hypot(de, dn)
    moving = norm > 1e-9
    if not moving.any():
        return None
    # at rest the direction is undefined: carry the last one
    idx = np.where(moving, np.arange(e.size), 0)
    np.maximum.accumulate(idx, out=idx)
    first = np.argmax(moving)
    idx[:first] = first
    de, dn, norm = de[idx], dn[idx], norm[idx]
    ne, nn = -dn / norm, de / norm  # left normal
    left = np.column_stack([e + ne * half, n + nn * half])
    right = np.column_stack([e - ne * half, n - nn * half])
    return np.vstack([left, right[::-1]])


def _new_figure():
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    return fig, fig.add_subplot()


def _save(fig, path: Path) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    data = buf.getvalue()
    path.write_bytes(data)
    return data


def plan_figure(track: Track):
    """The plan view: a matplotlib Figure (no pyplot, no global state)."""
    from matplotlib.patches import Polygon

    fig, ax = _new_figure()
    dec = _declination(track)
    true = track.origin is not None
    ok = track.usable()
    e, n = plan_axes(track.xyz, dec)
    extent = max(np.ptp(e[ok]) if ok.any() else 0.0, np.ptp(n[ok]) if ok.any() else 0.0)
    sh = np.where(np.isfinite(track.sigma_h), track.sigma_h, np.nan)
    factor = _exaggeration(float(np.nanmax(sh[ok])) if np.isfinite(sh[ok]).any() else 0.0, extent)
    band_drawn = False
    for seg in np.unique(track.segment[ok]):
        m = ok & (track.segment == seg) & np.isfinite(sh)
        if m.sum() >= 2:
            poly = _offset_band(e[m], n[m], sh[m] * factor)
            if poly is not None:
                ax.add_patch(
                    Polygon(
                        poly,
                        closed=True,
                        facecolor=BAND,
                        edgecolor="none",
                        alpha=0.6,
                        label=None if band_drawn else _band_label("horizontal", factor),
                    )
                )
                band_drawn = True
    # the line, broken where samples are invalid
    ee, nn_ = np.where(ok, e, np.nan), np.where(ok, n, np.nan)
    ax.plot(ee, nn_, color=LINE, lw=1.6, label="surveyed trajectory")
    ax.plot([0], [0], "o", ms=9, mfc="white", mec=LINE, mew=2, label="start (origin)")
    if track.stops:
        sp = np.array([p for _, _, p in track.stops])
        se, sn = plan_axes(sp, dec)
        ax.plot(se, sn, "s", ms=7, color=STOP, label="stops")
    if track.known_points:
        kp = np.array([k for _, _, k, _ in track.known_points])
        ep = np.array([p for _, _, _, p in track.known_points])
        ke, kn = plan_axes(kp, dec)
        pe, pn = plan_axes(ep, dec)
        ax.plot(ke, kn, "^", ms=11, mfc="none", mec=KNOWN, mew=2, label="known point (mark)")
        ax.plot(pe, pn, "x", ms=9, color=ESTIMATE, mew=2, label="known point (estimated)")
        for (name, *_), x, y in zip(track.known_points, ke, kn, strict=True):
            ax.annotate(
                name,
                (x, y),
                textcoords="offset points",
                xytext=(8, -14),
                fontsize=10,
                color=KNOWN,
                weight="bold",
            )
    ax.set_aspect("equal", adjustable="datalim")
    north = "true north" if true else "magnetic north (no declination given)"
    ax.set_xlabel("east of the start point (m)" if true else "magnetic east (m)")
    ax.set_ylabel(f"north of the start point (m, {north})")
    ax.set_title("Plan view" + (f" (declination {dec:+.1f} deg applied)" if true else ""))
    ax.grid(True, color="#dddddd")
    ax.legend(loc="best", fontsize=9, framealpha=0.9)
    if track.stops:
        _label_stops(fig, ax, se, sn)
    return fig


def _label_stops(fig, ax, x, y) -> None:
    """Number the stops on the plan, each label beside its square where it covers no
    other label or square (four places tried in turn); a stop with no free place keeps
    its square unnumbered (the stops table has it), rather than overlapping numbers."""
    fig.draw_without_rendering()  # the layout settled: data to pixels is final
    px = ax.transData.transform(np.column_stack([x, y]))
    pt = fig.dpi / 72.0  # pixels a point
    half = 4.0 * pt  # a square's half width
    taken = [(a - half, b - half, a + half, b + half) for a, b in px]
    for k, (a, b) in enumerate(px):
        text = str(k + 1)
        w, h = (5.6 * len(text) + 1.0) * pt, 9.0 * pt
        for dx, dy in ((6, 5), (6, -14), (-6, 5), (-6, -14)):
            x0 = a + dx * pt if dx > 0 else a + dx * pt - w
            box = (x0, b + dy * pt, x0 + w, b + dy * pt + h)
            if not any(
                box[0] < t[2] and t[0] < box[2] and box[1] < t[3] and t[1] < box[3] for t in taken
            ):
                taken.append(box)
                ax.annotate(
                    text,
                    (x[k], y[k]),
                    textcoords="offset points",
                    xytext=(dx, dy),
                    ha="left" if dx > 0 else "right",
                    fontsize=9,
                    color=STOP,
                )
                break


def profile_figure(track: Track):
    """Elevation against horizontal distance along the line: a Figure."""
    fig, ax = _new_figure()
    idx, dist = _distance(track)
    z = track.xyz[idx, 2] if idx.size else np.zeros(0)
    sv = track.sigma_v[idx] if idx.size else np.zeros(0)
    span = float(np.ptp(z)) if z.size else 0.0
    sv_max = float(np.nanmax(sv)) if np.isfinite(sv).any() else 0.0
    factor = _exaggeration(sv_max, max(span, 1.0))
    if np.isfinite(sv).any():
        ax.fill_between(
            dist,
            z - sv * factor,
            z + sv * factor,
            color=BAND,
            alpha=0.6,
            lw=0,
            label=_band_label("vertical", factor),
        )
    ax.plot(dist, z, color=LINE, lw=1.6, label="surveyed elevation")
    if track.stops:
        d = [_distance_at(track, t, idx, dist) for _, t, _ in track.stops]
        ax.plot(d, [p[2] for _, _, p in track.stops], "s", ms=7, color=STOP, label="stops")
    if track.known_points:
        d = [_distance_at(track, t, idx, dist) for _, t, _, _ in track.known_points]
        ax.plot(
            d,
            [k[2] for *_, k, _ in track.known_points],
            "^",
            ms=11,
            mfc="none",
            mec=KNOWN,
            mew=2,
            label="known point (mark)",
        )
        ax.plot(
            d,
            [p[2] for *_, p in track.known_points],
            "x",
            ms=9,
            color=ESTIMATE,
            mew=2,
            label="known point (estimated)",
        )
        for (name, *_), x, (*_, k, _) in zip(
            track.known_points, d, track.known_points, strict=True
        ):
            ax.annotate(
                name,
                (x, k[2]),
                textcoords="offset points",
                xytext=(8, 8),
                fontsize=10,
                color=KNOWN,
                weight="bold",
            )
    ax.set_xlabel("horizontal distance along the line (m)")
    ax.set_ylabel("elevation above the start point (m)")
    ax.set_title("Elevation profile")
    ax.grid(True, color="#dddddd")
    ax.legend(loc="best", fontsize=9, framealpha=0.9)
    return fig


def uncertainty_figure(track: Track):
    """sigma_h and sigma_v along the line: a Figure."""
    fig, ax = _new_figure()
    idx, dist = _distance(track)
    if idx.size:
        ax.plot(dist, track.sigma_h[idx] * 100, color=LINE, lw=1.6, label="sigma_h (horizontal)")
        ax.plot(
            dist,
            track.sigma_v[idx] * 100,
            color=ESTIMATE,
            lw=1.6,
            ls="--",
            label="sigma_v (vertical)",
        )
    if track.stops:
        for k, (_, t, _) in enumerate(track.stops):
            ax.axvline(
                _distance_at(track, t, idx, dist),
                color="#999999",
                lw=0.8,
                ls=":",
                label="stops" if k == 0 else None,
            )
    ax.set_xlabel("horizontal distance along the line (m)")
    ax.set_ylabel("1-sigma uncertainty (cm)")
    ax.set_title("Uncertainty along the line (the navigator's own estimate)")
    ax.set_ylim(bottom=0)
    ax.grid(True, color="#dddddd")
    ax.legend(loc="best", fontsize=9, framealpha=0.9)
    return fig


#: the report's figures by name: each takes a Track and returns a matplotlib Figure
FIGURES = {"plan": plan_figure, "profile": profile_figure, "uncertainty": uncertainty_figure}


# -- the report ------------------------------------------------------------------------

_COLUMNS = {
    "stops": [
        ("stop", "stop", "{}"),
        ("segment", "segment", "{}"),
        ("t_s", "t (s)", "{:.3f}"),
        ("utc", "UTC", "{}"),
        ("northing_m", "N (m)", "{:.3f}"),
        ("westing_m", "W (m)", "{:.3f}"),
        ("elevation_m", "Z (m)", "{:.3f}"),
        ("east_true_m", "east true (m)", "{:.3f}"),
        ("north_true_m", "north true (m)", "{:.3f}"),
        ("distance_m", "distance (m)", "{:.2f}"),
        ("sigma_h_m", "sigma_h (m)", "{:.3f}"),
        ("sigma_v_m", "sigma_v (m)", "{:.3f}"),
    ],
    "stops_on_earth": [
        ("stop", "stop no.", "{}"),
        ("lat_deg", "lat (deg)", "{:.9f}"),
        ("lon_deg", "lon (deg)", "{:.9f}"),
        ("h_m", "h ellipsoidal (m)", "{:.3f}"),
        ("grid_easting", "grid easting", "{:.3f}"),
        ("grid_northing", "grid northing", "{:.3f}"),
    ],
    "known_points": [
        ("name", "point", "{}"),
        ("t_s", "t (s)", "{:.3f}"),
        ("known_northing_m", "known N (m)", "{:.3f}"),
        ("known_westing_m", "known W (m)", "{:.3f}"),
        ("known_elevation_m", "known Z (m)", "{:.3f}"),
        ("est_northing_m", "est. N (m)", "{:.3f}"),
        ("est_westing_m", "est. W (m)", "{:.3f}"),
        ("est_elevation_m", "est. Z (m)", "{:.3f}"),
        ("d_north_m", "dN (m)", "{:+.3f}"),
        ("d_west_m", "dW (m)", "{:+.3f}"),
        ("d_up_m", "dZ (m)", "{:+.3f}"),
        ("horizontal_m", "horizontal (m)", "{:.3f}"),
        ("vertical_m", "vertical (m)", "{:.3f}"),
        ("sigma_h_m", "sigma_h (m)", "{:.3f}"),
        ("horizontal_over_sigma", "horizontal / sigma_h", "{:.2f}"),
    ],
    "closures": [
        ("known_points", "known points", "{}"),
        ("rms_horizontal_m", "RMS horizontal (m)", "{:.3f}"),
        ("max_horizontal_m", "max horizontal (m)", "{:.3f}"),
        ("rms_vertical_m", "RMS vertical (m)", "{:.3f}"),
        ("max_vertical_m", "max vertical (m)", "{:.3f}"),
    ],
}

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif;
       margin: 2em auto; max-width: 1100px; color: #222; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 2em;
     border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
div.t { overflow-x: auto; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f3f7; } td.l, th.l { text-align: left; }
img { max-width: 100%; border: 1px solid #ddd; }
p.note { color: #555; font-size: 0.9em; }
"""


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return spec.format(value)


def _table(rows: list[dict], cols) -> str:
    if not rows:
        return '<p class="note">none</p>'
    cols = [c for c in cols if any(c[0] in r for r in rows)]
    head = "".join(f"<th>{html.escape(label)}</th>" for _, label, _ in cols)
    body = "".join(
        "<tr>"
        + "".join(f"<td>{html.escape(_fmt(r.get(k), spec))}</td>" for k, _, spec in cols)
        + "</tr>"
        for r in rows
    )
    table = f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    return f'<div class="t">{table}</div>'


def _earth_table(track: Track, stops: list[dict]) -> str:
    if track.origin is None or not stops:
        return ""
    grid = f" and {html.escape(track.origin.grid)}" if track.origin.grid else ""
    return f'<p class="note">The stops in WGS84{grid}:</p>' + _table(
        stops, _COLUMNS["stops_on_earth"]
    )


def _pairs(pairs: list[tuple[str, str]]) -> str:
    if not pairs:
        return '<p class="note">none recorded</p>'
    body = "".join(
        f'<tr><th class="l">{html.escape(k)}</th><td class="l">{html.escape(v)}</td></tr>'
        for k, v in pairs
    )
    return f"<table><tbody>{body}</tbody></table>"


def _write_csv(rows: list[dict], cols, path: Path) -> None:
    """The table with a header of its columns even when it has no row, each number with
    its column's precision (mm, 1e-9 deg), as the HTML shows it; NaN and None empty."""
    spec = {k: f for k, _, f in cols}
    keys = list(dict.fromkeys([*spec, *(k for r in rows for k in r)]))
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(keys)
        for r in rows:
            w.writerow([_fmt(r.get(k), spec.get(k, "{}")) for k in keys])


def write_report(track: Track, out_dir, title: str | None = None) -> dict[str, Path]:
    """Write the report of ``track`` into ``out_dir`` (created): the PNG figures, the
    tables as CSV and ``report.html`` (self-contained). Returns the paths by name.
    ``daq.extras.MissingExtra`` (the 'study' extra) without matplotlib."""
    need("matplotlib", "a report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    title = title or str(track.meta.get("survey", "insd survey report"))
    paths = {
        "plan": out / "plan.png",
        "profile": out / "profile.png",
        "uncertainty": out / "uncertainty.png",
        "stops": out / "stops.csv",
        "known_points": out / "known_points.csv",
        "html": out / "report.html",
    }
    png = {name: _save(make(track), paths[name]) for name, make in FIGURES.items()}
    tab = tables(track)
    _write_csv(tab["stops"], _COLUMNS["stops"] + _COLUMNS["stops_on_earth"][1:], paths["stops"])
    _write_csv(tab["known_points"], _COLUMNS["known_points"], paths["known_points"])

    def img(name, alt):
        b64 = base64.b64encode(png[name]).decode("ascii")
        return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}"></p>'

    made = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title><style>{_CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="note">insd survey report, made {made}. Positions are in metres from the start
point; the fixed frame is X magnetic north, Y west, Z up; the plan is turned to true north
by the declination. Residuals are estimated minus known.</p>
<h2>Survey</h2>{_pairs(summary(track))}
<h2>Plan view</h2>{img("plan", "plan view on true-north axes")}
<h2>Elevation profile</h2>{img("profile", "elevation against distance along the line")}
<h2>Uncertainty</h2>{img("uncertainty", "1-sigma uncertainty along the line")}
<h2>Stops</h2>{_table(tab["stops"], _COLUMNS["stops"])}
{_earth_table(track, tab["stops"])}
<h2>Known points</h2>{_table(tab["known_points"], _COLUMNS["known_points"])}
<h2>Closures</h2>{_table(tab["closures"], _COLUMNS["closures"])}
<h2>Instrument and settings</h2>{_pairs(_flatten(track.meta))}
</body></html>
"""
    paths["html"].write_text(doc, encoding="utf-8")
    return paths
