"""The planner's constraint sets apart from the solver: big-M, outside faces, feasibility by LP and
the diagnosis that names the sets that admit no plan (every set acts on one step, so
feasibility is decided step by step)."""

from __future__ import annotations

import itertools

import numpy as np

from ..problem import Rectangle

__all__ = ["InfeasiblePlanError", "big_m", "diagnose", "feasible", "outside_faces"]


class InfeasiblePlanError(ValueError):
    """The planning problem is infeasible (or its solver failed); the message names the sets."""


def big_m(ob: Rectangle, workspace, margin: float | None = None) -> np.ndarray:
    """Per-face big-M ``[4]`` for ``ob`` (faces: below xmin, above xmax, below ymin, above ymax).

    Face ``j`` reads ``s_j(r) <= M_j b_j`` with ``s = (r_x - xmin, xmax - r_x, r_y - ymin,
    ymax - r_y)``; ``M_j`` is the largest ``s_j`` inside the workspace plus ``margin``
    (default: 1 % of the largest workspace span on the obstacle's axes, at least 1e-3).
    """
    lo, hi = (np.asarray(w, dtype=float) for w in workspace)
    i, j = ob.axes
    if not np.all(np.isfinite([lo[i], hi[i], lo[j], hi[j]])):
        raise ValueError(f"{ob.name}: big-M needs finite workspace bounds on axes {ob.axes}")
    (xmin, ymin), (xmax, ymax) = ob.lower, ob.upper
    worst = np.array([hi[i] - xmin, xmax - lo[i], hi[j] - ymin, ymax - lo[j]], dtype=float)
    if margin is None:
        margin = max(1e-3, 1e-2 * float(max(hi[i] - lo[i], hi[j] - lo[j])))
    return np.maximum(worst, 0.0) + margin


def _ranges(steps) -> str:
    steps = sorted(steps)
    out, start, prev = [], steps[0], steps[0]
    for s in steps[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if s is not None:
            start = prev = s
    return ("step " if len(steps) == 1 else "steps ") + ", ".join(out)


def feasible(G: np.ndarray, h: np.ndarray) -> bool:
    if G.shape[0] == 0:
        return True
    from scipy.optimize import linprog  # noqa: PLC0415  (SciPy only where the r-update needs a solver)

    res = linprog(np.zeros(G.shape[1]), A_ub=G, b_ub=h, bounds=(None, None), method="highs")
    return res.status != 2  # 2 = infeasible; anything else: not proven empty


def outside_faces(ob: Rectangle, q: int):
    """The 4 half-planes ``(g, h)`` (``g r <= h``) whose union is the complement of ``ob``."""
    i, j = ob.axes
    (xmin, ymin), (xmax, ymax) = ob.lower, ob.upper
    faces = []
    for axis, sign, bound in ((i, 1.0, xmin), (i, -1.0, -xmax), (j, 1.0, ymin), (j, -1.0, -ymax)):
        g = np.zeros(q)
        g[axis] = sign
        faces.append((g, bound))
    return faces


def _step_sets(t: int, q: int, cons, workspace, obstacles) -> list[tuple[str, list]]:
    """The named sets on ``r_t``, each a list of alternative ``(G, h)`` (an obstacle's outside is
    the union of its four faces)."""
    sets: list[tuple[str, list]] = []
    by_name: dict[str, list] = {}
    for c, steps in cons:
        if t in steps:
            by_name.setdefault(c.name, []).append((np.asarray(c.G, float), np.asarray(c.h, float)))
    for label, parts in by_name.items():
        G, h = np.vstack([G for G, _ in parts]), np.concatenate([h for _, h in parts])
        sets.append((f"state constraint '{label}'", [(G, h)]))
    if workspace is not None:
        lo, hi = workspace
        G = np.vstack([np.eye(q), -np.eye(q)])
        h = np.concatenate([hi, -lo])
        keep = np.isfinite(h)
        sets.append(("workspace bounds", [(G[keep], h[keep])]))
    for ob in obstacles:
        sets.append((f"obstacle '{ob.name}'", [(g[None, :], np.array([hb])) for g, hb in outside_faces(ob, q)]))
    return sets


def _culprit(sets: list[tuple[str, list]]) -> tuple[str, ...] | None:
    """The smallest group of ``sets`` whose intersection is empty (each alone, then pairs, ...)."""
    for k in range(1, len(sets) + 1):
        for combo in itertools.combinations(range(len(sets)), k):
            alts = itertools.product(*[sets[i][1] for i in combo])
            if not any(feasible(np.vstack([G for G, _ in alt]), np.concatenate([h for _, h in alt])) for alt in alts):
                return tuple(sets[i][0] for i in combo)
    return None


def diagnose(problem_name: str, N: int, q: int, cons, workspace, obstacles) -> str | None:
    """Why the constraint sets admit no plan, as one line, or ``None`` when every step is
    feasible. Per step (the sets never couple steps), the smallest group of named sets whose
    intersection is empty; steps with the same culprit group are merged into ranges.

    ``cons``: ``[(AffineConstraint, steps)]`` at steps >= 1; ``workspace``: ``(lo, hi)`` or None."""
    culprits: dict[tuple, list[int]] = {}
    for t in range(1, N + 1):
        found = _culprit(_step_sets(t, q, cons, workspace, obstacles))
        if found:
            culprits.setdefault(found, []).append(t)
    if not culprits:
        return None
    parts = []
    for names, steps in culprits.items():
        if len(names) == 1:
            parts.append(f"{names[0]} is empty at {_ranges(steps)}")
        else:
            parts.append(f"{' together with '.join(names)} is infeasible at {_ranges(steps)}")
    return f"{problem_name}: " + "; ".join(parts)
