"""``lca-ros bag plot BAG [--out FILE]``: a recorded bag's plan, executed path and constraint markers as a PNG.

From a rosbag2 (MCAP) directory written by ``lca-ros launch --record``, the last message of each of
``/lca/viz/constraints`` (``visualization_msgs/MarkerArray``), ``/lca/viz/reference_path`` (the plan)
and ``/lca/viz/executed_path`` (``nav_msgs/Path``) is drawn in the ``x, y`` plane of frame ``map``
(a 3-D problem's top view) with matplotlib's Agg canvas (no display). Markers are drawn by type:
cubes as rectangles, cylinders as discs, line lists and strips as lines, text as labels, each in
the marker's colour.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from rosbags.rosbag2 import ReaderError
from visualization_msgs.msg import Marker

from ..graph.bag import read_bag
from ..graph.topics import TOPICS

__all__ = ["read_scene", "render", "plot_bag"]

PLAN_COLOR, EXECUTED_COLOR = "#3b82f6", "#f97316"


def read_scene(bag) -> dict:
    """``{"markers": [Marker], "plan": [T, 3] or None, "executed": [T, 3] or None}`` from the last
    message of each topic in ``bag``; ValueError (one line) when it is not a bag or has none of them."""

    T_CONSTRAINTS, T_REF_PATH, T_EXEC_PATH = (TOPICS[k].full() for k in ("viz/constraints", "viz/reference_path",
                                                                         "viz/executed_path"))

    path = Path(bag)
    if not path.exists():
        raise ValueError(f"{bag}: no such bag")
    last = {}
    try:
        for topic, _, msg in read_bag(path, [T_CONSTRAINTS, T_REF_PATH, T_EXEC_PATH]):
            last[topic] = msg
    except (ReaderError, OSError, ValueError, KeyError) as e:
        text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"{bag}: not a readable rosbag2 directory ({text})") from None
    if not last:
        raise ValueError(f"{bag}: none of {T_CONSTRAINTS}, {T_REF_PATH}, {T_EXEC_PATH} recorded")

    def points(path_msg):
        if path_msg is None or not path_msg.poses:
            return None
        return np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in path_msg.poses])

    markers = list(last[T_CONSTRAINTS].markers) if T_CONSTRAINTS in last else []
    return {"markers": markers, "plan": points(last.get(T_REF_PATH)), "executed": points(last.get(T_EXEC_PATH))}


def _draw_marker(ax, m) -> bool:
    """Draw one ADD marker's ``x, y`` footprint; False for a type this plot does not draw."""

    rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
    c, s = m.pose.position, m.scale
    if m.type == Marker.CUBE:
        ax.add_patch(Rectangle((c.x - s.x / 2, c.y - s.y / 2), s.x, s.y, facecolor=rgba, edgecolor="none", zorder=1))
    elif m.type == Marker.CYLINDER:
        ax.add_patch(Circle((c.x, c.y), s.x / 2, facecolor=rgba, edgecolor="none", zorder=1))
    elif m.type == Marker.LINE_LIST:
        pairs = [[(m.points[k].x, m.points[k].y), (m.points[k + 1].x, m.points[k + 1].y)]
                 for k in range(0, len(m.points) - 1, 2)]
        ax.add_collection(LineCollection(pairs, colors=[rgba], linewidths=1.5, zorder=2))
    elif m.type == Marker.LINE_STRIP:
        ax.plot([p.x for p in m.points], [p.y for p in m.points], color=rgba, linewidth=1.0, zorder=2)
    elif m.type == Marker.TEXT_VIEW_FACING:
        ax.text(c.x, c.y, m.text, fontsize=7, color="0.2", zorder=5, va="bottom")
    else:
        return False
    return True


def render(scene: dict, title: str = ""):
    """A matplotlib Figure (Agg canvas) of :func:`read_scene`'s result; returns ``(figure, axes, drawn)``."""

    fig = Figure(figsize=(7, 5.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    drawn = sum(_draw_marker(ax, m) for m in scene["markers"] if m.action == Marker.ADD)
    for key, color, style, label in (("plan", PLAN_COLOR, "--", "plan (reference path)"),
                                     ("executed", EXECUTED_COLOR, "-", "executed path")):
        p = scene[key]
        if p is not None:
            ax.plot(p[:, 0], p[:, 1], style, color=color, linewidth=2, marker=".", markersize=4, label=label, zorder=3)
    if scene["executed"] is not None:
        ax.plot(*scene["executed"][0, :2], "o", color="black", markersize=5, label="start", zorder=4)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m] (frame map)")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig, ax, drawn


def plot_bag(bag, out=None) -> dict:
    """Render ``bag`` to the PNG ``out`` (default ``BAG.png`` beside it); returns what was drawn."""
    scene = read_scene(bag)
    out = Path(out) if out is not None else Path(str(Path(bag)).rstrip("/") + ".png")
    fig, _, drawn = render(scene, title=Path(bag).name)
    try:
        fig.savefig(out, format="png")
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write ({e.strerror or e})") from None
    return {"out": str(out), "markers_drawn": int(drawn),
            "plan_points": 0 if scene["plan"] is None else len(scene["plan"]),
            "executed_points": 0 if scene["executed"] is None else len(scene["executed"])}
