"""The constraint markers against the constraint sets they draw.

Each check recomputes the geometry from the problem's own rows (``G r <= h``, the Rectangle's corners,
the goal, linear2d's signal) and holds the markers to it: a strip's edge points satisfy their bound
with equality, its fill spans exactly the bounds, a polytope's lines lie on ``g r = h``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lca_ros import scenarios
from lca_ros.core.problem import AffineConstraint
from lca_ros.systems import linear2d
from lca_ros.viz import markers as mk

POSITIONED = {"linear2d": 2, "linear2d-noise": 2, "unicycle": 2, "unicycle-corridor": 2, "unicycle-loworder": 2,
              "unicycle-loworder-corridor": 2, "unicycle-loworder-corridor-speed": 2, "unicycle-obstacle": 2,
              "unicycle-base": 2, "unicycle-base-corridor": 2,
              "quadrotor": 3, "quadrotor-loworder": 3}


def build(name, **kw):
    return scenarios.get(name).build(**kw)


def shapes(sc, ns, kind=None):
    return [s for s in sc.shapes if s.ns == ns and (kind is None or s.kind == kind)]


def to_reference(problem, p):
    """Positions ``[k, 3]`` as references ``r = C x`` with the other state coordinates 0."""
    x = np.zeros((len(p), problem.n))
    d = len(problem.goal_index)
    x[:, list(problem.goal_index)] = np.asarray(p)[:, :d]
    return x @ np.asarray(problem.C).T


def inside(sc, p, d):
    lo, hi = sc.box
    return np.all(p[:, :d] >= lo[:d] - 1e-9) and np.all(p[:, :d] <= hi[:d] + 1e-9)


@pytest.mark.parametrize("name", list(scenarios.SCENARIOS))
def test_which_scenarios_have_a_position(name):
    assert mk.position_dim(build(name)) == POSITIONED.get(name, 0)


@pytest.mark.parametrize("name", ["unicycle-corridor", "unicycle-loworder-corridor",
                                  "unicycle-loworder-corridor-speed"])
def test_corridor_phases_are_strips_on_their_bounds(name):
    p = build(name)
    sc = mk.scene(p)
    assert sc.not_drawn == ()
    lo, hi = sc.box
    for k, con in enumerate(p.state_constraints):
        G, h = np.asarray(con.G), np.asarray(con.h)
        axis = int(np.flatnonzero(G[0])[0])  # the corridor bounds one reference axis = position axis
        upper = min(h[i] / G[i, axis] for i in range(len(h)) if G[i, axis] > 0)
        lower = max(h[i] / G[i, axis] for i in range(len(h)) if G[i, axis] < 0)
        (cube,) = shapes(sc, f"constraint/{k}", "cube")
        c, s = np.array(cube.center), np.array(cube.scale)
        assert c[axis] - s[axis] / 2 == pytest.approx(lower) and c[axis] + s[axis] / 2 == pytest.approx(upper)
        other = 1 - axis  # the strip spans the view box along the other axis
        assert c[other] - s[other] / 2 == pytest.approx(lo[other])
        assert c[other] + s[other] / 2 == pytest.approx(hi[other])
        (edges,) = shapes(sc, f"constraint/{k}", "line_list")
        r = to_reference(p, edges.points)
        # every edge point satisfies one row with equality and every row within tolerance
        slack = G @ r.T - h[:, None]
        assert np.all(slack <= 1e-9)
        assert np.all(np.min(np.abs(slack), axis=0) <= 1e-9)
        assert set(np.round(edges.points[:, axis], 9)) == {round(lower, 9), round(upper, 9)}
        assert inside(sc, edges.points, 2)
        (label,) = shapes(sc, f"constraint/{k}", "text")
        assert con.name in label.text and f"steps {min(con.steps)}-{max(con.steps)}" in label.text


def test_obstacle_is_its_rectangle():
    p = build("unicycle-obstacle")
    sc = mk.scene(p)
    (ob,) = p.obstacles
    (cube,) = shapes(sc, "obstacle/0", "cube")
    c, s = np.array(cube.center), np.array(cube.scale)
    np.testing.assert_allclose(c[:2] - s[:2] / 2, ob.lower)
    np.testing.assert_allclose(c[:2] + s[:2] / 2, ob.upper)
    (outline,) = shapes(sc, "obstacle/0", "line_strip")
    np.testing.assert_allclose(ob.depth(to_reference(p, outline.points)), 0.0, atol=1e-12)  # on its boundary
    np.testing.assert_allclose(outline.points[0], outline.points[-1])  # closed


@pytest.mark.parametrize("name", ["unicycle", "unicycle-loworder", "quadrotor", "quadrotor-loworder"])
def test_goal_is_a_disc_of_the_success_radius(name):
    p = build(name, goal=[2.5, -1.0])
    sc = mk.scene(p)
    (disc,) = shapes(sc, "goal", "cylinder")
    d = len(p.goal_index)
    np.testing.assert_allclose(np.array(disc.center)[:d], p.goal)
    assert disc.scale[0] == disc.scale[1] == pytest.approx(2 * p.success_radius)
    assert shapes(sc, "targets") == []


def test_linear2d_moving_circle_one_ring_per_step():
    p = build("linear2d", horizon=12)
    sc = mk.scene(p)
    rings = sorted(shapes(sc, "targets", "line_strip"), key=lambda s: s.id)
    signal = linear2d.reference_signal(12)
    assert [s.id for s in rings] == list(range(13))
    for t, ring in enumerate(rings):
        dist = np.linalg.norm(ring.points[:, :2] - signal[t], axis=1)
        np.testing.assert_allclose(dist, p.success_radius, rtol=1e-12)
    assert shapes(sc, "goal") == []


def test_long_horizons_show_at_most_the_ring_limit_and_the_last_step():
    steps = mk.shown_steps(401)
    assert len(steps) <= mk.MAX_TARGET_RINGS and steps[0] == 0 and steps[-1] == 400


def _with_constraints(name, *cons, **kw):
    p = build(name, **kw)
    return p.replace(state_constraints=tuple(cons))


def test_general_polytope_is_drawn_as_its_bounding_lines():
    steps = tuple(range(1, 21))
    con = AffineConstraint(G=np.array([[1.0, 1.0], [-1.0, 2.0]]), h=np.array([3.0, 2.5]), steps=steps, name="wedge")
    p = _with_constraints("unicycle-loworder", con)
    sc = mk.scene(p)
    assert sc.not_drawn == ()
    assert shapes(sc, "constraint/0", "cube") == []  # not a strip
    (lines,) = shapes(sc, "constraint/0", "line_list")
    pts = lines.points[:, :2]
    assert len(pts) == 4  # one segment per row
    for (a, b), row, rhs in zip(pts.reshape(2, 2, 2), con.G, con.h):
        assert row @ a == pytest.approx(rhs) and row @ b == pytest.approx(rhs)
    lo, hi = sc.box
    on_edge = np.isclose(pts, lo[:2]) | np.isclose(pts, hi[:2])  # the segment ends on the view box
    assert np.all(on_edge.any(axis=1)) and inside(sc, lines.points, 2)


def test_polytope_on_other_coordinates_is_listed_not_drawn():
    heading = AffineConstraint(G=np.array([[0.0, 0.0, 1.0]]), h=np.array([1.0]), steps=(1, 2), name="heading cap")
    far = AffineConstraint(G=np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), h=np.array([51.0, -50.0]),
                           steps=(1,), name="far strip")
    p = _with_constraints("unicycle", heading, far)
    sc = mk.scene(p)
    assert [s.split(":")[0] for s in sc.not_drawn] == ["heading cap", "far strip"]
    assert shapes(sc, "constraint/0") == [] and shapes(sc, "constraint/1") == []
    (note,) = shapes(sc, "not_drawn", "text")
    assert "heading cap" in note.text and "far strip" in note.text


def test_a_bound_in_3d_is_a_slab_with_its_plane_section():
    con = AffineConstraint(G=np.array([[0.0, 0.0, 1.0]]), h=np.array([1.2]), steps=tuple(range(1, 21)), name="ceiling")
    p = _with_constraints("quadrotor-loworder", con)
    sc = mk.scene(p)
    lo, hi = sc.box
    (cube,) = shapes(sc, "constraint/0", "cube")
    c, s = np.array(cube.center), np.array(cube.scale)
    np.testing.assert_allclose(c + s / 2, [hi[0], hi[1], 1.2])
    np.testing.assert_allclose(c - s / 2, lo)
    (lines,) = shapes(sc, "constraint/0", "line_list")
    np.testing.assert_allclose(lines.points[:, 2], 1.2)  # the plane z = 1.2 ...
    corners = {tuple(np.round(q, 9)) for q in lines.points[:, :2]}
    assert corners == {(round(x, 9), round(y, 9)) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])}  # ... across the box


def test_view_box_holds_the_plan():
    p = build("unicycle-corridor")
    plan = np.zeros((p.N + 1, p.q))
    plan[:, 0] = np.linspace(-6.0, 3.0, p.N + 1)
    lo, hi = mk.scene(p, plan).box
    assert lo[0] < -6.0 and hi[0] > 3.0


def test_no_position_no_markers_but_a_deleteall():
    p = build("cartpole")
    sc = mk.scene(p)
    assert sc.shapes == ()
    ma = mk.marker_array(sc)
    assert [m.action for m in ma.markers] == [3]  # DELETEALL: a viewer clears what it showed


def test_marker_array_carries_the_shapes():
    from visualization_msgs.msg import Marker

    p = build("unicycle-obstacle")
    sc = mk.scene(p)
    ma = mk.marker_array(sc)
    assert ma.markers[0].action == Marker.DELETEALL
    rest = ma.markers[1:]
    assert len(rest) == len(sc.shapes)
    assert all(m.header.frame_id == "map" and m.action == Marker.ADD for m in rest)
    assert len({(m.ns, m.id) for m in rest}) == len(rest)
    cube = next(m for m in rest if m.ns == "obstacle/0" and m.type == Marker.CUBE)
    assert (cube.pose.position.x, cube.pose.position.y) == pytest.approx((1.25, 0.75))
    assert (cube.scale.x, cube.scale.y) == pytest.approx((0.5, 0.5))
    outline = next(m for m in rest if m.type == Marker.LINE_STRIP)
    np.testing.assert_allclose([(q.x, q.y) for q in outline.points], sc.shapes[1].points[:, :2])
