"""A problem's constraint sets as marker geometry, and that geometry as a ``visualization_msgs/MarkerArray``.

Positions: a problem has one when its goal is 2 or 3 coordinates of the state and none is an angle
(linear2d, unicycle, quadrotor; not the cart-pole or the pendulum). Reference axis ``j`` is position
axis ``i`` when row ``j`` of ``C`` picks state coordinate ``goal_index[i]`` (``C[j] = e_k``,
``k = goal_index[i]``); the plan's positions are ``(pinv(C) r_t)[goal_index]`` as on the Path topics.
A 2-D problem is drawn in the plane ``z = 0``.

What is drawn (:func:`scene`), inside a view box around ``x0``, the goal (or targets) and the plan:

- an :class:`~lca_ros.core.problem.AffineConstraint` ``G r <= h`` whose rows all bound one position
  axis is a strip (slab in 3-D) ``lo <= p_i <= hi``: a translucent cube clipped to the view box and
  its finite edges (``g p = h`` with equality) as lines; any other polytope on position axes is
  drawn as the bounding line (plane section) of each row within the view box; a polytope with a row
  on any other coordinate, or a strip outside the view box, is listed as not drawn (a text marker);
- each :class:`~lca_ros.core.problem.Rectangle` obstacle as a cube over its rectangle (spanning the
  view box along a third position axis) and, in 2-D, its outline;
- the goal as a disc of radius ``success_radius`` (in 3-D the ball's horizontal disc); a problem that
  tracks a moving target (``g_t`` varies over the steps, ``Q_t`` does not: linear2d's circle) instead
  as one ring (line strip) of that radius around ``g_t`` per shown step (at most ``MAX_TARGET_RINGS``).

Pure NumPy until :func:`marker_array`, which builds the ROS messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

__all__ = ["FLAT", "FRAME", "GOAL_COLOR", "LINE_WIDTH", "MAX_TARGET_RINGS", "OBSTACLE_COLOR", "PHASE_COLORS",
           "POLYTOPE_COLOR", "RING_SEGMENTS", "TARGET_COLOR", "TEXT_COLOR", "TEXT_HEIGHT", "box_section",
           "constraint_markers", "constraint_shapes", "goal_shapes", "halfspaces", "marker_array", "obstacle_shapes",
           "position_axes", "position_dim", "reference_positions", "ring", "scene", "Scene", "Shape", "shown_steps",
           "strip_of", "tracks_moving_target", "view_box"]

FRAME = "map"
MAX_TARGET_RINGS = 50
RING_SEGMENTS = 48
FLAT = 0.01  # thickness of the flat (2-D) cubes and discs, metres
LINE_WIDTH = 0.03
TEXT_HEIGHT = 0.2
PHASE_COLORS = ((0.2, 0.5, 1.0), (0.1, 0.8, 0.5), (0.9, 0.6, 0.1), (0.7, 0.3, 0.9))
OBSTACLE_COLOR = (0.9, 0.15, 0.15, 0.6)
GOAL_COLOR = (0.1, 0.8, 0.2, 0.4)
TARGET_COLOR = (0.2, 0.4, 1.0, 0.8)
POLYTOPE_COLOR = (1.0, 0.5, 0.0, 0.9)
TEXT_COLOR = (0.9, 0.9, 0.9, 1.0)


@dataclass(frozen=True)
class Shape:
    """One marker: ``kind`` is ``cube``, ``cylinder`` (centre and full extents ``scale``),
    ``line_list`` (point pairs), ``line_strip`` (a polyline) or ``text``; points ``[k, 3]``."""

    ns: str
    id: int
    kind: str
    color: tuple[float, float, float, float]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (LINE_WIDTH, LINE_WIDTH, LINE_WIDTH)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    text: str = ""


@dataclass(frozen=True)
class Scene:
    """The shapes of one problem, the view box ``(lo [3], hi [3])`` they are clipped to, and the
    constraint sets not drawn (``"name: reason"``)."""

    shapes: tuple[Shape, ...]
    box: tuple[np.ndarray, np.ndarray]
    not_drawn: tuple[str, ...] = ()


# ---- positions ------------------------------------------------------------------------------
def position_dim(problem) -> int:
    """2 or 3 where the problem's state has a position (see the module docstring), else 0."""
    goal_index = tuple(problem.goal_index)
    if problem.angle_index or len(goal_index) not in (2, 3):
        return 0
    return len(goal_index)


def position_axes(problem) -> dict[int, int]:
    """``{reference axis: position axis}`` for the reference axes that are positions."""
    if not position_dim(problem):
        return {}
    goal_index = list(problem.goal_index)
    out = {}
    for j, row in enumerate(np.asarray(problem.C, dtype=float)):
        nonzero = np.flatnonzero(row)
        if len(nonzero) == 1 and row[nonzero[0]] == 1.0 and nonzero[0] in goal_index:
            out[j] = goal_index.index(int(nonzero[0]))
    return out


def reference_positions(problem, r) -> np.ndarray:
    """``[T, d]`` positions of references ``r [T, q]``: ``(pinv(C) r_t)[goal_index]``."""
    states = np.atleast_2d(np.asarray(r, dtype=float)) @ np.linalg.pinv(np.asarray(problem.C, dtype=float)).T
    return states[:, list(problem.goal_index)]


def _pad3(p) -> np.ndarray:
    """``[k, d]`` points as ``[k, 3]`` (``z = 0`` for 2-D)."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    return np.concatenate([p, np.zeros((p.shape[0], 3 - p.shape[1]))], axis=1)


def tracks_moving_target(problem) -> bool:
    """``g_t`` (in positions) changes over the steps while ``Q_t`` stays the same (a tracking problem)."""
    Q = np.asarray(problem.Q, dtype=float)
    targets = reference_positions(problem, problem.goal_ref)
    return bool(np.allclose(Q, Q[0]) and not np.allclose(targets, targets[0]))


def view_box(problem, plan=None, pad: float = 1.0, grow: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """The box ``(lo [d], hi [d])`` around ``x0``, the goal, the targets and the plan's positions
    (``plan``: references ``[T, q]``), widened by ``max(pad, grow * extent)`` on each side."""
    pts = [np.asarray(problem.x0, dtype=float)[list(problem.goal_index)][None],
           np.asarray(problem.goal, dtype=float)[None], reference_positions(problem, problem.goal_ref)]
    if plan is not None:
        pts.append(reference_positions(problem, plan))
    pts = np.concatenate(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = np.maximum(pad, grow * (hi - lo))
    return lo - margin, hi + margin


# ---- half-spaces and their sections of the view box ---------------------------------------------
def halfspaces(con, axes: dict[int, int], d: int) -> list[tuple[np.ndarray, float]] | None:
    """The rows of ``G r <= h`` as ``(a [d], b)`` with ``a p <= b`` on positions, or None when a
    row has a coefficient on a reference axis that is not a position."""
    G, h = np.asarray(con.G, dtype=float), np.asarray(con.h, dtype=float)
    out = []
    for row, b in zip(G, h):
        if any(abs(v) > 0 and j not in axes for j, v in enumerate(row)):
            return None
        a = np.zeros(d)
        for j, i in axes.items():
            a[i] += row[j]
        if np.any(a != 0):
            out.append((a, float(b)))
    return out


def strip_of(rows: list[tuple[np.ndarray, float]]) -> tuple[int, float, float] | None:
    """``(axis, lo, hi)`` when every row bounds the same single axis (``lo``/``hi`` may be infinite)."""
    if not rows:
        return None
    axes = {int(np.flatnonzero(a)[0]) for a, _ in rows if np.count_nonzero(a) == 1}
    if len(axes) != 1 or any(np.count_nonzero(a) != 1 for a, _ in rows):
        return None
    i = axes.pop()
    lo, hi = -np.inf, np.inf
    for a, b in rows:
        if a[i] > 0:
            hi = min(hi, b / a[i])
        else:
            lo = max(lo, b / a[i])
    return i, lo, hi


def box_section(a: np.ndarray, b: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The points of ``{p : a p = b}`` on the edges of the box ``[lo, hi]`` (``[k, d]``): a segment's
    two ends in 2-D, a polygon's vertices in order around it in 3-D; empty if the box is missed."""
    d = len(a)
    pts = []
    for corner in range(2 ** d):
        v = np.array([hi[k] if corner >> k & 1 else lo[k] for k in range(d)])
        for k in range(d):
            if corner >> k & 1 or a[k] == 0 or hi[k] == lo[k]:
                continue
            t = (b - a @ v) / (a[k] * (hi[k] - lo[k]))
            if -1e-12 <= t <= 1 + 1e-12:
                p = v.copy()
                p[k] = lo[k] + min(max(t, 0.0), 1.0) * (hi[k] - lo[k])
                pts.append(p)
    if not pts:
        return np.zeros((0, d))
    pts = np.unique(np.round(np.array(pts), 12), axis=0)
    if d == 3 and len(pts) > 2:
        c = pts.mean(axis=0)
        u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 * np.linalg.norm(a) else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(a / np.linalg.norm(a), u)
        pts = pts[np.argsort(np.arctan2((pts - c) @ w, (pts - c) @ u))]
    return pts


def _steps_text(steps) -> str:
    steps = sorted(steps)
    if steps and steps == list(range(steps[0], steps[-1] + 1)):
        return f"steps {steps[0]}-{steps[-1]}" if len(steps) > 1 else f"step {steps[0]}"
    return f"{len(steps)} steps"


def _box3(lo, hi, d: int) -> tuple[np.ndarray, np.ndarray]:
    lo3, hi3 = np.zeros(3), np.zeros(3)
    lo3[:d], hi3[:d] = lo, hi
    return lo3, hi3


def _cube(ns, id_, lo3, hi3, color, d: int) -> Shape:
    """A cube over ``[lo3, hi3]``; flat (``FLAT`` thick, at ``z = 0``) in 2-D."""
    center, scale = (lo3 + hi3) / 2, hi3 - lo3
    if d == 2:
        center[2], scale[2] = 0.0, FLAT
    return Shape(ns, id_, "cube", color, tuple(map(float, center)), tuple(map(float, scale)))


# ---- the shapes of each kind of set ----------------------------------------------------------
def constraint_shapes(con, index: int, axes, d: int, lo, hi) -> tuple[list[Shape], str | None]:
    """Shapes of one AffineConstraint (namespace ``constraint/<index>``) and the reason it is not drawn."""
    ns = f"constraint/{index}"
    rows = halfspaces(con, axes, d)
    if rows is None:
        return [], f"{con.name}: bounds coordinates that are not positions"
    if not rows:
        return [], f"{con.name}: no bound on a position"
    rgb = PHASE_COLORS[index % len(PHASE_COLORS)]
    label = f"{con.name} ({_steps_text(con.steps)})"
    strip = strip_of(rows)
    shapes: list[Shape] = []
    if strip is not None:
        i, s_lo, s_hi = strip
        c_lo, c_hi = lo.copy(), hi.copy()
        c_lo[i], c_hi[i] = max(lo[i], s_lo), min(hi[i], s_hi)
        if c_lo[i] >= c_hi[i]:
            return [], f"{con.name}: outside the view box"
        lo3, hi3 = _box3(c_lo, c_hi, d)
        shapes.append(_cube(ns, 0, lo3, hi3, (*rgb, 0.25), d))
    segments = []
    for a, b in rows:
        section = box_section(a, b, lo, hi)
        if len(section) < 2:
            continue
        closed = np.concatenate([section, section[:1]]) if len(section) > 2 else section
        segments += [p for k in range(len(closed) - 1) for p in (closed[k], closed[k + 1])]
    if segments:
        shapes.append(Shape(ns, 1, "line_list", (*rgb, 0.9), points=_pad3(segments)))
    if not shapes:
        return [], f"{con.name}: outside the view box"
    anchor = _pad3(segments[0] if segments else (lo + hi) / 2)[0]
    shapes.append(Shape(ns, 2, "text", TEXT_COLOR, tuple(map(float, anchor)), (0, 0, TEXT_HEIGHT), text=label))
    return shapes, None


def obstacle_shapes(ob, index: int, axes, d: int, lo, hi) -> tuple[list[Shape], str | None]:
    """The rectangle as a cube (over the view box along the other axes) and, in 2-D, its outline."""
    if any(a not in axes for a in ob.axes):
        return [], f"{ob.name}: on coordinates that are not positions"
    ns = f"obstacle/{index}"
    o_lo, o_hi = lo.copy(), hi.copy()
    for a, l, u in zip(ob.axes, ob.lower, ob.upper):
        o_lo[axes[a]], o_hi[axes[a]] = l, u
    lo3, hi3 = _box3(o_lo, o_hi, d)
    shapes = [_cube(ns, 0, lo3, hi3, OBSTACLE_COLOR, d)]
    if d == 2:
        (x0, y0), (x1, y1) = o_lo, o_hi
        shapes.append(Shape(ns, 1, "line_strip", (*OBSTACLE_COLOR[:3], 1.0),
                            points=_pad3([(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)])))
    center = (lo3 + hi3) / 2
    shapes.append(Shape(ns, 2, "text", TEXT_COLOR, (float(center[0]), float(center[1]), float(hi3[2]) + 0.05),
                        (0, 0, TEXT_HEIGHT), text=ob.name))
    return shapes, None


def ring(center, radius: float, segments: int = RING_SEGMENTS) -> np.ndarray:
    """``[segments + 1, 3]`` points of the horizontal circle of ``radius`` around ``center`` (closed)."""
    t = np.linspace(0.0, 2 * np.pi, segments + 1)
    c = _pad3(center)[0]
    return np.stack([c[0] + radius * np.cos(t), c[1] + radius * np.sin(t), np.full_like(t, c[2])], axis=1)


def shown_steps(count: int, limit: int = MAX_TARGET_RINGS) -> list[int]:
    """At most ``limit`` steps of ``0..count-1``, evenly spread, the last one always included."""
    if count <= limit:
        return list(range(count))
    return sorted(set(np.linspace(0, count - 1, limit).round().astype(int).tolist()))


def goal_shapes(problem, d: int) -> list[Shape]:
    """The goal disc, or one target ring per shown step for a tracking problem."""
    radius = float(problem.success_radius)
    if tracks_moving_target(problem):
        targets = reference_positions(problem, problem.goal_ref)
        return [Shape("targets", int(t), "line_strip", TARGET_COLOR, points=ring(targets[t], radius))
                for t in shown_steps(len(targets))]
    c = _pad3(problem.goal)[0]
    return [Shape("goal", 0, "cylinder", GOAL_COLOR, tuple(map(float, c)), (2 * radius, 2 * radius, FLAT)),
            Shape("goal", 1, "text", TEXT_COLOR, (float(c[0]), float(c[1]), float(c[2]) + 0.05),
                  (0, 0, TEXT_HEIGHT), text=f"goal (success radius {radius:g})")]


def scene(problem, plan=None) -> Scene:
    """Every shape of ``problem``'s constraint sets and goal, clipped to the view box around the plan
    (``plan``: references ``[T, q]``); an empty scene for a problem without a position."""
    d = position_dim(problem)
    if not d:
        return Scene((), (np.zeros(3), np.zeros(3)))
    axes = position_axes(problem)
    lo, hi = view_box(problem, plan)
    shapes, skipped = [], []
    for k, con in enumerate(problem.state_constraints):
        s, why = constraint_shapes(con, k, axes, d, lo, hi)
        shapes += s
        if why:
            skipped.append(why)
    for k, ob in enumerate(problem.obstacles):
        s, why = obstacle_shapes(ob, k, axes, d, lo, hi)
        shapes += s
        if why:
            skipped.append(why)
    shapes += goal_shapes(problem, d)
    if skipped:
        corner = _pad3(np.array([lo[0], hi[1], *([hi[2]] if d == 3 else [])]))[0]
        shapes.append(Shape("not_drawn", 0, "text", TEXT_COLOR, tuple(map(float, corner)), (0, 0, TEXT_HEIGHT),
                            text="not drawn: " + "; ".join(skipped)))
    return Scene(tuple(shapes), _box3(lo, hi, d), tuple(skipped))


# ---- ROS messages ---------------------------------------------------------------------------
def marker_array(sc: Scene, stamp=None, frame: str = FRAME):
    """``visualization_msgs/MarkerArray``: a DELETEALL (the previous scene goes), then one ADD per shape."""

    kinds = {"cube": Marker.CUBE, "cylinder": Marker.CYLINDER, "line_list": Marker.LINE_LIST,
             "line_strip": Marker.LINE_STRIP, "text": Marker.TEXT_VIEW_FACING}
    header = Header(stamp=stamp or Time(), frame_id=frame)
    out = [Marker(header=header, action=Marker.DELETEALL)]
    for s in sc.shapes:
        out.append(Marker(
            header=header, ns=s.ns, id=int(s.id), type=kinds[s.kind], action=Marker.ADD,
            pose=Pose(position=Point(x=s.center[0], y=s.center[1], z=s.center[2]),
                      orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
            scale=Vector3(x=float(s.scale[0]), y=float(s.scale[1]), z=float(s.scale[2])),
            color=ColorRGBA(r=float(s.color[0]), g=float(s.color[1]), b=float(s.color[2]), a=float(s.color[3])),
            lifetime=Duration(), frame_locked=False,
            points=[Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in s.points], text=s.text))
    return MarkerArray(markers=out)


def constraint_markers(problem, plan=None, stamp=None):
    """:func:`marker_array` of :func:`scene` (what ``/lca/viz/constraints`` carries)."""
    return marker_array(scene(problem, plan), stamp)
