"""The graph's protocol: its message classes and the conversion between messages and arrays.

Shapes follow :mod:`lca_ros.core`: ``x: [N+1, n]``, ``u: [N, m]``, ``r, v: [N+1, q]``,
``a, w: [N, m]`` (or None without an input reference). Every ``parse_*`` function first runs
:func:`lca_ros.graph.arrays.check_dims` (the message is self-consistent) and then checks the
declared dimensions against the node's problem; both raise ``ValueError`` naming the field, which
the node logs before dropping the message (:func:`lca_ros.nodes.rejections.guarded`). The
``*_msg`` functions build the messages the nodes publish.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.result import SolveResult
from ..core.tracker import ILQRGains, LinearGains
from ..graph.arrays import check_dims, from_field, ros_type, to_field
from ..graph.msgs import messages
from ..graph.topics import FRAME

__all__ = ["MAX_GOAL_ABS", "Dual", "Header", "MarkerArray", "Path", "PlantState", "PoseStamped", "Reference",
           "SolveRequest", "String", "Time", "Trajectory", "cancel_msg", "dual_msg", "goal_rejected",
           "initial_trajectory_msg", "make_header", "parse_dual", "parse_reference", "parse_request",
           "parse_solve_result", "parse_trajectory", "path_msg", "positions", "reference_msg", "request_msg",
           "stamp_now", "trajectory_msg"]

# ---- the message classes (rosidl-generated: lca_msgs, std/geometry/nav/visualization msgs) -------
_m = messages()
Reference, Trajectory, Dual, PlantState = _m.Reference, _m.Trajectory, _m.Dual, _m.PlantState
SolveRequest = _m.SolveRequest
String, Header, Time = _m.String, _m.Header, _m.Time
PoseStamped, Pose, Point, Quaternion, Path = _m.PoseStamped, _m.Pose, _m.Point, _m.Quaternion, _m.Path
MarkerArray = _m.MarkerArray


def stamp_now():
    """``builtin_interfaces/Time`` of the current wall-clock time."""
    ns = time.time_ns()
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def make_header(frame_id: str = FRAME):
    """``std_msgs/Header`` stamped now."""
    return Header(stamp=stamp_now(), frame_id=frame_id)


def _expect(msg, field: str, want: int) -> None:
    got = int(getattr(msg, field))
    if got != int(want):
        name = ros_type(msg).split("/")[-1]
        raise ValueError(f"{name}.{field}: expected {want} for this problem, got {got}")


#: A goal this far from the origin (any coordinate) is implausible where the problem has no
#: workspace to check it against: the closed loop would run off to infinity.
MAX_GOAL_ABS = 1e3


def goal_rejected(problem, goal) -> str | None:
    """Why the plant ignores ``goal`` (in the coordinates ``problem.goal_index``), or None.

    Refused: a non-finite value; with a workspace (bounds of the reference ``C x``), a goal whose
    reference coordinates, those rows of ``C`` that read only goal coordinates, fall outside it;
    without one, any coordinate beyond :data:`MAX_GOAL_ABS`."""
    goal = np.asarray(goal, dtype=float)
    if not np.all(np.isfinite(goal)):
        return "not finite"
    if problem.workspace is not None:
        C = np.asarray(problem.C, dtype=float)
        idx = list(problem.goal_index)
        others = [j for j in range(C.shape[1]) if j not in idx]
        rows = [i for i in range(C.shape[0]) if not np.any(C[i, others])] if others else list(range(C.shape[0]))
        if rows:
            x = np.zeros(C.shape[1])
            x[idx] = goal
            r = (C @ x)[rows]
            lo, hi = (np.asarray(b, dtype=float)[rows] for b in problem.workspace)
            if np.any(r < lo) or np.any(r > hi):
                return f"outside the workspace {lo.tolist()} .. {hi.tolist()}"
            return None
    if np.any(np.abs(goal) > MAX_GOAL_ABS):
        return f"implausible (a coordinate beyond {MAX_GOAL_ABS:g}; the problem has no workspace)"
    return None


def parse_request(msg, problem) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """SolveRequest -> ``(x0 [n], u_init [N, m] or None, goal or None)``."""
    check_dims(msg)
    _expect(msg, "state_dim", problem.n)
    _expect(msg, "input_dim", problem.m)
    x0 = from_field(msg, "x0", (problem.n,))
    u_init = from_field(msg, "u_init", (problem.N, problem.m)) if len(msg.u_init) else None
    goal = np.asarray(msg.goal, dtype=float) if len(msg.goal) else None
    if goal is not None and goal.shape != (len(problem.goal_index),):
        raise ValueError(f"SolveRequest.goal: expected {len(problem.goal_index)} values, got {goal.size}")
    for name, value in (("x0", x0), ("u_init", u_init), ("goal", goal)):
        if value is not None and not np.all(np.isfinite(value)):
            raise ValueError(f"SolveRequest.{name}: not finite")
    for name in ("deadline", "tol", "margin"):
        if not np.isfinite(getattr(msg, name)) or getattr(msg, name) < 0:
            raise ValueError(f"SolveRequest.{name}: must be finite and >= 0, got {getattr(msg, name)}")
    if goal is not None:
        why = goal_rejected(problem, goal)
        if why is not None:
            raise ValueError(f"SolveRequest.goal {goal.tolist()}: {why}")
    return x0, u_init, goal


def parse_solve_result(msg, problem):
    """A ``Solve`` action result -> the :class:`~lca_ros.core.result.SolveResult` it carries (what
    the graph computed: its final Reference, Trajectory and Dual, the residual history)."""
    x, u, gains = parse_trajectory(msg.trajectory, problem)
    r, a, _ = parse_reference(msg.reference, problem)
    v, w = parse_dual(msg.dual, problem)
    d = msg.dual
    hist = {"primal_residual": list(msg.primal_residual_history), "dual_residual": list(msg.dual_residual_history),
            "rho": list(msg.rho_history), "tracker_iterations": [int(k) for k in msg.tracker_iterations_history],
            "stop_reason": d.stop_reason or msg.stop_reason}
    return SolveResult(method="admm", x=x, u=u, r=r, a=a, v=v, w=w, converged=bool(d.converged),
                       iterations=int(d.iteration), oracle_calls=int(d.oracle_calls), primal_residual=d.primal_residual,
                       dual_residual=d.dual_residual, rho=d.rho, gains=gains, wall_time_s=float(msg.solve_time),
                       history=hist)


def _reference_pair(msg, problem, ref_field: str, input_field: str):
    """The ``[N+1, q]`` array ``ref_field`` and, with an input reference, the ``[N, m]`` array
    ``input_field`` of a Reference or Dual, after the dimension and rho checks both share."""
    check_dims(msg)
    _expect(msg, "horizon", problem.N)
    _expect(msg, "ref_dim", problem.q)
    _expect(msg, "input_dim", problem.m if problem.has_input_reference else 0)
    if not (np.isfinite(msg.rho) and msg.rho > 0):  # (+inf and nan pass a bare `rho > 0`)
        raise ValueError(f"{ros_type(msg).split('/')[-1]}.rho: must be finite and > 0, got {msg.rho}")
    ref = from_field(msg, ref_field, (problem.N + 1, problem.q))
    inp = from_field(msg, input_field, (problem.N, problem.m)) if problem.has_input_reference else None
    return ref, inp


def parse_reference(msg, problem) -> tuple[np.ndarray, np.ndarray | None, float]:
    """Reference -> ``(r [N+1, q], a [N, m] or None, rho)``."""
    r, a = _reference_pair(msg, problem, "r", "a")
    return r, a, float(msg.rho)


def parse_dual(msg, problem) -> tuple[np.ndarray, np.ndarray | None]:
    """Dual -> ``(v [N+1, q], w [N, m] or None)``."""
    return _reference_pair(msg, problem, "v", "w")


def parse_trajectory(msg, problem):
    """Trajectory -> ``(x [N+1, n], u [N, m], gains)`` (LinearGains or ILQRGains; None for the initial
    iterate, iteration 0, :func:`initial_trajectory_msg`)."""
    check_dims(msg)
    N, n, m = problem.N, problem.n, problem.m
    _expect(msg, "horizon", N)
    _expect(msg, "state_dim", n)
    _expect(msg, "input_dim", m)
    x = from_field(msg, "x", (N + 1, n))
    u = from_field(msg, "u", (N, m))
    if msg.gain_type == "none":
        return x, u, None
    K = from_field(msg, "k_fb", (N, m, n))
    if msg.gain_type == "lqr_2dof":
        gains = LinearGains(K_fb=K, K_ff=from_field(msg, "k_ff", (N, m, msg.ff_dim)),
                            nu=from_field(msg, "nu", (N, m)))
    else:
        gains = ILQRGains(K=K)
    return x, u, gains


# ---- arrays -> message -----------------------------------------------------------------------
def request_msg(solve_id: int, x0, m: int, u_init=None, goal=None, warm_shift: int | None = None,
                max_iterations: int = 0, deadline: float = 0.0, start_step: int = 0, graph_id: int = 0,
                tol: float = 0.0, margin: float = 0.0):
    """``graph_id``: the requesting graph's (0: none); ``start_step``: the original time step the
    plan starts at (shrinking horizon; 0: none); ``warm_shift``: steps the previous plan
    advanced, to warm-start the duals (None: cold); ``max_iterations``: this solve's ADMM budget (0: the
    options' ``max_iters``); ``deadline``: its time budget in seconds from the stamp (0: none);
    ``tol``: its tolerance on both squared residuals (0: the dual node's ``tol``); ``margin``: the distance
    its sets are tightened by (:mod:`lca_ros.core.tighten`; 0: none)."""
    x0 = np.asarray(x0, dtype=float)
    return SolveRequest(header=make_header(FRAME), solve_id=int(solve_id), state_dim=x0.size, x0=to_field(x0),
                        input_dim=int(m), u_init=to_field(u_init), goal=to_field(goal),
                        warm_start=warm_shift is not None, shift=int(warm_shift or 0),
                        max_iterations=int(max_iterations), deadline=float(deadline),
                        start_step=int(start_step), graph_id=int(graph_id), tol=float(tol), margin=float(margin))


def cancel_msg(solve_id: int, m: int, graph_id: int = 0):
    """``SolveRequest(cancel)``: solve ``solve_id`` ends now in every layer node."""
    return SolveRequest(header=make_header(FRAME), solve_id=int(solve_id), input_dim=int(m), graph_id=int(graph_id),
                        cancel=True)


def reference_msg(solve_id: int, k: int, r, a, rho: float):
    r = np.asarray(r, dtype=float)
    return Reference(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=r.shape[0] - 1,
                     ref_dim=r.shape[1], r=to_field(r), input_dim=0 if a is None else np.shape(a)[1],
                     a=to_field(a), rho=float(rho))


def dual_msg(solve_id: int, k: int, v, w, rho: float, primal=0.0, dual=0.0, converged=False, finished=False,
             tracker_iterations: int = 0, oracle_calls: int = 0, stop_reason: str = ""):
    v = np.asarray(v, dtype=float)
    return Dual(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=v.shape[0] - 1,
                ref_dim=v.shape[1], v=to_field(v), input_dim=0 if w is None else np.shape(w)[1], w=to_field(w),
                rho=float(rho), primal_residual=float(primal), dual_residual=float(dual),
                converged=bool(converged), finished=bool(finished), tracker_iterations=int(tracker_iterations),
                oracle_calls=int(oracle_calls), stop_reason=str(stop_reason))


def trajectory_msg(solve_id: int, k: int, track):
    """A :class:`~lca_ros.core.tracker.TrackResult` as Trajectory(s, k)."""
    x, u, g = np.asarray(track.x), np.asarray(track.u), track.gains
    N, m = u.shape
    common = dict(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=N,
                  state_dim=x.shape[1], input_dim=m, x=to_field(x), u=to_field(u),
                  tracker_iterations=int(track.iterations))
    if isinstance(g, LinearGains):
        return Trajectory(**common, gain_type="lqr_2dof", k_fb=to_field(g.K_fb), ff_dim=g.K_ff.shape[2],
                          k_ff=to_field(g.K_ff), nu=to_field(g.nu))
    return Trajectory(**common, gain_type="ilqr", k_fb=to_field(g.K), ff_dim=0, k_ff=[], nu=[])


def initial_trajectory_msg(solve_id: int, x, u):
    """Trajectory(s, 0): the tracker's initial iterate ``x^0`` (the rollout of ``u^0``), ``u^0``, no gains
    (``gain_type`` ``none``). The planner's first r-update and the dual's first residuals start from it,
    so only the tracker rolls the dynamics out."""
    x, u = np.asarray(x), np.asarray(u)
    N, m = u.shape
    return Trajectory(header=make_header(FRAME), solve_id=int(solve_id), iteration=0, horizon=N,
                      state_dim=x.shape[1], input_dim=m, x=to_field(x), u=to_field(u), tracker_iterations=0,
                      gain_type="none", k_fb=[], ff_dim=0, k_ff=[], nu=[])


def positions(problem, states, reference: bool = False) -> np.ndarray:
    """``[T, 3]`` positions in the goal's coordinates (``goal_index``, zero-padded to 3) of
    states ``[T, n]`` (or of references ``[T, q]`` mapped back with ``pinv(C)``)."""
    s = np.atleast_2d(np.asarray(states, dtype=float))
    if reference:
        s = s @ np.linalg.pinv(np.asarray(problem.C, dtype=float)).T
    idx = list(problem.goal_index)[:3]
    out = np.zeros((s.shape[0], 3))
    out[:, : len(idx)] = s[:, idx]
    return out


def path_msg(points) -> object:
    header = make_header(FRAME)
    poses = [PoseStamped(header=header, pose=Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                                  orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))
             for p in np.asarray(points)]
    return Path(header=header, poses=poses)
