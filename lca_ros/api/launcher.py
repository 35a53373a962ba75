"""Launch the node graph (planner, tracker, dual, plant: one process each) and collect its answer.

:func:`launch` starts ``python -m lca_ros run NODE ...`` four times (:class:`.processes.NodeProcesses`:
each in its own process group, logs in ``log_dir``), plus the launcher's own DDS node
``/lca/launcher`` (:class:`.collector.Collector`), which listens to the requests, every ``Dual``
(for the residual history), the solutions (``solution/*``) and the plant summary, but not the
per-iteration References and Trajectories. It returns the ``lca-ros solve`` summary
(:func:`lca_ros.api.summary`) computed from the graph's solution and final ``Dual`` of the first
solve, plus ``closed_loop`` (the plant's JSON) and ``graph`` (timings, per-solve statistics, log
directory).

In steps: :func:`preflight` (every check of the input, before anything starts), the processes and
the launcher's node, :func:`_supervise` (start-up, then the fault checks until the plant's summary),
:func:`_finish` (the re-solve still outstanding and the solution messages), :func:`_answer`.

Failure handling: start-up may take ``startup_timeout`` s (JIT; the JAX persistent cache makes
repeats fast); a node that dies, whose DDS liveliness is lost (stopped or stuck for
``node_timeout`` s, ``--set node_timeout=...``, default 30: :mod:`lca_ros.graph.liveliness`), or,
after start-up, a graph that makes no progress for ``node_timeout`` s raises :class:`GraphError`
naming the node; so does a run whose plant finished with a solve outstanding that never ends, and
one still running at its wall-clock limit (``timeout``; by default :func:`time_limit`, derived
from its problem).
Every process group is stopped on success, failure, SIGTERM and Ctrl-C, and each node also exits
if the launcher disappears.

Trust: with ``authenticate`` (the default) the launch has a message key of its own (a new one, or
the file's ``LCA_ROS_KEY_FILE`` names, for nodes started elsewhere), handed to its nodes as that
variable naming a 0600 file (:mod:`lca_ros.graph.auth`); the launcher's node and theirs take only
authentic samples on the graph's internal topics, so its answer is the graph's own.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import os
import shutil
import signal
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..core.mpc import MPCSchedule
from ..core.plant import PlantSettings, check_mpc, check_plant
from ..core.robot import check_robot_problem
from ..graph.auth import KEY_ENV, key_from_env, new_key, write_key
from ..graph.env import ros_environment
from ..graph.node import RosNode, check_namespace
from ..graph.params import read_params_file
from ..graph.topics import LAUNCHER, NAMESPACE, NODES, bridged, node_name, recorded
from ..nodes.params import node_settings
from .collector import Collector, first_solve
from .problems import resolve
from .processes import NodeProcesses, check_nodes, graph_command, remote_commands
from .spec import GraphSettings, InputError, Spec, new_graph_id, split_overrides

__all__ = ["DEFAULT_STARTUP_TIMEOUT", "GraphError", "Launch", "foxglove_bridge", "launch", "preflight", "time_limit"]

DEFAULT_STARTUP_TIMEOUT = 180.0


class GraphError(RuntimeError):
    """The graph failed (a node died or stopped answering): exit code 1 (2 for bad input)."""

    def __init__(self, message: str, node: str | None = None, code: int = 1, fault: dict | None = None):
        super().__init__(message)
        self.node, self.code = node, code
        self.fault = fault or {}  # what the graph was doing (Collector.activity)
        self.at = time.monotonic()  # when the fault was named


def foxglove_bridge(port: int, everything: bool = False, namespace: str = NAMESPACE):
    """The (not yet started) :class:`~lca_ros.viz.foxglove.FoxgloveBridge` of the graph's topics."""
    from ..viz.foxglove import FoxgloveBridge  # noqa: PLC0415  (foxglove-sdk only with --foxglove)

    topics = bridged(everything, namespace)
    return FoxgloveBridge(port, {name: t.type for name, t in topics.items()},
                          latched=[name for name, t in topics.items() if t.latched])


@dataclass
class Launch:
    """What :func:`preflight` resolved: the problem, the ``--set`` pairs every node gets (with the
    graph id), the plant's and the graph's settings, the nodes started here, where the logs go,
    their environment, and the graph's namespace, params file and ROS arguments."""

    spec: Spec
    target: str
    ic: int
    seed: int
    overrides: dict
    plant: PlantSettings
    graph: GraphSettings
    nodes: tuple
    mpc: bool
    log_dir: Path
    env: dict = field(repr=False)
    namespace: str = NAMESPACE
    params_file: Path | None = None
    ros_args: tuple = ()
    serve: bool = False
    time_limit: tuple = (float("inf"), "none")  # the default wall-clock limit after start-up, and its derivation

    def command(self, name: str) -> list[str]:
        """Node ``name``'s command line (:func:`~.processes.graph_command`)."""
        return graph_command(name, self.target, self.ic, self.seed, self.overrides, self.mpc, self.namespace,
                             self.params_file, self.ros_args, self.serve)


def preflight(target: str, ic: int, seed: int, overrides: dict | None, mpc: bool, nodes, log_dir,
              foxglove_port: int | None, namespace: str = NAMESPACE, params_file=None, ros_args=()) -> Launch:
    """Every check of a launch's input, before anything starts (InputError naming what is wrong)."""
    try:
        namespace = check_namespace(namespace)
        params_file = None if params_file is None else read_params_file(params_file)
        ros_args = _check_ros_args(ros_args)
    except ValueError as e:
        raise InputError(str(e)) from None
    # a graph id of this launch for every node it starts (and, in the commands it logs, for those
    # started elsewhere): the plant's requests carry it, and the solver nodes serve them first
    overrides = {"graph_id": new_graph_id(), **dict(overrides or {})}
    ov = split_overrides(overrides)
    spec = resolve(target, ic=ic, seed=seed, overrides=ov.problem)
    try:  # the plant's and the graph's settings, checked before anything starts
        plant, graph = node_settings(ov.node)
        if plant.plant_integrator == "mujoco":  # the model file read and matched to the problem
            from ..nodes.plant import plant_stepper  # noqa: PLC0415  (mujoco only where the plant runs it)

            plant_stepper(spec.problem, plant)
        else:
            check_plant(spec.problem, plant.plant_integrator, plant.mismatch)
        if plant.plant_interface == "robot":  # a robot it does not simulate: a diff-drive base (core/robot.py)
            check_robot_problem(spec.problem)
    except (ValueError, TypeError, AttributeError) as e:
        raise InputError(f"bad node parameter: {e}") from None
    if mpc and plant.mpc_mode == "receding":  # a shrinking horizon keeps every step's time index
        try:
            check_mpc(spec.problem)
        except ValueError as e:
            raise InputError(str(e)) from None
    if foxglove_port is not None:
        from ..viz.foxglove import check_port  # noqa: PLC0415  (foxglove-sdk only with --foxglove)

        try:
            check_port(foxglove_port)
        except ValueError as e:
            raise InputError(str(e)) from None
    try:  # every node starts on loopback unless the user widened discovery (lca_ros.graph.env)
        env = dict(ros_environment(), PYTHONUNBUFFERED="1", LCA_ROS_WATCH_PARENT="1")
    except ValueError as e:
        raise InputError(str(e)) from None
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lca_ros_launch_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    return Launch(spec, target, ic, seed, overrides, plant, graph, check_nodes(nodes), mpc, log_dir, env, namespace,
                  params_file, ros_args, time_limit=time_limit(spec.problem, plant, mpc, graph.node_timeout))


def _check_ros_args(ros_args) -> tuple:
    """The ROS arguments every node gets; ValueError for a global ``__ns`` / ``__node`` remap (the
    namespace is ``--namespace``; one node name for four nodes would not be a graph)."""
    args = tuple(ros_args or ())
    for a in args:
        if a.startswith(("__ns:=", "__node:=", "__name:=")):
            raise ValueError(f"--ros-args -r {a}: give the graph's namespace with --namespace; a node's name is "
                             f"its role")
    return args


class _Stop:
    """Set by SIGTERM or SIGINT (also where SIGINT was inherited ignored: a job a script started in
    the background); the launcher's loops raise KeyboardInterrupt at their next check, never from
    inside one of the launcher node's callbacks (where the executor would carry it)."""

    def __init__(self) -> None:
        self.signal = None

    def set(self, sig, _frame) -> None:
        self.signal = sig

    def check(self) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt(signal.Signals(self.signal).name)


@contextlib.contextmanager
def _signals():
    """The launch's :class:`_Stop`, its handlers installed for the ``with`` block (main thread only)."""
    stop = _Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {sig: signal.signal(sig, stop.set) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, handler in old.items():
            if handler is not None:  # None: not set from Python, nothing to restore
                signal.signal(sig, handler)


@contextlib.contextmanager
def _message_key(plan: Launch):
    """The launch's message key (None without ``authenticate``), named to its nodes in
    ``plan.env[LCA_ROS_KEY_FILE]``: the file the caller's environment names, else a new key in a
    0600 file of a new 0700 directory, removed on the way out. InputError: an unusable key file."""
    if not plan.graph.authenticate:
        plan.env.pop(KEY_ENV, None)
        yield None
        return
    try:
        key = key_from_env(plan.env)
    except ValueError as e:
        raise InputError(str(e)) from None
    if key is not None:
        yield key
        return
    folder = tempfile.mkdtemp(prefix="lca_ros_key_")
    try:
        key = new_key()
        plan.env[KEY_ENV] = str(write_key(os.path.join(folder, "graph.key"), key))
        yield key
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def _listeners(plan: Launch, record, foxglove_port, foxglove_all: bool, verbose: bool, key: bytes | None = None):
    """The launcher's node (its :class:`Collector`), a bag recorder and a Foxglove bridge, closed
    on the way out (a bag stays readable up to a fault)."""
    bridge = recorder = node = None
    try:
        if foxglove_port is not None:  # before any node: a port taken since the check is bad input too
            try:
                bridge = foxglove_bridge(foxglove_port, foxglove_all, plan.namespace).start()
            except RuntimeError as e:
                raise InputError(f"--foxglove-port {foxglove_port}: {str(e).splitlines()[0]}") from None
        node = RosNode(node_name(LAUNCHER, plan.namespace), key=key)
        if record is not None:
            from ..graph.bag import BagRecorder  # noqa: PLC0415  (rosbags only with --record)

            topics = recorded(plan.namespace)
            recorder = BagRecorder(record, topics={k: t.type for k, t in topics.items()},
                                   transient_local=[k for k, t in topics.items() if t.durable]).start()
        col = Collector(node, plan.spec.problem, verbose, recorder, graph_id=plan.graph.graph_id,
                        node_timeout=plan.graph.node_timeout)
        yield node, col, bridge
    finally:
        if node is not None:
            node.shutdown()
        if recorder is not None:
            recorder.stop()
        if bridge is not None:
            bridge.stop()


def _start_nodes(plan: Launch, procs: NodeProcesses, log, verbose: bool) -> None:
    for name, command in remote_commands(plan.nodes, plan.target, plan.ic, plan.seed, plan.overrides, plan.mpc,
                                         plan.namespace, plan.params_file, plan.ros_args, plan.serve).items():
        if verbose:
            key = f"{KEY_ENV}={plan.env[KEY_ENV]} (a copy of that file) " if KEY_ENV in plan.env else ""
            log.info(f"awaiting {node_name(name, plan.namespace)} from elsewhere: {key}{command}")
    for name in plan.nodes:
        pid = procs.start(name, plan.command(name))
        if verbose:
            log.info(f"started {node_name(name, plan.namespace)} (pid {pid}), log {procs.log(name)}")


def _fault(col: Collector, who: str, why: str, mpc: bool) -> GraphError:
    """``why`` node ``who`` failed, with what the graph was doing then (:meth:`Collector.activity`)."""
    fault = col.activity(who, mpc)
    return GraphError(f"{why} {fault['text']}", node=who, fault=fault)


#: How much longer than ``node_timeout`` a silent graph waits before its awaited node is named: a
#: stopped node's lease runs out about ``node_timeout`` after its last assertion, which can be up to
#: one assertion period before the graph's last message, and the event reaches the launcher's spin
#: loop after that; without the grace the progress check could name the wait's victim (the node
#: waiting on the stopped one) instead of the stopped node.
LIVELINESS_GRACE_S = 1.5


def _check(col: Collector, procs: NodeProcesses, plan: Launch, started_at: float | None) -> None:
    """Raise :class:`GraphError` for a node that died or whose liveliness was lost, or (after
    start-up) a graph silent for ``node_timeout`` (+ :data:`LIVELINESS_GRACE_S`) with every node alive."""
    died = procs.died()
    if died is not None:
        name, rc = died
        who = col.names[name]
        fault = col.activity(who, plan.mpc)
        raise GraphError(f"node {who} died (its process exited, exit code {rc}) {fault['text']}; last lines of its "
                         f"log:\n{procs.tail(name)}", node=who, code=2 if rc == 2 else 1, fault=fault)
    timeout = plan.graph.node_timeout
    who = col.lost()  # whatever the plant does and whatever a foreign participant publishes
    if who is not None:
        raise _fault(col, who, _lost_text(col, who), plan.mpc)
    if started_at is not None and time.monotonic() - col.last > timeout + LIVELINESS_GRACE_S:
        who = col.awaited()
        level, seen = col.watch.status(who)
        raise _fault(col, who, f"node {who} did not answer within {timeout:g} s: the graph made no progress (last "
                     f"message: {col.last_kind}; its liveness: {level}, {seen})", plan.mpc)


def _lost_text(col: Collector, who: str) -> str:
    """What happened to lost node ``who``, as its watch saw it."""
    return f"node {who} lost ({col.watch.why[who]})"


def _supervise(col: Collector, node, procs: NodeProcesses, plan: Launch, t_enter: float, startup_timeout: float,
               timeout: float | None, verbose: bool, stop: _Stop) -> float:
    """Spin until the plant's summary: start-up (until the first request), then the fault checks;
    returns when the graph was ready."""
    t_start, started_at = time.monotonic(), None
    while col.summary is None:
        node.spin_once(0.05)
        stop.check()
        _check(col, procs, plan, started_at)
        now = time.monotonic()
        if started_at is None:
            if col.requests:
                started_at = col.last = now
                if verbose:
                    node.get_logger().info(f"graph ready after {now - t_enter:.1f} s; solving")
            elif now - t_start > startup_timeout:
                missing = sorted(set(col.names.values()) - col.ready - {col.names["plant"]})
                missing = missing or [col.names["plant"]]
                raise GraphError(f"start-up timed out after {startup_timeout:g} s; not ready: {', '.join(missing)}",
                                 node=missing[0])
        elif timeout is not None and now - started_at > timeout:
            limit, how = (timeout, "given") if timeout != plan.time_limit[0] else plan.time_limit
            raise GraphError(f"the graph did not finish within its time limit of {limit:g} s after start-up ({how}); "
                             f"still awaited: node {col.awaited()}", node=col.awaited())
    return started_at


def time_limit(problem, plant: PlantSettings, mpc: bool, node_timeout: float) -> tuple[float, str]:
    """A launch's default wall-clock limit after start-up and how it was derived: twice its closed
    loop's length (its steps: the horizon, ``mpc_steps`` or the shrinking horizon and its hold; at
    ``plant_rate_hz``, or the robot's step) plus ``node_timeout`` ten times (the solve, the last
    messages) and, with ``mpc_lockstep``, twice per re-solve (the loop waits for each). A graph
    fooled into looking busy (forged states without a key) ends there, exit 1."""
    steps = MPCSchedule.of(problem, dataclasses.replace(plant, mpc=bool(mpc))).total()
    step_s = 1.0 / float(plant.plant_rate_hz)
    if plant.plant_interface == "robot":
        step_s = max(step_s, float(problem.dt))
    resolves = -(-steps // int(plant.mpc_every)) if mpc and plant.mpc_lockstep else 0
    limit = 2.0 * steps * step_s + float(node_timeout) * (10 + 2 * resolves)
    return limit, (f"derived from its problem: 2 x {steps} steps x {step_s:g} s + {10 + 2 * resolves} x node_timeout "
                   f"{float(node_timeout):g} s; --timeout sets another")


def _finish(col: Collector, node, plan: Launch, started_at: float, stop: _Stop) -> float:
    """After the summary: the re-solve the plant still waited for, then solve 1's final Dual and
    solution messages (other writers, no ordering; a reliable writer's repair of a lost sample can
    take its heartbeat period). Returns when the plant was done."""
    pending = col.summary.get("outstanding_solve")
    timeout = plan.graph.node_timeout
    deadline = time.monotonic() + timeout
    while isinstance(pending, int) and pending not in col.final:
        node.spin_once(0.05)
        stop.check()
        who = col.lost()
        if who is not None:
            raise _fault(col, who, _lost_text(col, who), plan.mpc)
        if time.monotonic() > deadline:  # the graph's own result has no solve outstanding
            raise _fault(col, col.names["dual"], f"the plant finished with solve {pending} outstanding: its final "
                         f"Dual did not come within {timeout:g} s", plan.mpc)
    t_done = time.monotonic()

    def have_solution() -> bool:
        return 1 in col.final and col.final[1][0] in col.refs and col.final[1][0] in col.trajs

    deadline = t_done + min(plan.graph.node_timeout, 10.0)
    while not have_solution() and time.monotonic() < deadline:
        node.spin_once(0.05)
        stop.check()
    dual = col.names["dual"]
    if 1 not in col.final:
        raise GraphError("the plant finished but the first solve's final Dual was not received", node=dual)
    if not have_solution():
        raise GraphError("the plant finished but the first solve's solution was not received", node=dual)
    return t_done


def _preload_answer() -> None:
    """Import what the answer needs (:mod:`.solving`: JAX, for the summary's executed rollout) on a
    thread of its own while the nodes start, instead of before they start or after they answered."""
    threading.Thread(target=importlib.import_module, args=(f"{__package__}.solving",), name="preload-answer",
                     daemon=True).start()


def _answer(plan: Launch, col: Collector, times: dict, bridge, foxglove_port) -> dict:
    """``api.summary`` of solve 1 as the graph computed it, with ``closed_loop`` and ``graph``."""
    from .solving import summary  # noqa: PLC0415  (JAX, the solvers' module, once the graph has answered)

    res = first_solve(plan.spec, col)
    out = summary(plan.spec, res)
    out["closed_loop"] = {k: v for k, v in col.summary.items() if k != "x_final"}
    # the executed states after steps 1 .. steps (None: a PlantState the launcher did not receive)
    out["closed_loop"]["x"] = [col.states.get(t) for t in range(1, int(col.summary["steps"]) + 1)]
    solves = {s: {"iterations": col.final[s][0], "solve_time_s": col.final[s][1] - col.requests[s]}
              for s in sorted(col.final) if s in col.requests}
    t = times
    closed = t["done"] - col.final[1][1]
    out["graph"] = {
        "solve_time_s": res.wall_time_s,
        "per_iteration_s": res.wall_time_s / max(1, res.iterations),
        "closed_loop_time_s": closed,
        "solves": solves,
        "log_dir": str(plan.log_dir),
        # where the command's time goes, in s from the call (each node's readiness: JIT compile or
        # cache load, layer warm-up, discovery)
        "timings": {
            "processes_started_s": t["start"] - t["enter"],
            "nodes_ready_s": {n: at - t["enter"] for n, at in sorted(col.ready_at.items())},
            "graph_ready_s": t["ready"] - t["enter"],
            "first_solve_s": res.wall_time_s,
            "closed_loop_s": closed,
            "total_s": time.monotonic() - t["enter"],
        },
    }
    if bridge is not None:
        out["graph"]["foxglove"] = {"url": f"ws://127.0.0.1:{foxglove_port}", "sent": dict(bridge.counts)}
    return out


def launch(target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None, mpc: bool = False,
           record: str | os.PathLike | None = None, timeout: float | None = None,
           startup_timeout: float = DEFAULT_STARTUP_TIMEOUT, log_dir: str | os.PathLike | None = None,
           verbose: bool = True, on_started=None, foxglove_port: int | None = None,
           foxglove_all: bool = False, nodes=NODES, namespace: str = NAMESPACE, params_file=None,
           ros_args=()) -> dict:
    """Run the graph on ``target`` (as ``lca-ros solve``: ``ic``, ``seed``, ``overrides``) and return
    ``api.summary`` of its answer plus ``closed_loop`` and ``graph``.

    Parameters
    ----------
    overrides : the ``--set`` pairs; node settings (:data:`lca_ros.api.spec.NODE_KEYS`, e.g.
        ``node_timeout``, ``mpc_every``, ``noise_std``) go to the nodes, the rest to ``api.resolve``.
    mpc : model predictive control in the plant (``mpc_mode``: shrinking, the default, or receding).
    record : rosbag2 MCAP directory recording every topic of the graph.
    timeout : overall limit in seconds after start-up (None: the default, :func:`time_limit`; inf: none).
    startup_timeout : seconds for the nodes to start (JIT compile) and announce readiness.
    log_dir : where each node's log goes (default: a new temporary directory).
    on_started : ``callback({name: pid})`` once the processes run (tests use it).
    foxglove_port : serve the graph's topics to Foxglove on ``ws://127.0.0.1:PORT`` (None: no bridge);
        ``foxglove_all`` adds the per-iteration topics. A port out of range or in use is an InputError.
    nodes : the nodes started here (default all four); the others are awaited from elsewhere, e.g.
        another machine (:func:`~.processes.remote_commands`), within ``startup_timeout``.
    namespace : the graph's ROS namespace (default ``/lca``): the nodes', the launcher's, their topics'.
    params_file : a ROS parameters file every node loads (``--params-file``; its sections pick the nodes).
    ros_args : more ROS arguments for every node (``-p``, topic remaps, ``--log-level``, ...).

    Raises
    ------
    lca_ros.api.InputError : bad scenario/overrides (before anything starts).
    GraphError : a node died or never answered (names it); the others are stopped.
    """
    t_enter = time.monotonic()
    plan = preflight(target, ic, seed, overrides, mpc, nodes, log_dir, foxglove_port, namespace, params_file, ros_args)
    with _signals() as stop, _message_key(plan) as key, \
            _listeners(plan, record, foxglove_port, foxglove_all, verbose, key) as (node, col, bridge), \
            NodeProcesses(plan.log_dir, plan.env, namespace=plan.namespace) as procs:
        _start_nodes(plan, procs, node.get_logger(), verbose)
        _preload_answer()
        if on_started is not None:
            on_started(procs.pids())
        t_start = time.monotonic()
        limit = plan.time_limit[0] if timeout is None else timeout
        ready = _supervise(col, node, procs, plan, t_enter, startup_timeout, limit, verbose, stop)
        done = _finish(col, node, plan, ready, stop)
        return _answer(plan, col, {"enter": t_enter, "start": t_start, "ready": ready, "done": done}, bridge,
                       foxglove_port)
