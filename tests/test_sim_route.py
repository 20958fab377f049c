"""Route geometry: the built-in paper route and the smoothness a strap-down
reference needs (continuous heading, curvature and grade), plus TOML loading."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_

from hal.sim.route import ROUTES_DIR, Route, RouteError, Waypoint, load_route


@pytest.fixture(scope="module")
def paper():
    return load_route("paper")


def test_paper_route_matches_the_study(paper):
    # paper sec. 3.1: about 164 m inclined length, about 5.5 m elevation difference
    assert 163.0 < paper.length < 165.0
    assert 5.3 < paper.elevation_difference < 5.7
    assert paper.horizontal_length < paper.length  # inclined is longer than horizontal
    st = paper.evaluate([0.0])
    np.testing.assert_allclose(st.r[0], 0.0, atol=1e-12)
    assert abs(st.heading[0]) < 1e-12  # starts heading magnetic north
    # a few bends: the heading takes at least three different plateau values
    s = np.linspace(0, paper.length, 5001)
    turning = np.abs(paper.evaluate(s).heading_s) > 1e-6
    assert np.count_nonzero(np.diff(turning.astype(int)) == 1) >= 3


def test_arc_length_is_the_inclined_length(paper):
    s = np.linspace(0, paper.length, 400001)
    r = paper.evaluate(s).r
    chord = np.linalg.norm(np.diff(r, axis=0), axis=1).sum()
    assert chord == pytest.approx(paper.length, abs=1e-6)


def test_heading_curvature_and_grade_are_continuous_and_bounded(paper):
    s = np.linspace(0, paper.length, 200001)
    ds = s[1] - s[0]
    st = paper.evaluate(s)
    kmax = 1.0 / 15.0  # smallest radius of the paper route
    assert np.max(np.abs(st.heading_s)) <= kmax * (1 + 1e-9)
    # no jumps: steps per sample bounded by rate times step (plus a margin)
    assert np.max(np.abs(np.diff(st.heading))) <= kmax * ds * 1.01
    assert np.max(np.abs(np.diff(st.heading_s))) < 1e-4  # curvature continuous
    assert np.max(np.abs(np.diff(st.grade))) < 1e-5
    assert np.max(np.abs(np.diff(st.pitch_s))) < 1e-6


def test_derivatives_agree_with_finite_differences(paper):
    s = np.linspace(0, paper.length, 100001)
    ds = s[1] - s[0]
    st = paper.evaluate(s)
    fd = (st.r[2:] - st.r[:-2]) / (2 * ds)
    np.testing.assert_allclose(fd, st.tangent[1:-1], atol=1e-8)
    fd = (st.tangent[2:] - st.tangent[:-2]) / (2 * ds)
    np.testing.assert_allclose(fd, st.dtangent[1:-1], atol=1e-8)
    fd = (st.pitch[2:] - st.pitch[:-2]) / (2 * ds)
    np.testing.assert_allclose(fd, st.pitch_s[1:-1], atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(st.tangent, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.tan(st.pitch), st.grade, atol=1e-15)


def test_straight_inclined_route_is_exact():
    rt = Route([Waypoint(0, 0, 0), Waypoint(30.0, 40.0, 5.0)])
    assert rt.length == pytest.approx(math.sqrt(50.0**2 + 25.0), abs=1e-12)
    st = rt.evaluate([rt.length / 2])
    np.testing.assert_allclose(st.r[0], [15.0, 20.0, 2.5], atol=1e-12)


def test_bend_keeps_the_legs_directions():
    rt = Route([Waypoint(0, 0, 0), Waypoint(50, 0, 0), Waypoint(50, -50, 0)], bend_radius=10)
    st = rt.evaluate([rt.length])
    np.testing.assert_allclose(st.r[0], [50.0, -50.0, 0.0], atol=1e-9)
    assert st.heading[0] == pytest.approx(-math.pi / 2, abs=1e-12)


def test_waypoints_are_taken_relative_to_the_first():
    rt = Route([Waypoint(100, 200, 30), Waypoint(110, 200, 31)])
    np.testing.assert_allclose(rt.evaluate([0.0]).r[0], 0.0, atol=1e-12)


def test_load_route_by_path_and_name(tmp_path, paper):
    again = load_route(ROUTES_DIR / "paper.toml")
    assert again.length == paper.length
    assert load_route(paper) is paper
    with pytest.raises(RouteError, match="no such built-in route"):
        load_route("nowhere")


@pytest.mark.parametrize(
    "body, field",
    [
        (
            '[[waypoint]]\nx = 0\ny = 0\nz = 0\n[[waypoint]]\nx = 1\ny = "a"\nz = 0\n',
            r"waypoint\[1\]\.y",
        ),
        ("[[waypoint]]\nx = 0\ny = 0\nz = 0\n[[waypoint]]\nx = 1\nz = 0\n", r"waypoint\[1\]\.y"),
        (
            "bend_radius = -1\n[[waypoint]]\nx=0\ny=0\nz=0\n[[waypoint]]\nx=1\ny=0\nz=0\n",
            "bend_radius",
        ),
        ("colour = 1\n", "colour"),
        ("name = 3\n", "name"),
        ("[[waypoint]]\nx = 0\ny = 0\nz = 0\n", "waypoint"),
        ("[[waypoint]]\nx = 0\ny = 0\nz = 0\nspeed = 1\n", r"waypoint\[0\]\.speed"),
        ("x = [\n", "not valid TOML"),
        (
            "bend_radius = 100\n[[waypoint]]\nx=0\ny=0\nz=0\n[[waypoint]]\nx=10\ny=0\nz=0\n"
            "[[waypoint]]\nx=10\ny=10\nz=0\n",
            "lower the radius",
        ),
    ],
)
def test_bad_toml_names_the_field(tmp_path, body, field):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(RouteError, match=field):
        Route.from_toml(p)


@settings(max_examples=40, deadline=None)
@given(
    st_.lists(
        st_.tuples(st_.floats(20.0, 80.0), st_.floats(-2.5, 2.5), st_.floats(-0.08, 0.08)),
        min_size=1,
        max_size=5,
    ),
    st_.floats(3.0, 30.0),
)
def test_random_routes_are_smooth_and_reach_their_end(legs, radius):
    """Any polyline (leg length, turn, grade) either builds a smooth route that
    ends at its last waypoint heading along its last leg, or is refused clearly."""
    pts, heading = [Waypoint(0.0, 0.0, 0.0)], 0.0
    for length, turn, grade in legs:
        heading += turn
        p = pts[-1]
        pts.append(
            Waypoint(
                p.x + length * math.cos(heading),
                p.y + length * math.sin(heading),
                p.z + grade * length,
            )
        )
    try:
        rt = Route(pts, bend_radius=radius, vertical_curve=8.0)
    except RouteError as exc:
        assert "waypoint[" in str(exc)
        return
    end = rt.evaluate([rt.length])
    np.testing.assert_allclose(end.r[0], [pts[-1].x, pts[-1].y, pts[-1].z], atol=1e-9)
    last = math.atan2(pts[-1].y - pts[-2].y, pts[-1].x - pts[-2].x)
    assert math.remainder(end.heading[0] - last, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    s = np.linspace(0.0, rt.length, 20001)
    ev = rt.evaluate(s)
    ds = s[1] - s[0]
    assert np.max(np.abs(ev.heading_s)) <= 1.0 / radius * (1 + 1e-9)
    assert np.max(np.abs(np.diff(np.unwrap(ev.heading)))) <= ds / radius * 1.01
    eps = 1e-4  # central differences over ±eps: truncation ~eps² κ'/6, tiny even at R = 3 m
    sm = np.clip(s[::50], eps, rt.length - eps)
    fd = (rt.evaluate(sm + eps).r - rt.evaluate(sm - eps).r) / (2 * eps)
    np.testing.assert_allclose(fd, rt.evaluate(sm).tangent, atol=1e-6)
    chord = np.linalg.norm(np.diff(ev.r, axis=0), axis=1).sum()
    assert chord == pytest.approx(rt.length, rel=1e-6)
