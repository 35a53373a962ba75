"""Launch the node graph (planner, tracker, dual, plant: one process each) and collect its answer.

:func:`launch` starts ``python -m lca_ros run NODE ...`` four times (each in its own process
group, logs in ``log_dir``), plus the launcher's own DDS node ``/lca/launcher``, which listens to
the requests, every ``Dual`` (for the residual history), the solutions (``/lca/solution/*``) and
the plant summary, but not the per-iteration References and Trajectories. It returns the
``lca-ros solve`` summary (:func:`lca_ros.api.summary`) computed from the graph's solution and
final ``Dual`` of the first solve, plus ``closed_loop`` (the plant's JSON) and ``graph``
(timings, per-solve statistics, log directory).

Failure handling: start-up may take ``startup_timeout`` s (JIT; the JAX persistent cache makes
repeats fast); afterwards a node that dies, or that does not answer within ``node_timeout`` s
(``--set node_timeout=...``, default 30), raises :class:`GraphError` naming it. Every process
group is stopped on success, failure, SIGTERM and Ctrl-C (``try/finally``), and each node also
exits if the launcher disappears.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..graph.msgs import TYPE_NAMES
from ..nodes import NODES, common as c
from .problems import resolve
from .solve import solve, summary
from .spec import InputError

DEFAULT_NODE_TIMEOUT = 30.0
DEFAULT_STARTUP_TIMEOUT = 180.0
RECORD_TOPICS = {topic: TYPE_NAMES[kind] for topic, kind in (
    (c.T_REQUEST, "SolveRequest"), (c.T_REFERENCE, "Reference"), (c.T_TRAJECTORY, "Trajectory"),
    (c.T_DUAL, "Dual"), (c.T_STATE, "PlantState"), (c.T_SUMMARY, "String"), (c.T_REF_PATH, "Path"),
    (c.T_EXEC_PATH, "Path"), (c.T_READY, "String"), (c.T_GOAL, "PoseStamped"),
    (c.T_SOLUTION_REFERENCE, "Reference"), (c.T_SOLUTION_TRAJECTORY, "Trajectory"),
    (c.T_CONSTRAINTS, "MarkerArray"))}
#: the recorded topics whose writers are transient local (read so by the recorder)
RECORD_LATCHED = (c.T_REQUEST, c.T_REFERENCE, c.T_TRAJECTORY, c.T_DUAL, c.T_SUMMARY, c.T_READY,
                  c.T_SOLUTION_REFERENCE, c.T_SOLUTION_TRAJECTORY, c.T_CONSTRAINTS)
# what the launcher waits to see a publisher of (with its recorder) before it says it is ready
_AWAITED_TOPICS = (c.T_REQUEST, c.T_REFERENCE, c.T_TRAJECTORY, c.T_DUAL, c.T_SUMMARY, c.T_STATE,
                   c.T_SOLUTION_REFERENCE, c.T_SOLUTION_TRAJECTORY, c.T_CONSTRAINTS)
#: what ``--foxglove`` serves (``--foxglove-all`` adds the per-iteration Reference, Trajectory and
#: the requests); the latched ones are read transient local and sent again to a new subscriber
FOXGLOVE_TOPICS = (c.T_SOLUTION_REFERENCE, c.T_SOLUTION_TRAJECTORY, c.T_REF_PATH, c.T_EXEC_PATH,
                   c.T_CONSTRAINTS, c.T_DUAL, c.T_STATE, c.T_SUMMARY)
FOXGLOVE_ALL_TOPICS = FOXGLOVE_TOPICS + (c.T_REFERENCE, c.T_TRAJECTORY, c.T_REQUEST)
FOXGLOVE_LATCHED = (c.T_SOLUTION_REFERENCE, c.T_SOLUTION_TRAJECTORY, c.T_CONSTRAINTS, c.T_SUMMARY)


def foxglove_bridge(port: int, everything: bool = False):
    """The (not yet started) :class:`~lca_ros.viz.foxglove.FoxgloveBridge` of the graph's topics."""
    from ..viz.foxglove import FoxgloveBridge

    topics = FOXGLOVE_ALL_TOPICS if everything else FOXGLOVE_TOPICS
    return FoxgloveBridge(port, {t: RECORD_TOPICS[t] for t in topics}, latched=FOXGLOVE_LATCHED)


class GraphError(RuntimeError):
    """The graph failed (a node died or stopped answering): exit code 1 (2 for bad input)."""

    def __init__(self, message: str, node: str | None = None, code: int = 1, fault: dict | None = None):
        super().__init__(message)
        self.node, self.code = node, code
        self.fault = fault or {}  # what the graph was doing (_Collector.activity)


def _set_args(overrides: dict) -> list[str]:
    out = []
    for k, v in overrides.items():
        out += ["--set", f"{k}={json.dumps(v.tolist() if isinstance(v, np.ndarray) else v)}"]
    return out


def node_command(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                 mpc: bool = False) -> list[str]:
    """The command line of node ``name`` (``python -m lca_ros run NAME TARGET ...``)."""
    cmd = [sys.executable, "-m", "lca_ros", "run", name, target, "--ic", str(ic), "--seed", str(seed)]
    cmd += _set_args(dict(overrides or {}))
    if name == "plant" and mpc:
        cmd.append("--mpc")
    return cmd


def check_nodes(nodes) -> tuple[str, ...]:
    """The nodes ``launch`` starts itself (``--nodes planner,dual``): a non-empty subset of
    :data:`~lca_ros.nodes.NODES` without repeats, in graph order; InputError otherwise."""
    names = [n.strip() for n in (nodes.split(",") if isinstance(nodes, str) else nodes)]
    unknown = [n for n in names if n not in NODES]
    if unknown or not names or len(set(names)) != len(names):
        raise InputError(f"--nodes takes a comma-separated subset of {','.join(NODES)} without repeats, "
                         f"got {','.join(names)!r}")
    return tuple(n for n in NODES if n in names)


def remote_commands(nodes, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                    mpc: bool = False) -> dict[str, str]:
    """``{node: "lca-ros run NODE ..."}`` for every node of the graph not in ``nodes``: what to start
    on another machine (the plant waits for this launcher there, as it does when started here)."""
    import shlex

    out = {}
    for name in NODES:
        if name not in nodes:
            extra = {"wait_launcher": True} if name == "plant" else {}
            cmd = node_command(name, target, ic, seed, {**dict(overrides or {}), **extra}, mpc)
            out[name] = shlex.join(["lca-ros", *cmd[3:]])
    return out


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


SILENT_AFTER_S = 8 * c.HEARTBEAT_PERIOD_S  # a node whose heartbeat is older is stopped or stuck


class _Collector:
    """The launcher's node: records what the graph says and when."""

    read_topics = {"Reference": c.T_SOLUTION_REFERENCE, "Trajectory": c.T_SOLUTION_TRAJECTORY, "Dual": c.T_DUAL}

    def __init__(self, node, verbose: bool = True, recorder=None, graph_id: int = 0) -> None:
        self.node = node
        self.graph_id = graph_id  # the launch's (0: every request is the graph's)
        self.t0 = time.monotonic()
        self.last = self.t0
        self.last_kind = None
        self.ready: set[str] = set()
        self.requests: dict[int, float] = {}
        self.refs, self.trajs = {}, {}
        self.duals: dict[int, list] = {}
        self.final: dict[int, tuple[int, float]] = {}
        self.oracle: dict[int, int] = {}
        self.summary = None
        self.steps = 0
        self.plan_solve = 0  # the solve whose plan the plant executes (its latest PlantState)
        self.iteration: dict[int, int] = {}  # the latest Dual iteration of each solve
        self.ready_at: dict[str, float] = {}
        node.create_subscription(c.String, c.T_READY, self.on_ready, c.QOS_READY)
        self.heartbeats: dict[str, float] = {}
        node.create_subscription(c.String, c.T_HEARTBEAT,
                                 lambda m: self.heartbeats.__setitem__(m.data, time.monotonic()))
        self.subs = [
            node.create_subscription(c.SolveRequest, c.T_REQUEST, self.on_request, c.QOS_PROTOCOL_READER),
            node.create_subscription(c.Reference, c.T_SOLUTION_REFERENCE, self.on_reference, c.QOS_LATCHED_READER),
            node.create_subscription(c.Trajectory, c.T_SOLUTION_TRAJECTORY, self.on_trajectory,
                                     c.QOS_LATCHED_READER),
            node.create_subscription(c.Dual, c.T_DUAL, self.on_dual, c.QOS_LATCHED_READER),
            node.create_subscription(c.String, c.T_SUMMARY, self.on_summary, c.QOS_LATCHED_READER),
            node.create_subscription(c.PlantState, c.T_STATE, self.on_state),
        ]
        self.pub_ready = node.create_publisher(c.String, c.T_READY, c.QOS_READY)
        checks = [lambda: all(s.get_publisher_count() >= 1 for s in self.subs)]
        if recorder is not None:  # the plant starts only once the bag too hears every publisher
            checks.append(lambda: all(recorder.matched(t) >= 1 for t in _AWAITED_TOPICS))
        c.announce_ready(node, self.pub_ready, checks, log=verbose)

    def on_ready(self, m) -> None:
        self.ready.add(m.data)
        self.ready_at.setdefault(m.data, time.monotonic())

    def _progress(self, kind: str) -> None:
        self.last, self.last_kind = time.monotonic(), kind

    def on_request(self, m) -> None:
        """The graph's own requests (its plant's: ``graph_id``); a foreign one is no progress of the graph."""
        if self.graph_id and int(m.graph_id) != self.graph_id:
            return
        self.requests.setdefault(int(m.solve_id), time.monotonic())
        self._progress("request")

    def on_reference(self, m) -> None:  # a solution's
        if m.solve_id == 1 and self.parses(c.parse_reference, m):
            self.refs.setdefault(int(m.iteration), m)

    def on_trajectory(self, m) -> None:  # a solution's
        if m.solve_id == 1 and self.parses(c.parse_trajectory, m):
            self.trajs.setdefault(int(m.iteration), m)

    def parses(self, parse, m) -> bool:
        """Whether ``parse(m, problem)`` takes ``m`` (a sample the answer is built from); else logged, rate limited."""
        try:
            parse(m, self.problem)
            return True
        except Exception as e:  # noqa: BLE001  (a foreign sample must not end the launcher)
            c.reject(self, m, str(e))
            return False

    def plants_solve(self, solve_id: int) -> bool:
        """Whether ``solve_id`` can be one of the graph's plant's solves: its ids count from 1, and
        a Dual may come before the launcher has taken its request (the next id); foreign ones are not."""
        return 1 <= solve_id <= max(self.requests, default=0) + 1

    def on_dual(self, m) -> None:
        if not self.parses(c.parse_dual, m):
            return
        self.duals.setdefault(int(m.solve_id), []).append(m)
        self.iteration[int(m.solve_id)] = max(self.iteration.get(int(m.solve_id), 0), int(m.iteration))
        self.oracle[int(m.solve_id)] = int(m.oracle_calls)
        if not self.plants_solve(int(m.solve_id)):
            return  # no progress of the graph
        if m.converged or m.finished:
            self.final.setdefault(int(m.solve_id), (int(m.iteration), time.monotonic()))
            self._progress("final")
            self.take_summary()
        else:
            self._progress("dual")

    def on_state(self, m) -> None:
        self.steps, self.plan_solve = int(m.step), int(m.solve_id)
        self._progress("state")

    def on_summary(self, m) -> None:
        """The plant's JSON summary, once it is one (:func:`checked_summary`) and solve 1 has ended;
        anything else on the topic is logged (rate limited) and ignored."""
        from ..nodes.summary import checked_summary

        try:
            s = checked_summary(m.data)
        except ValueError as e:
            from ..graph.ratelog import RateLimitedLog

            self.bad_summaries = getattr(self, "bad_summaries", None) or RateLimitedLog(self.node.get_logger())
            self.bad_summaries.warn(c.T_SUMMARY, str(e))
            return
        self.early_summary = s
        self.take_summary()

    def take_summary(self) -> None:
        """Accept the summary that came once the first solve's final Dual is here (it cannot be
        earlier: the plant runs the solution first)."""
        if getattr(self, "early_summary", None) is not None and 1 in self.final:
            self.summary, self.early_summary = self.early_summary, None
            self._progress("summary")

    def activity(self, node: str, mpc: bool) -> dict:
        """What the graph was doing when ``node`` failed: the solve under way (its id, latest ADMM
        iteration, whether it is an MPC re-solve) or none, and the plant's step and the solve whose
        plan it executes (with ``mpc``, the plant keeps executing that plan when a layer node fails)."""
        # a solve is under way from its request or, if the request was not taken yet, its first Dual
        under_way = {**self.requests, **dict.fromkeys(s for s in self.iteration if self.plants_solve(s))}
        waiting = [s for s in under_way if s not in self.final]
        out = {"node": node, "plant_step": self.steps, "plant_executing_solve": self.plan_solve}
        if waiting:
            s = max(waiting, key=lambda s: self.requests.get(s, float("inf")))
            out.update(solve=s, iteration=self.iteration.get(s, 0), mpc_resolve=bool(mpc and s > 1))
        text = (f"during solve {out['solve']}{' (an MPC re-solve)' if out['mpc_resolve'] else ''} at ADMM "
                f"iteration {out['iteration']}" if waiting else "with no solve under way")
        if node == "/lca/plant":
            text += f", the plant at step {self.steps}"
        elif mpc and self.plan_solve > 0:
            text += (f"; the plant kept executing the last plan (solve {self.plan_solve}), at step "
                     f"{self.steps} when the graph was stopped")
        out["text"] = text
        return out

    def outstanding(self) -> bool:
        """A solve (or MPC re-solve) is under way: a request seen without its final Dual."""
        return any(s not in self.final for s in self.requests)

    def frozen(self, timeout: float, since: float) -> str | None:
        """The layer node (planner, tracker, dual) whose last heartbeat (or readiness, or ``since``
        for one never heard from) is older than ``timeout``: stopped (SIGSTOP) or stuck. Its
        heartbeats decide, not the plant's states, which keep coming while the solvers are frozen."""
        now = time.monotonic()
        last = {n: max(self.heartbeats.get(n, since), self.ready_at.get(n, since), since)
                for n in (c.NODE_NAMES[k] for k in ("planner", "tracker", "dual"))}
        old = [n for n, t in last.items() if now - t > timeout]
        return min(old, key=last.get) if old else None

    def awaited(self) -> str:
        """The node whose answer the graph is waiting for: one whose heartbeat stopped, else the
        next in the protocol after the last message seen."""
        now = time.monotonic()
        # last sign of life: the latest heartbeat, or readiness for a node none has arrived from
        seen = {n: self.heartbeats.get(n, self.ready_at.get(n)) for n in c.NODE_NAMES.values()}
        silent = [n for n, t in seen.items() if t is not None and now - t > SILENT_AFTER_S]
        if silent:
            return min(silent, key=seen.get)
        return {"request": "/lca/dual", "dual": "/lca/planner", "reference": "/lca/tracker",
                "trajectory": "/lca/dual", "final": "/lca/plant", "state": "/lca/plant",
                None: "/lca/plant"}.get(self.last_kind, "/lca/plant")


def _stop(procs: dict, grace: float = 5.0) -> None:
    """SIGTERM every process group, then SIGKILL what is left; reap them all."""
    for proc in procs.values():
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                os.killpg(proc.pid, signal.SIGCONT)  # a stopped (frozen) node handles its SIGTERM too
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace
    for proc in procs.values():
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for proc in procs.values():
        try:  # the group too: anything a node spawned
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()


def _result(spec, col: _Collector, closed_loop: dict | None):
    """The :class:`~lca_ros.core.admm.SolveResult` of solve 1 as the graph computed it."""
    from ..core.admm import SolveResult

    p = spec.problem
    K, t_end = col.final[1]
    ref, traj = col.refs[K], col.trajs[K]
    first = {}  # solve 1's Dual of each iteration 0..K, the first one received
    for m in col.duals[1]:
        if 0 <= m.iteration <= K:
            first.setdefault(int(m.iteration), m)
    duals = [first[k] for k in sorted(first)]
    d = duals[-1]
    x, u, gains = c.parse_trajectory(traj, p)
    r, a, _ = c.parse_reference(ref, p)
    v, w = c.parse_dual(d, p)
    hist = {"primal_residual": [m.primal_residual for m in duals[1:]],
            "dual_residual": [m.dual_residual for m in duals[1:]],
            "rho": [m.rho for m in duals[:-1]],
            "tracker_iterations": [int(m.tracker_iterations) for m in duals[1:]],
            "stop_reason": "converged" if d.converged else
            ("max_iters" if K >= int(spec.options.max_iters) else "stalled")}
    return SolveResult(method="admm", x=x, u=u, r=r, a=a, v=v, w=w, converged=bool(d.converged), iterations=K,
                       oracle_calls=col.oracle.get(1, 0), primal_residual=d.primal_residual,
                       dual_residual=d.dual_residual, rho=d.rho, gains=gains,
                       wall_time_s=t_end - col.requests.get(1, t_end), history=hist)


def check_node_timeout(value) -> float:
    """``--set node_timeout=...`` (seconds): a finite number > 0; InputError otherwise."""

    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value) and value > 0
    if not ok:
        shown = f"{value:g}" if isinstance(value, float) else repr(value) if not isinstance(value, int) else str(value)
        raise InputError(f"node_timeout must be a finite number > 0 (seconds), got {shown}")
    return float(value)


def launch(target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None, mpc: bool = False,
           record: str | os.PathLike | None = None, timeout: float | None = None,
           startup_timeout: float = DEFAULT_STARTUP_TIMEOUT, log_dir: str | os.PathLike | None = None,
           verbose: bool = True, on_started=None, foxglove_port: int | None = None,
           foxglove_all: bool = False, nodes=NODES) -> dict:
    """Run the graph on ``target`` (as ``lca-ros solve``: ``ic``, ``seed``, ``overrides``) and return
    ``api.summary`` of its answer plus ``closed_loop`` and ``graph``.

    Parameters
    ----------
    overrides : the ``--set`` pairs; node parameters (:data:`lca_ros.nodes.common.GRAPH_KEYS`,
        e.g. ``node_timeout``, ``mpc_every``, ``noise_std``) go to the nodes, the rest to ``api.resolve``.
    mpc : model predictive control in the plant (``mpc_mode``: shrinking, the default, or receding).
    record : rosbag2 MCAP directory recording every ``/lca`` topic.
    timeout : overall limit in seconds after start-up (None: none).
    startup_timeout : seconds for the nodes to start (JIT compile) and announce readiness.
    log_dir : where each node's log goes (default: a new temporary directory).
    on_started : ``callback({name: pid})`` once the processes run (tests use it).
    foxglove_port : serve the graph's topics to Foxglove on ``ws://127.0.0.1:PORT`` (None: no bridge);
        ``foxglove_all`` adds the per-iteration topics. A port out of range or in use is an InputError.
    nodes : the nodes started here (default all four); the others are awaited from elsewhere, e.g.
        another machine (:func:`remote_commands`), within ``startup_timeout``.

    Raises
    ------
    lca_ros.api.InputError : bad scenario/overrides (before anything starts).
    GraphError : a node died or never answered (names it); the others are stopped.
    """

    t_enter = time.monotonic()
    # a graph id of this launch for every node it starts (and, in the commands it logs, for those
    # started elsewhere): the plant's requests carry it, and the solver nodes serve them first
    overrides = {"graph_id": c.new_graph_id(), **dict(overrides or {})}
    problem_overrides, graph_params = c.split_overrides(overrides)
    spec = resolve(target, ic=ic, seed=seed, overrides=problem_overrides)
    node_timeout = check_node_timeout(graph_params.get("node_timeout", DEFAULT_NODE_TIMEOUT))
    nodes = check_nodes(nodes)
    try:  # the plant's parameters, checked before anything starts
        from ..nodes.plant import DEFAULTS, check_mpc, hold_steps, make_step

        prm = c.check_params({**DEFAULTS, **graph_params})
        make_step(spec.problem, prm["plant_integrator"], prm["plant_substeps"], prm["mismatch"])
        hold_steps(prm["mpc_hold"], spec.problem.dt)
    except (ValueError, TypeError, AttributeError) as e:
        raise InputError(f"bad node parameter: {e}") from None
    if mpc and prm["mpc_mode"] == "receding":  # a shrinking horizon keeps every step's time index
        try:
            check_mpc(spec.problem)
        except ValueError as e:
            raise InputError(str(e)) from None
    if foxglove_port is not None:
        from ..viz.foxglove import check_port

        try:
            check_port(foxglove_port)
        except ValueError as e:
            raise InputError(str(e)) from None
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lca_ros_launch_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    from ..graph.env import ros_environment

    try:  # every node starts on loopback unless the user widened discovery (lca_ros.graph.env)
        env = dict(ros_environment(), PYTHONUNBUFFERED="1", LCA_ROS_WATCH_PARENT="1")
    except ValueError as e:
        raise InputError(str(e)) from None

    procs: dict[str, subprocess.Popen] = {}
    node = recorder = bridge = None
    old_term = old_int = None
    if threading.current_thread() is threading.main_thread():
        def _on_term(*_):
            raise KeyboardInterrupt("SIGTERM")
        old_term = signal.signal(signal.SIGTERM, _on_term)
        # SIGINT stops the graph even where it was inherited ignored (a job a script started in the
        # background): Python then installs no KeyboardInterrupt handler of its own
        old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if foxglove_port is not None:  # before any node: a port taken since the check is bad input too
            try:
                bridge = foxglove_bridge(foxglove_port, foxglove_all).start()
            except RuntimeError as e:
                raise InputError(f"--foxglove-port {foxglove_port}: {str(e).splitlines()[0]}") from None
        from ..graph.node import RosNode

        node = RosNode(c.LAUNCHER_NAME)
        log = node.get_logger()
        if record is not None:
            from ..graph.bag import BagRecorder

            recorder = BagRecorder(record, topics=RECORD_TOPICS, transient_local=RECORD_LATCHED).start()
        col = _Collector(node, verbose, recorder, graph_id=int(prm["graph_id"]))
        col.problem = spec.problem
        for name, command in remote_commands(nodes, target, ic, seed, overrides, mpc).items():
            if verbose:
                log.info(f"awaiting {c.NODE_NAMES[name]} from elsewhere: {command}")
        for name in nodes:
            extra = {"wait_launcher": True} if name == "plant" else {}
            cmd = node_command(name, target, ic, seed, {**overrides, **extra}, mpc)
            with open(log_dir / f"{name}.log", "wb") as fh:
                procs[name] = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT,
                                               env=env, start_new_session=True)
            if verbose:
                log.info(f"started {c.NODE_NAMES[name]} (pid {procs[name].pid}), log {log_dir / (name + '.log')}")
        if on_started is not None:
            on_started({c.NODE_NAMES[k]: p.pid for k, p in procs.items()})

        t_start = time.monotonic()
        started_at = None
        while col.summary is None:
            node.spin_once(0.05)
            for name, proc in procs.items():
                rc = proc.poll()
                if rc is not None:
                    full = c.NODE_NAMES[name]
                    fault = col.activity(full, mpc)
                    raise GraphError(f"node {full} died (exit code {rc}) {fault['text']}; last lines of its log:\n"
                                     f"{_tail(log_dir / (name + '.log'))}", node=full, code=2 if rc == 2 else 1,
                                     fault=fault)
            now = time.monotonic()
            if started_at is None:
                if col.requests:
                    started_at = now
                    col.last = now
                    if verbose:
                        log.info(f"graph ready after {now - t_enter:.1f} s; solving")
                elif now - t_start > startup_timeout:
                    missing = sorted(set(c.NODE_NAMES.values()) - col.ready - {"/lca/plant"})
                    raise GraphError(f"start-up timed out after {startup_timeout:g} s; not ready: "
                                     f"{', '.join(missing) or '/lca/plant'}", node=(missing or ['/lca/plant'])[0])
                continue
            if col.outstanding():  # a frozen layer node, even while the plant keeps stepping
                who = col.frozen(node_timeout, started_at)
                if who is not None:
                    fault = col.activity(who, mpc)
                    raise GraphError(f"node {who} did not answer within {node_timeout:g} s (no heartbeat) "
                                     f"{fault['text']}", node=who, fault=fault)
            if now - col.last > node_timeout:
                who = col.awaited()
                fault = col.activity(who, mpc)
                raise GraphError(f"node {who} did not answer within {node_timeout:g} s "
                                 f"(last message: {col.last_kind}) {fault['text']}", node=who, fault=fault)
            if timeout is not None and now - started_at > timeout:
                raise GraphError(f"graph did not finish within {timeout:g} s", node=col.awaited())
        pending = col.summary.get("outstanding_solve")  # a re-solve the plant still waited for
        deadline = time.monotonic() + node_timeout + 1.0
        while isinstance(pending, int) and pending not in col.final and time.monotonic() < deadline:
            node.spin_once(0.05)
            who = col.frozen(node_timeout, started_at)
            if who is not None:
                fault = col.activity(who, mpc)
                raise GraphError(f"node {who} did not answer within {node_timeout:g} s (no heartbeat) "
                                 f"{fault['text']}", node=who, fault=fault)
        t_done = time.monotonic()

        def have_solution() -> bool:
            return 1 in col.final and col.final[1][0] in col.refs and col.final[1][0] in col.trajs

        # the plant ran the solution, so its final Dual and solution messages are on their way (other
        # writers, no ordering; a reliable writer's repair of a lost sample can take its heartbeat period)
        deadline = t_done + min(node_timeout, 10.0)
        while not have_solution() and time.monotonic() < deadline:
            node.spin_once(0.05)
        if 1 not in col.final:
            raise GraphError("the plant finished but the first solve's final Dual was not received", node="/lca/dual")
        if not have_solution():
            raise GraphError("the plant finished but the first solve's solution was not received", node="/lca/dual")
        res = _result(spec, col, col.summary)
        out = summary(spec, res)
        out["closed_loop"] = {k: v for k, v in col.summary.items() if k != "x_final"}
        solves = {s: {"iterations": col.final[s][0], "solve_time_s": col.final[s][1] - col.requests[s]}
                  for s in sorted(col.final) if s in col.requests}
        out["graph"] = {
            "solve_time_s": res.wall_time_s,
            "per_iteration_s": res.wall_time_s / max(1, res.iterations),
            "closed_loop_time_s": t_done - col.final[1][1],
            "solves": solves,
            "log_dir": str(log_dir),
            # where the command's time goes, in s from the call (each node's readiness: JIT compile or
            # cache load, layer warm-up, discovery)
            "timings": {
                "processes_started_s": t_start - t_enter,
                "nodes_ready_s": {n: t - t_enter for n, t in sorted(col.ready_at.items())},
                "graph_ready_s": started_at - t_enter,
                "first_solve_s": res.wall_time_s,
                "closed_loop_s": t_done - col.final[1][1],
                "total_s": time.monotonic() - t_enter,
            },
        }
        if bridge is not None:
            out["graph"]["foxglove"] = {"url": f"ws://127.0.0.1:{foxglove_port}", "sent": dict(bridge.counts)}
        return out
    finally:
        _stop(procs)
        if node is not None:
            node.shutdown()
        if recorder is not None:
            recorder.stop()
        if bridge is not None:
            bridge.stop()
        for sig, old in ((signal.SIGTERM, old_term), (signal.SIGINT, old_int)):
            if old is not None:  # None: not set from Python, nothing to restore
                signal.signal(sig, old)


def bench_graph(scenario: str, ic: int = 0, seed: int = 0, overrides: dict | None = None, mpc: bool = False,
                repeats: int = 1, **launch_kwargs) -> dict:
    """Per-ADMM-iteration wall time of the graph vs the in-process :func:`solve_admm`.

    In-process figures are the best of ``repeats`` solves after a warm-up solve (no JIT in the
    timing), for the layered loop (``fused=False``: the arithmetic the graph reproduces, so
    ``graph - inprocess`` is the graph's overhead) and for the default (fused where eligible).
    The graph figure is solve 1 of :func:`launch` (SolveRequest to the final Dual as the launcher
    sees them), best of ``repeats`` launches. With ``mpc`` also the re-solve rate: solves after
    the first per second of closed loop, and their mean latency.
    """

    problem_overrides, _ = c.split_overrides(overrides)

    def best_inprocess(extra):
        spec = resolve(scenario, ic=ic, seed=seed, overrides={**problem_overrides, **extra})
        solve(spec)
        return min((solve(spec) for _ in range(max(1, repeats))), key=lambda r: r.wall_time_s)

    layered, default = best_inprocess({"fused": False}), best_inprocess({})
    runs = [launch(scenario, ic, seed, overrides, mpc=mpc, verbose=False, **launch_kwargs)
            for _ in range(max(1, repeats))]
    g = min(runs, key=lambda r: r["graph"]["per_iteration_s"])
    per = lambda r: r.wall_time_s / max(1, r.iterations)  # noqa: E731
    out = {
        "scenario": scenario,
        "admm_iterations": g["admm_iterations"],
        "inprocess_iterations": int(layered.iterations),
        "graph_solve_s": g["graph"]["solve_time_s"],
        "graph_ms_per_iter": 1e3 * g["graph"]["per_iteration_s"],
        "inprocess_solve_s": layered.wall_time_s,
        "inprocess_ms_per_iter": 1e3 * per(layered),
        "inprocess_default_iterations": int(default.iterations),
        "inprocess_default_ms_per_iter": 1e3 * per(default),
    }
    out["graph_over_inprocess"] = out["graph_ms_per_iter"] / max(out["inprocess_ms_per_iter"], 1e-12)
    if mpc:
        solves = g["graph"]["solves"]
        later = {s: v for s, v in solves.items() if s > 1}
        out.update({
            "mpc_solves": g["closed_loop"]["mpc_solves"],
            "mpc_overruns": g["closed_loop"]["mpc_overruns"],
            "mpc_success": bool(g["closed_loop"]["success"]),
            "mpc_steps": g["closed_loop"]["steps"],
            "mpc_rate_hz": len(later) / max(g["graph"]["closed_loop_time_s"], 1e-9),
            "mpc_mean_resolve_s": float(np.mean([v["solve_time_s"] for v in later.values()])) if later else None,
            "mpc_mean_resolve_iterations": float(np.mean([v["iterations"] for v in later.values()]))
            if later else None,
        })
    return out
