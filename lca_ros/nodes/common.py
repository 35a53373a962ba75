"""What the solver nodes share: topic names, message <-> array conversion, per-solve problems.

Shapes follow :mod:`lca_ros.core`: ``x: [N+1, n]``, ``u: [N, m]``, ``r, v: [N+1, q]``,
``a, w: [N, m]`` (or None without an input reference). Every ``parse_*`` function first runs
:func:`lca_ros.graph.check_dims` (the message is self-consistent) and then checks the declared
dimensions against the node's problem; both raise ``ValueError`` naming the field, which the
node logs (warn) before dropping the message (:func:`guarded`).
"""

from __future__ import annotations

import functools
import os
import signal
from dataclasses import dataclass

import numpy as np

from ..scenarios.data import plant_defaults
from ..graph.arrays import check_dims, from_field, ros_type, to_field
from ..graph.msgs import messages as _messages
from ..graph.qos import QOS_LATCHED, QoSProfile

# ---- the message classes (rosidl-generated: lca_msgs, std/geometry/nav msgs) -----------------------
_m = _messages()
Reference, Trajectory, Dual, PlantState, SolveRequest = _m.Reference, _m.Trajectory, _m.Dual, _m.PlantState, _m.SolveRequest
String, Header, Time = _m.String, _m.Header, _m.Time
PoseStamped, Pose, Point, Quaternion, Path = _m.PoseStamped, _m.Pose, _m.Point, _m.Quaternion, _m.Path
MarkerArray = _m.MarkerArray


def stamp_now():
    """``builtin_interfaces/Time`` of the current wall-clock time."""
    import time

    ns = time.time_ns()
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def make_header(frame_id: str = ""):
    """``std_msgs/Header`` stamped now."""
    return Header(stamp=stamp_now(), frame_id=frame_id)

# ---- names ---------------------------------------------------------------------------------
NS = "/lca"
NODE_NAMES = {"planner": "/lca/planner", "tracker": "/lca/tracker", "dual": "/lca/dual", "plant": "/lca/plant"}
LAUNCHER_NAME = "/lca/launcher"
T_REQUEST = "/lca/solve_request"
T_REFERENCE = "/lca/reference"
T_TRAJECTORY = "/lca/trajectory"
T_DUAL = "/lca/dual"
T_STATE = "/lca/plant/state"
T_SUMMARY = "/lca/plant/summary"
T_REF_PATH = "/lca/viz/reference_path"
T_EXEC_PATH = "/lca/viz/executed_path"
T_CONSTRAINTS = "/lca/viz/constraints"  # visualization_msgs/MarkerArray of the constraint sets, latched (lca_ros.viz)
T_GOAL = "/lca/goal"
T_SOLUTION_REFERENCE = "/lca/solution/reference"  # the final Reference of each solve, latched
T_SOLUTION_TRAJECTORY = "/lca/solution/trajectory"  # the final Trajectory of each solve, latched
T_READY = "/lca/ready"  # std_msgs/String "<node name>", latched: start-up handshake
T_HEARTBEAT = "/lca/heartbeat"  # std_msgs/String "<node name>" every HEARTBEAT_PERIOD_S
HEARTBEAT_PERIOD_S = 0.25
FRAME = "map"

#: Protocol topics (request, Reference, Trajectory, Dual) keep every sample of a solve (a burst of
#: iterations must not be dropped), writers and readers transient local: a reader that has matched
#: a writer may not yet be matched by it (the two sides learn of each other separately), and a
#: volatile reader misses what was published in that window for good. The readiness checks count
#: matches, which other readers (the launcher, a bag) can make up: across two hosts with 30 % loss
#: the planner missed the first SolveRequest this way and the solve never started. A late reader
#: gets the writer's last 100 samples; samples of solves not requested are bounded (SolverNode).
#: Writers stay KEEP_LAST: a slow reader never blocks a node's publish.
QOS_PROTOCOL = QoSProfile(depth=100, transient_local=True)
#: What the layer nodes read protocol topics with: reliable KEEP_ALL, so a flood from a stranger
#: cannot evict the graph's own samples from the reader's cache (a KEEP_LAST reader drops its
#: oldest); a full reader refuses new samples and a reliable writer repairs them later. Transient
#: local as the writers (a foreign writer must be too, or it does not match).
QOS_PROTOCOL_READER = QoSProfile(depth=0, transient_local=True)
#: The same for readers of the latched or transient-local topics (solutions, Duals for the launcher).
QOS_LATCHED_READER = QOS_PROTOCOL_READER
#: The Dual topic: as the other protocol topics (the launcher once lost a solve's first Duals to
#: the same window).
QOS_DUAL = QOS_PROTOCOL
QOS_READY = QoSProfile(depth=32, transient_local=True)  # keyless: the reader keeps every writer's
QOS_SUMMARY = QOS_LATCHED
#: The solution topics: only the dual node, which sees every iteration, republishes the last one,
#: so the plant and the launcher need not read the per-iteration protocol traffic. Latched: a late
#: subscriber gets the latest solution.
QOS_SOLUTION = QOS_LATCHED
#: A reader that must see every solution (the launcher): a fast MPC loop's next solution may
#: arrive before the reader has taken the last one.
QOS_SOLUTION_ALL = QoSProfile(depth=64, transient_local=True)
# (the dual node's solution writers keep as many: with a depth-1 writer, a fast MPC loop's next
# solution could replace solve 1's before the launcher had it, "first solve's solution not received")

#: ``--set`` keys that are node parameters, not problem/option overrides (see :func:`split_overrides`).
GRAPH_KEYS = ("node_timeout", "plant_integrator", "plant_substeps", "mismatch", "noise", "noise_std",
              "noise_seed", "mpc_every", "mpc_steps", "mpc_max_iters", "mpc_deadline", "plant_rate_hz",
              "wait_launcher", "watch_parent", "mpc_mode", "mpc_hold", "graph_id")


# ---- ROS parameters ------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """A node parameter's description and range (a ROS ``ParameterDescriptor``)."""

    description: str
    value_range: tuple | None = None
    read_only: bool = False
    choices: tuple | None = None  # the allowed values of a string parameter (checked by check_params)


#: What the dual node owns (ADMMOptions fields; defaults: the scenario's options with ``--set``).
DUAL_PARAMS = {
    "rho": Param("initial ADMM penalty rho^0 of each solve", (1e-9, 1e9)),
    "tol": Param("convergence threshold on both squared residuals", (1e-15, 1e6)),
    "max_iters": Param("ADMM iteration limit per solve", (1, 10**7)),
    "balance_rho": Param("residual balancing of rho (Boyd et al. eq. 3.13)"),
    "mu": Param("residual balancing: rescale rho when one residual exceeds mu times the other", (1.0, 1e6)),
    "tau": Param("residual balancing: the factor rho is multiplied or divided by", (1.0, 1e3)),
    "rho_max": Param("upper bound of rho under residual balancing", (1e-9, 1e12)),
    "rho_rule": Param("penalty rule: 'spectral' (Xu et al. 2017, balancing as its fallback) or 'balance'"),
    "stall_iters": Param("iterations without progress of the primal residual that end a constrained solve "
                         "as stalled (0: never)", (0, 10**7)),
}
#: What the tracker node owns.
TRACKER_PARAMS = {
    "tracker_iters": Param("warm-started iLQR iterations per (x, u)-update (eq. 6b)", (1, 10**4)),
    "tracker_tol": Param("iLQR stopping tolerance on the cost decrease", (0.0, 1e6)),
}
#: What the plant owns: its configuration, fixed once it runs (read-only parameters).
PLANT_PARAMS = {
    "mpc": Param("receding horizon: re-solve every mpc_every steps", read_only=True),
    "mpc_every": Param("re-solve every this many plant steps", (1, 10**6), True),
    "mpc_steps": Param("closed-loop length in steps with mpc (0: twice the horizon)", (0, 10**8), True),
    "mpc_max_iters": Param("ADMM iterations per re-solve (0: no cap)", (0, 10**7), True),
    "mpc_deadline": Param("a re-solve's time budget, as a fraction of the time to the next boundary (0: none)",
                          (0.0, 1.0), True),
    "plant_rate_hz": Param("plant steps per second (wall clock)", (1e-3, 1e4), True),
    "plant_integrator": Param("'rk4' (plant_substeps per step) or 'model' (the solver's discretisation)",
                              read_only=True, choices=("rk4", "model")),
    "plant_substeps": Param("RK4 substeps per plant step", (1, 10**4), True),
    "mismatch": Param("system parameters scaled in the plant, YAML mapping, e.g. {m_p: 1.2}", read_only=True),
    "noise": Param("process noise H w where the problem has H", read_only=True),
    "noise_std": Param("std of Gaussian noise added to the state each step", (0.0, 1e6), True),
    "noise_seed": Param("seed of the process noise", (0, 2**31 - 1), True),
    "wait_launcher": Param("wait for /lca/launcher before the first request", read_only=True),
    "mpc_mode": Param("'shrinking' (re-solve the remaining steps to the final time) or 'receding' (the same "
                      "horizon from every state)", read_only=True, choices=("shrinking", "receding")),
    "mpc_hold": Param("shrinking: seconds the last feedback law holds the plan's final state after the final time",
                      (0.0, 1e6), True),
}


#: What every node of one graph shares: the id its launcher draws (:func:`new_graph_id`).
GRAPH_DEFAULTS = {"graph_id": 0}
GRAPH_PARAMS = {
    "graph_id": Param("the graph this node belongs to: the plant stamps its SolveRequests with it, the solver "
                      "nodes serve their own graph's requests first (0: every request is the graph's own)",
                      (0, 2**63 - 1), True),
}


def new_graph_id() -> int:
    """A random graph id in ``[1, 2**63)`` (a launch's; see ``SolveRequest.graph_id``)."""
    import secrets

    return 1 + secrets.randbelow(2**63 - 1)


def _fmt(v) -> str:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return repr(v)
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)


def check_value(name: str, value, like, param: Param | None = None):
    """``value`` of parameter ``name`` checked against the type of ``like`` (its default) and
    ``param``'s range (inclusive) or choices; returns it (an int for an integer parameter, a float
    for a real one); ValueError naming the parameter, the allowed values and what it got."""
    lo, hi = param.value_range if param is not None and param.value_range else (None, None)
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if isinstance(like, bool):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return bool(value)
    if isinstance(like, int):
        # an int as it is (a float compare loses integers above 2**53), a float only if integral
        integral = number and (isinstance(value, (int, np.integer)) or (np.isfinite(value) and float(value).is_integer()))
        if not (integral and (lo is None or int(value) >= lo) and (hi is None or int(value) <= hi)):
            where = f" in [{lo}, {hi}]" if lo is not None else ""
            raise ValueError(f"{name} must be an integer{where}, got {_fmt(value)}")
        return int(value)
    if isinstance(like, float):
        if not (number and np.isfinite(value) and (lo is None or value >= lo) and (hi is None or value <= hi)):
            where = f" in [{lo:g}, {hi:g}]" if lo is not None else ""
            raise ValueError(f"{name} must be a number{where}, got {_fmt(value)}")
        return float(value)
    if isinstance(like, str):
        choices = param.choices if param is not None else None
        if not isinstance(value, str) or (choices and value not in choices):
            what = f"one of {list(choices)}" if choices else "a string"
            raise ValueError(f"{name} must be {what}, got {value!r}")
        return value
    if isinstance(like, dict):
        if isinstance(value, str):  # a dict-valued parameter is a YAML string in ROS
            import yaml

            try:
                value = yaml.safe_load(value) or {}
            except yaml.YAMLError:
                pass
        if not isinstance(value, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in value.values()):
            raise ValueError(f"{name} must be a mapping of names to numbers, e.g. {{m_p: 1.2}}, got {value!r}")
        return {str(k): float(v) for k, v in value.items()}
    return value


#: the plant's settings when nothing sets them: ``sim/plant.yaml``, their one source
PLANT_DEFAULTS = plant_defaults()


def check_params(params: dict, declared: dict | None = None, defaults: dict | None = None) -> dict:
    """The node parameters in ``params`` that ``declared`` (default :data:`PLANT_PARAMS` and
    :data:`GRAPH_PARAMS`, with their defaults) knows, checked by :func:`check_value` against their
    declared type and range before any node starts; others pass through unchecked. ValueError
    naming the first bad one."""
    if declared is None:
        declared = {**PLANT_PARAMS, **GRAPH_PARAMS}
    if defaults is None:
        defaults = {**PLANT_DEFAULTS, **GRAPH_DEFAULTS}
    out = dict(params)
    for k, v in params.items():
        if k in declared and k in defaults:
            out[k] = check_value(k, v, defaults[k], declared[k])
    mismatch = out.get("mismatch")
    bad = {k: v for k, v in mismatch.items() if not v > 0} if isinstance(mismatch, dict) else {}
    if bad:
        raise ValueError(f"mismatch factors must be > 0, got {bad}")
    return out


def _getter(obj):
    return obj.get if isinstance(obj, dict) else lambda k: getattr(obj, k)


def declare(node, params: dict, defaults, types) -> dict:
    """Declare each of ``params`` on ``node`` with its default from ``defaults`` and the type of
    its value in ``types`` (mappings or objects with those attributes: ``--set rho=25`` is still a
    double); returns ``{name: value}`` (``--ros-args`` over ``--set`` over the scenario's)."""
    value, like = _getter(defaults), _getter(types)
    out = {}
    for k, p in params.items():
        v = value(k)
        if isinstance(like(k), float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        out[k] = node.declare_parameter(k, v, p.description, p.value_range, p.read_only)
    return out


def options_from_params(node, options, names) -> object:
    """``options`` (ADMMOptions) with the node's current values of parameters ``names``."""
    import dataclasses

    return dataclasses.replace(options, **{k: node.get_parameter(k) for k in names})


def options_validator(node, options, names):
    """A set-parameters check: the reason ADMMOptions refuses the new values, or None."""
    import dataclasses

    def check(new: dict) -> str | None:
        current = {k: node.get_parameter(k) for k in names}
        try:
            dataclasses.replace(options, **{**current, **{k: v for k, v in new.items() if k in names}})
        except (TypeError, ValueError) as e:
            return str(e)
        return None

    return check


def split_overrides(overrides: dict | None) -> tuple[dict, dict]:
    """``--set`` pairs -> (problem/option overrides for :func:`lca_ros.api.resolve`, node parameters)."""
    overrides = dict(overrides or {})
    graph = {k: overrides.pop(k) for k in list(overrides) if k in GRAPH_KEYS}
    return overrides, graph


# ---- message -> arrays -----------------------------------------------------------------------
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
    if not np.isfinite(msg.deadline) or msg.deadline < 0:
        raise ValueError(f"SolveRequest.deadline: must be finite and >= 0, got {msg.deadline}")
    if goal is not None:
        why = goal_rejected(problem, goal)
        if why is not None:
            raise ValueError(f"SolveRequest.goal {goal.tolist()}: {why}")
    return x0, u_init, goal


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
    """Trajectory -> ``(x [N+1, n], u [N, m], gains)`` (LinearGains or ILQRGains)."""
    from ..core.tracker import ILQRGains, LinearGains

    check_dims(msg)
    N, n, m = problem.N, problem.n, problem.m
    _expect(msg, "horizon", N)
    _expect(msg, "state_dim", n)
    _expect(msg, "input_dim", m)
    x = from_field(msg, "x", (N + 1, n))
    u = from_field(msg, "u", (N, m))
    K = from_field(msg, "k_fb", (N, m, n))
    if msg.gain_type == "lqr_2dof":
        gains = LinearGains(K_fb=K, K_ff=from_field(msg, "k_ff", (N, m, msg.ff_dim)),
                            nu=from_field(msg, "nu", (N, m)))
    else:
        gains = ILQRGains(K=K)
    return x, u, gains


# ---- arrays -> message -----------------------------------------------------------------------
def request_msg(solve_id: int, x0, m: int, u_init=None, goal=None, warm_shift: int | None = None,
                max_iterations: int = 0, deadline: float = 0.0, start_step: int = 0, graph_id: int = 0):
    """``graph_id``: the requesting graph's (0: none); ``start_step``: the original time step the
    plan starts at (shrinking horizon; 0: none); ``warm_shift``: steps the previous plan
    advanced, to warm-start the duals (None: cold); ``max_iterations``: this solve's ADMM budget (0: the options' ``max_iters``); ``deadline``:
    its time budget in seconds from the stamp (0: none)."""
    x0 = np.asarray(x0, dtype=float)
    return SolveRequest(header=make_header(FRAME), solve_id=int(solve_id), state_dim=x0.size, x0=to_field(x0),
                        input_dim=int(m), u_init=to_field(u_init), goal=to_field(goal),
                        warm_start=warm_shift is not None, shift=int(warm_shift or 0),
                        max_iterations=int(max_iterations), deadline=float(deadline),
                        start_step=int(start_step), graph_id=int(graph_id))


def reference_msg(solve_id: int, k: int, r, a, rho: float):
    r = np.asarray(r, dtype=float)
    return Reference(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=r.shape[0] - 1,
                     ref_dim=r.shape[1], r=to_field(r), input_dim=0 if a is None else np.shape(a)[1],
                     a=to_field(a), rho=float(rho))


def dual_msg(solve_id: int, k: int, v, w, rho: float, primal=0.0, dual=0.0, converged=False, finished=False,
             tracker_iterations: int = 0, oracle_calls: int = 0):
    v = np.asarray(v, dtype=float)
    return Dual(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=v.shape[0] - 1,
                ref_dim=v.shape[1], v=to_field(v), input_dim=0 if w is None else np.shape(w)[1], w=to_field(w),
                rho=float(rho), primal_residual=float(primal), dual_residual=float(dual),
                converged=bool(converged), finished=bool(finished), tracker_iterations=int(tracker_iterations),
                oracle_calls=int(oracle_calls))


def trajectory_msg(solve_id: int, k: int, track):
    """A :class:`~lca_ros.core.tracker.TrackResult` as Trajectory(s, k)."""
    from ..core.tracker import LinearGains

    x, u, g = np.asarray(track.x), np.asarray(track.u), track.gains
    N, m = u.shape
    common = dict(header=make_header(FRAME), solve_id=int(solve_id), iteration=int(k), horizon=N,
                  state_dim=x.shape[1], input_dim=m, x=to_field(x), u=to_field(u),
                  tracker_iterations=int(track.iterations))
    if isinstance(g, LinearGains):
        return Trajectory(**common, gain_type="lqr_2dof", k_fb=to_field(g.K_fb), ff_dim=g.K_ff.shape[2],
                          k_ff=to_field(g.K_ff), nu=to_field(g.nu))
    return Trajectory(**common, gain_type="ilqr", k_fb=to_field(g.K), ff_dim=0, k_ff=[], nu=[])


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


# ---- per-solve problem -----------------------------------------------------------------------
@dataclass
class SolveState:
    """Bookkeeping of the solve a node is working on."""

    solve_id: int
    problem: object
    x0: np.ndarray
    x: np.ndarray  # x^k
    u: np.ndarray  # u^k
    k: int = 0
    active: bool = True
    key: object = None  # goal key of the layer objects
    start: int = 0  # shrinking horizon: the original step the plan starts at (0: the problem as it is)
    progress_at: float = 0.0  # time.monotonic() of its last new iteration
    own: bool = True  # requested by this node's graph (see SolverNode)


class ProblemCache:
    """The node's problem for a SolveRequest: the spec's problem with ``x0`` replaced, and, when
    the request carries a goal, the scenario re-resolved with that goal (layer objects cached)."""

    def __init__(self, spec, target: str, ic: int, seed: int, overrides: dict, logger) -> None:
        self.spec, self.target, self.ic, self.seed = spec, target, ic, seed
        self.overrides, self.logger = dict(overrides or {}), logger
        self._by_goal: dict = {None: spec.problem}
        self._advanced: dict = {}  # (goal key, start step) -> the shrinking-horizon problem

    def base(self, goal=None):
        key = None if goal is None or np.allclose(goal, self.spec.problem.goal) else tuple(np.round(goal, 12))
        if key not in self._by_goal:
            from ..api.problems import resolve
            from ..api.spec import InputError

            try:
                self._by_goal[key] = resolve(self.target, self.ic, self.seed,
                                                 {**self.overrides, "goal": list(key)}).problem
            except InputError as e:
                self.logger.warn(f"goal {list(key)} not supported by {self.target} ({e}); keeping its goal")
                self._by_goal[key] = self.spec.problem
        return key, self._by_goal[key]

    def advanced(self, key, base, start: int):
        """``base`` (the problem of goal ``key``) advanced to original step ``start``, cached."""
        from ..core.shrinking import advance

        if (key, start) not in self._advanced:
            self._advanced[(key, start)] = advance(base, start)
        return self._advanced[(key, start)]

    def for_request(self, x0, goal=None, start: int = 0):
        """The problem of a request: the goal's, advanced to original step ``start`` (shrinking
        horizon, :func:`lca_ros.core.shrinking.advance`) and from ``x0``."""
        key, base = self.base(goal)
        if start:
            return key, self.advanced(key, base, int(start)).replace(x0=np.asarray(x0, dtype=float))
        if np.array_equal(np.asarray(x0, dtype=float), np.asarray(base.x0, dtype=float)):
            return key, base
        return key, base.replace(x0=np.asarray(x0, dtype=float))


#: The topic each message type is read from by the layer nodes (the plant overrides it: it reads
#: the solution topics), for the rejection log.
READ_TOPICS = {"SolveRequest": T_REQUEST, "Reference": T_REFERENCE, "Trajectory": T_TRAJECTORY, "Dual": T_DUAL,
               "PoseStamped": T_GOAL}


def rejection_log(obj):
    """The node object's :class:`~lca_ros.graph.ratelog.RateLimitedLog` (created on first use)."""
    log = getattr(obj, "_rejections", None)
    if log is None:
        from ..graph.ratelog import RateLimitedLog

        log = obj._rejections = RateLimitedLog(obj.node.get_logger())
    return log


def reject(obj, msg, reason: str) -> None:
    """Log (rate limited: topic, reason) that ``obj``'s node dropped ``msg``."""
    kind = ros_type(msg).split("/")[-1]
    topic = getattr(obj, "read_topics", READ_TOPICS).get(kind, kind)
    where = f"solve {getattr(msg, 'solve_id', '?')}, iteration {getattr(msg, 'iteration', '?')}"
    rejection_log(obj).warn(topic, f"{kind}: {reason}", line=f"rejected a sample on {topic}: {kind} ({where}): {reason}")


def guarded(method):
    """Drop a message a callback cannot take (any exception but an infeasible plan, which is the
    user's problem and fatal) with one rate-limited log line naming the topic and the reason;
    the node keeps running."""

    @functools.wraps(method)
    def wrapper(self, msg):
        try:
            return method(self, msg)
        except Exception as e:  # noqa: BLE001  (a hostile sample must not end the node)
            from ..core.planner import InfeasiblePlanError

            if isinstance(e, InfeasiblePlanError):
                raise
            reject(self, msg, str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}")
    return wrapper


def buffer_put(buf: dict, key, value, keep=lambda key: False, limit: int = 64) -> None:
    """``buf[key] = value``; beyond ``limit`` entries for which ``keep(key)`` is false, the oldest
    such entries (insertion order) go first."""
    buf[key] = value
    others = [k for k in buf if not keep(k)]
    for k in others[: max(0, len(others) - limit)]:
        del buf[k]


def drop_older(buf: dict, solve_id: int) -> None:
    for key in [k for k in buf if k[0] < solve_id]:
        del buf[key]


#: A layer node takes iteration ``k`` of the solve it works on only for ``k`` in
#: ``[s.k - 1, s.k + ITERATION_WINDOW]`` (the ring never runs further ahead); an early message of a
#: solve whose request has not arrived yet only for ``k <= ITERATION_WINDOW``.
ITERATION_WINDOW = 2
#: A solve with no new iteration for this long is abandoned when another request waits for it.
ABANDON_AFTER_S = 5.0
SEEN_IDS = 4096  # request ids remembered, to refuse duplicates and replays


class SolverNode:
    """What the planner, tracker and dual nodes share: the solve in progress, its message
    buffers (named in ``buffers``, keyed by ``(solve_id, iteration)``) and the SolveRequest
    handling, which starts every layer from the same initial guess as ``solve_admm``.

    Ordering without knowing who published a request (rclpy gives a subscription no publisher
    gid): solve ids are not compared, so no id, however large, makes a later one stale. A
    request whose id was seen already is a duplicate (ignored). One solve runs at a time; a
    request that comes while one runs waits and starts when it ends (the latest waiting request
    wins: a flood is coalesced); a solve without progress for :data:`ABANDON_AFTER_S` while a
    request waits is abandoned. The graph's own requests (``SolveRequest.graph_id`` equal to
    the node's ``graph_id`` parameter; every request, for a node without one) come first: one
    preempts a solve of a foreign request at once, and a foreign request neither displaces a
    waiting own one nor abandons an own solve. Protocol messages are buffered only for the solve
    in progress within its iteration window, or as early messages of a solve not yet requested
    (bounded)."""

    buffers: tuple[str, ...] = ()
    first_iteration = 0  # the iteration whose input the node waits for first

    def __init__(self, spec, cache: "ProblemCache", node) -> None:
        self.spec, self.cache, self.node = spec, cache, node
        self.solve: SolveState | None = None
        self.waiting = None  # the latest SolveRequest that came while a solve was running
        self.seen: dict[int, None] = {}  # request ids seen, oldest first (bounded)
        self.graph_id = int(declare(node, GRAPH_PARAMS, GRAPH_DEFAULTS, GRAPH_DEFAULTS)["graph_id"])
        for name in self.buffers:
            setattr(self, name, {})
        node.create_timer(0.5, self.abandon_stalled)

    @property
    def current(self) -> int:
        """The id of the solve in progress (or the last one), 0 before the first."""
        return 0 if self.solve is None else self.solve.solve_id

    def running(self) -> bool:
        return self.solve is not None and self.solve.active

    def own(self, msg) -> bool:
        """Whether SolveRequest ``msg`` is this node's graph's (every request is, without a graph_id)."""
        return self.graph_id == 0 or int(msg.graph_id) == self.graph_id

    @guarded
    def on_request(self, msg) -> None:
        """SolveRequest: start it now, or let it wait for the solve in progress (see the class)."""
        parse_request(msg, self.spec.problem)
        sid = int(msg.solve_id)
        if sid in self.seen:
            reject(self, msg, "duplicate solve id")
            return
        self.seen[sid] = None
        while len(self.seen) > SEEN_IDS:
            del self.seen[next(iter(self.seen))]
        s, own = self.solve, self.own(msg)
        if not self.running():
            self.begin(msg)
        elif own and not s.own:  # the graph's own request preempts a foreign solve at once
            self.node.get_logger().info(f"preempted solve {s.solve_id} (not this graph's request) for solve {sid}")
            self.waiting = msg
            self.end(s)
        elif own or self.waiting is None or not self.own(self.waiting):
            self.waiting = msg  # the latest wins, but never a foreign request over an own one
        else:
            reject(self, msg, "not this graph's request, and one of its own waits")

    def begin(self, msg) -> "SolveState":
        """Start the solve of SolveRequest ``msg`` and run what its buffered inputs allow."""
        import time

        from ..core.admm import initial_guess

        x0, u_init, goal = parse_request(msg, self.spec.problem)
        start = int(msg.start_step)
        if start >= self.spec.problem.N:
            raise ValueError(f"SolveRequest.start_step: must be below the horizon {self.spec.problem.N}, got {start}")
        key, problem = self.cache.for_request(x0, goal, start)
        x, u = initial_guess(problem, u_init)
        sid = int(msg.solve_id)
        self.solve = SolveState(sid, problem, x0, x, u, k=self.first_iteration, key=key, start=start,
                                own=self.own(msg))
        self.solve.progress_at = time.monotonic()
        for name in self.buffers:  # what is left of other solves that were requested is stale
            buf = getattr(self, name)
            for k in [k for k in buf if k[0] != sid and k[0] in self.seen]:
                del buf[k]
        self.started(self.solve, msg)
        return self.solve

    def started(self, s: "SolveState", msg) -> None:
        """What the node does when solve ``s`` starts (default: run what is buffered)."""
        self.advance()

    def end(self, s: "SolveState") -> None:
        """Solve ``s`` is over (converged, finished or abandoned): start the waiting request."""
        s.active = False
        if self.waiting is not None:
            msg, self.waiting = self.waiting, None
            self.begin(msg)

    def abandon_stalled(self) -> None:
        import time

        s = self.solve
        if self.waiting is not None and s is not None and s.active and (self.own(self.waiting) or not s.own) \
                and time.monotonic() - s.progress_at > ABANDON_AFTER_S:
            self.node.get_logger().warn(f"abandoned solve {s.solve_id} at iteration {s.k} (no input for "
                                        f"{ABANDON_AFTER_S:g} s) for solve {self.waiting.solve_id}")
            self.end(s)

    def accepts(self, solve_id: int, k: int) -> bool:
        """Whether iteration ``k`` of solve ``solve_id`` may be buffered (see the class)."""
        s = self.solve
        if s is not None and s.active and solve_id == s.solve_id:
            return s.k - 1 <= k <= s.k + ITERATION_WINDOW
        pending = solve_id not in self.seen or (self.waiting is not None and solve_id == self.waiting.solve_id)
        return pending and 0 <= k <= ITERATION_WINDOW

    @guarded
    def on_trajectory(self, msg) -> None:
        """Trajectory(s, k) -> ``trajs[(s, k)] = (x, u, msg)`` (the planner and the dual need ``x, u``;
        the dual republishes the final ``msg`` as the solution)."""
        x, u, _ = parse_trajectory(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep("trajs", msg, (x, u, msg))

    def in_window(self, msg) -> bool:
        """:meth:`accepts` for a protocol message; a refused one is logged (rate limited)."""
        if self.accepts(int(msg.solve_id), int(msg.iteration)):
            return True
        sid, s = int(msg.solve_id), self.solve
        if s is not None and s.active and sid == s.solve_id:
            why = f"iteration outside the window of solve {sid} (at iteration {s.k})"
        elif sid in self.seen:
            why = "stale (that solve is over or was superseded)"
        else:
            why = f"iteration beyond {ITERATION_WINDOW} of a solve not requested"
        reject(self, msg, why)
        return False

    def keep(self, buffer: str, msg, value) -> None:
        """Buffer one message's arrays, then run whatever iterations are now complete."""
        import time

        s = self.solve
        key = (int(msg.solve_id), int(msg.iteration))
        if key in getattr(self, buffer):  # the first sample of an iteration wins
            reject(self, msg, "duplicate iteration")
            return
        waiting = None if self.waiting is None else int(self.waiting.solve_id)
        # entries of the solve under way and of the waiting request are kept; early messages of
        # solves not requested (bounded) go first
        buffer_put(getattr(self, buffer), key, value,
                   keep=lambda key: (s is not None and key[0] == s.solve_id) or key[0] == waiting)
        k = None if s is None else s.k
        self.advance()
        if s is not None and s.k != k:
            s.progress_at = time.monotonic()

    def advance(self) -> None:  # pragma: no cover - each node defines its layer's step
        raise NotImplementedError


# ---- process helpers ------------------------------------------------------------------------
class StopFlag:
    """Set by SIGTERM/SIGINT (or the launcher's disappearance); the spin loop checks it, so
    entities are never deleted in the middle of a callback."""

    def __init__(self) -> None:
        self.stop = False

    def set(self, *_) -> None:
        self.stop = True


def install_shutdown(node, watch_parent: bool = False) -> StopFlag:
    """SIGTERM/SIGINT end the spin loop cleanly; optionally also the launcher's disappearance."""
    flag = StopFlag()
    signal.signal(signal.SIGTERM, flag.set)
    signal.signal(signal.SIGINT, flag.set)
    if watch_parent:
        parent = os.getppid()

        def check():
            if os.getppid() != parent:
                node.get_logger().warn("launcher gone: shutting down")
                flag.set()

        node.create_timer(0.5, check)
    return flag


def spin_until(node, flag: StopFlag, period: float = 0.1) -> None:
    while not flag.stop and not node.is_shutdown:
        node.spin_once(period)


def start_heartbeat(node) -> None:
    """Publish the node's name every :data:`HEARTBEAT_PERIOD_S` from its own spin loop, so a node
    that is stopped or stuck in a callback falls silent and the launcher can name it."""
    pub = node.create_publisher(String, T_HEARTBEAT, QoSProfile(depth=1))
    node.create_timer(HEARTBEAT_PERIOD_S, lambda: pub.publish(pub.msg_type(data=node.full_name)))


def announce_ready(node, pub_ready, checks, period: float = 0.05, log: bool = True) -> None:
    """Once every ``check()`` holds, log and publish ``String(node name)`` on :data:`T_READY` (latched)."""
    timer = None

    def poll():
        if all(c() for c in checks):
            timer.cancel()
            pub_ready.publish(pub_ready.msg_type(data=node.full_name))
            if log:
                node.get_logger().info("ready")

    timer = node.create_timer(period, poll)


__all__ = [n for n in dir() if not n.startswith("_")]
