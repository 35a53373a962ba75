"""The trial kinds of ``lca-ros faults``: each runs the real graph (``launch``) once with one fault.

A trial returns a :class:`Trial`: whether the graph survived as it must (node faults: the launcher
exits 1 within ``node_timeout`` of the fault naming the node, no process left; hostile input: no
node dies and the launch returns), whether its answer is the loopback run's (1e-9; None where a
fault ends the run) and its time penalty (hostile input: the launch's extra wall time over the
loopback run; node faults: from the fault to the launcher's exit).

:data:`TRIAL_KINDS` is the table: ``name -> (description, function(ctx, rng, index) -> Trial)``.
Another kind (loss, two hosts) is one more entry.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .. import api
from ..api.launcher import GraphError, launch
from ..graph.node import RosNode
from ..graph.qos import QOS_READER
from ..graph.topics import TOPICS, node_name
from ..nodes import protocol as c
from . import netns
from .hostile import KINDS, SERVING_READERS, Injector, hostile_batches
from .impostor import IMPOSTOR_SOLVE, Impostor
from .shared import SharedGraphs
from .split import SplitError

__all__ = ["ALL_NODES", "DEFAULT_TRIAL_LIMIT_S", "FAULT_SOLVE", "FORGED_MPC", "LAPSE_AT_STEP", "LAYER_NODES",
           "MPC_STEPS", "NODE_TIMEOUT_S", "SCENARIO", "SPLIT_NODE_TIMEOUT_S", "T", "TRIAL_KINDS", "TRIAL_LIMIT_S",
           "alive", "Context", "foreign_lapse", "forged_requests", "hostile_input", "launcher_kill", "node_fault",
           "same_answer", "split_trial", "Trial"]

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in TOPICS.items()}

SCENARIO = "unicycle"
LAYER_NODES = ("planner", "tracker", "dual")
ALL_NODES = (*LAYER_NODES, "plant")
NODE_TIMEOUT_S = 3.0  # the stop trials' node_timeout: a frozen node is named this long after its last heartbeat
MPC_STEPS = 60
#: The solve of the node-fault trials at an ADMM iteration: a small fixed rho (no balancing) takes
#: the unicycle 146 ADMM iterations (about 0.5 s through the graph), so a fault drawn in the first
#: half lands while the solve runs, whatever the trigger's lag. With the default 9 iterations
#: (about 30 ms) a SIGSTOP at iteration 1 once landed after the solve had ended (CI).
FAULT_SOLVE = {"rho": 0.01, "balance_rho": False}
#: The closed loop of the forged-request trials (issue 20): receding MPC for 250 steps (5 s at 50 Hz,
#: a re-solve every 0.1 s), the attack at step 50.
FORGED_MPC = {"mpc_mode": "receding", "mpc_steps": 250}
FORGED_AT_STEP = 50


@dataclass
class Trial:
    survived: bool
    identical: bool | None
    penalty_s: float | None
    detail: str = ""
    skipped: bool = False  # the trial cannot run here (e.g. network namespaces need root); detail says why


@dataclass
class Context:
    """The loopback runs every trial is compared with (computed once per report)."""

    scenario: str = SCENARIO
    baseline: dict = field(default_factory=dict)  # launch()'s answer without a fault
    baseline_s: float = 0.0
    iterations: int = 0
    log_root: str | None = None
    fault_iterations: int = 0  # ADMM iterations of the node-fault trials' solve (FAULT_SOLVE)
    mpc: dict = field(default_factory=dict)  # the closed loop of FORGED_MPC without an attack (mpc_baseline)
    shared: SharedGraphs | None = None  # the serving graphs the input and forged-ids trials share

    @classmethod
    def create(cls, scenario: str = SCENARIO, log_root: str | None = None) -> "Context":
        launch(scenario, verbose=False)  # warm (JIT caches), then the timed loopback run
        t0 = time.monotonic()
        out = launch(scenario, verbose=False)
        slow = api.solve(api.resolve(scenario, 0, 0, overrides=FAULT_SOLVE))  # in process: the graph's answer
        return cls(scenario, out, time.monotonic() - t0, int(out["admm_iterations"]), log_root, int(slow.iterations))

    def mpc_baseline(self) -> dict:
        """The closed loop of :data:`FORGED_MPC` without an attack (``closed_loop`` with ``wall_s``),
        run once, on first use."""
        if not self.mpc:
            t0 = time.monotonic()
            out = launch(self.scenario, mpc=True, overrides=FORGED_MPC, verbose=False)
            self.mpc = {**out["closed_loop"], "wall_s": time.monotonic() - t0}
        return self.mpc

    def log_dir(self, name: str, index: int) -> str | None:
        return None if self.log_root is None else os.path.join(self.log_root, f"{name}-{index}")

    def shared_graphs(self) -> SharedGraphs:
        """The serving graphs the input and forged-ids trials share (:mod:`.shared`), made on first use."""
        if self.shared is None:
            self.shared = SharedGraphs(self.scenario, self.log_dir)
        return self.shared

    def serving_log(self, key: str, node: str) -> str | None:
        """The log of node ``node`` of the shared serving graph of ``key`` (with a ``log_root``)."""
        return self.shared_graphs().log(key, node)

    def close(self) -> None:
        """Stop the serving graphs the trials shared."""
        if self.shared is not None:
            self.shared.close()


def same_answer(out: dict, ref: dict, atol: float = 1e-9) -> bool:
    """The graph's answer equals the loopback run's: iterations, oracle calls and x, u, r to ``atol``."""
    if out.get("admm_iterations") != ref["admm_iterations"] or out.get("oracle_calls") != ref["oracle_calls"]:
        return False
    return all(np.allclose(out[k], ref[k], atol=atol, rtol=0) for k in ("x", "u", "r"))


def alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


# ---- node faults --------------------------------------------------------------------------------
class _Trigger:
    """Watches the graph from a node of its own and fires ``action()`` once a Dual of iteration
    ``iteration`` (any solve) or a PlantState of step ``step`` (not an impostor's) arrives."""

    def __init__(self, action, iteration: int | None = None, step: int | None = None) -> None:
        self.action, self.iteration, self.step = action, iteration, step
        self.fired_at = None
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _fire(self) -> None:
        if self.fired_at is None:
            self.fired_at = time.monotonic()
            self.action()

    def _run(self) -> None:
        node = RosNode("/lca_faults/trigger")
        try:
            if self.iteration is not None:
                node.create_subscription(c.Dual, T["dual"], lambda m: self._fire()
                                         if m.iteration >= self.iteration else None, QOS_READER)
            if self.step is not None:
                node.create_subscription(c.PlantState, T["plant/state"], lambda m: self._fire()
                                         if m.step >= self.step and m.solve_id != IMPOSTOR_SOLVE else None)
            while not self.stop.is_set():
                node.spin_once(0.02)
        finally:
            node.shutdown()


def node_fault(ctx: Context, rng, index: int, sig: int, mpc: bool, name: str | None = None,
               record: str | None = None, impostor: bool = False, authenticate: bool = True) -> Trial:
    """SIGKILL or SIGSTOP of one node (the trial index picks it, cycling) at a random ADMM
    iteration of the first solve, or with ``mpc`` at a random plant step of the closed loop;
    with ``impostor``, while a foreign process asserts the node's liveliness (and, for the
    plant, publishes PlantStates: :mod:`.impostor`); ``authenticate``: the launch's setting."""

    if name is None:
        name = ALL_NODES[index % len(ALL_NODES)]
        if mpc and name == "plant" and index % 2:  # the plant's two faults during MPC alternate with the layers'
            name = LAYER_NODES[index % 3]
    pids: dict = {}
    target = {}

    def fault():
        os.kill(pids[node_name(name)], sig)

    if mpc:
        target["step"] = int(rng.integers(5, MPC_STEPS - 10))
    else:
        # in the first half of a long solve: a fault late in it may land after the node's last
        # message of the solve, which then ends first (the launcher rightly says "with no solve under way")
        target["iteration"] = int(rng.integers(1, max(2, ctx.fault_iterations // 2)))
    trigger = _Trigger(fault, **target)
    trigger.thread.start()
    # receding: a closed loop of MPC_STEPS steps (a shrinking one ends after the horizon and the hold)
    overrides = {"node_timeout": NODE_TIMEOUT_S, "authenticate": authenticate,
                 **({"mpc_mode": "receding", "mpc_steps": MPC_STEPS} if mpc else FAULT_SOLVE)}
    if not mpc and name == "plant":  # the plant idles during the solve: stretch its closed loop
        overrides["plant_rate_hz"] = 5.0
    err = None
    cover = Impostor(name, NODE_TIMEOUT_S, states=name == "plant") if impostor else contextlib.nullcontext()
    try:
        with cover:
            launch(ctx.scenario, mpc=mpc, overrides=overrides, verbose=False, on_started=pids.update,
                   log_dir=ctx.log_dir(f"{'mpc' if mpc else 'admm'}-{signal.Signals(sig).name}-{name}", index),
                   record=record)
    except GraphError as e:
        err = e
    finally:
        trigger.stop.set()
        trigger.thread.join(timeout=10)
    t_end = time.monotonic()
    left = [p for p in pids.values() if alive(p)]
    where = f"{name} at {'step' if mpc else 'iteration'} {next(iter(target.values()))}"
    if trigger.fired_at is None:
        return Trial(False, None, None, f"{where}: the fault never fired")
    latency = t_end - trigger.fired_at
    limit = NODE_TIMEOUT_S + (1.0 if sig == signal.SIGSTOP else 0.0) + 2.0  # + an assertion's age, _stop's grace
    ok = (err is not None and err.code == 1 and err.node == node_name(name) and not left
          and latency <= limit + 5.0)
    named = "" if err is None else f" (named {err.at - trigger.fired_at:.2f} s after the fault)"
    detail = (f"{where}: " + (str(err).splitlines()[0] if err else "no error") + named
              + (f"; left: {left}" if left else ""))
    return Trial(ok, None, latency, detail)


def launcher_kill(ctx: Context, rng, index: int) -> Trial:
    """SIGKILL of ``lca-ros launch --mpc`` itself at a random time of its closed loop: every node
    must notice (its parent is gone) and exit on its own within ``node_timeout``."""

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "lca_ros", "launch", ctx.scenario, "--mpc", "--set", f"node_timeout={NODE_TIMEOUT_S}",
           "--mpc-mode", "receding", "--set", f"mpc_steps={10 * MPC_STEPS}"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env, start_new_session=True)
    pids = []
    try:
        for line in proc.stderr:
            m = re.search(r"started /lca/\w+ \(pid (\d+)\)", line)
            if m:
                pids.append(int(m.group(1)))
            if "solving" in line:
                break
        time.sleep(float(rng.uniform(0.2, 2.0)))
        t_fault = time.monotonic()
        proc.kill()
        proc.wait()
        deadline = t_fault + NODE_TIMEOUT_S
        while time.monotonic() < deadline and any(alive(p) for p in pids):
            time.sleep(0.05)
        latency = time.monotonic() - t_fault
        left = [p for p in pids if alive(p)]
        return Trial(len(pids) == 4 and not left, None, latency,
                     f"{len(pids)} nodes, {len(left)} left after {latency:.1f} s")
    finally:
        for p in pids:  # what did not go on its own (a failed trial) is stopped here
            try:
                os.killpg(p, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()


# ---- hostile input --------------------------------------------------------------------------------
def hostile_input(ctx: Context, rng, index: int, kind: str, count: int = 1000, authenticate: bool = True,
                  fresh: bool = False) -> Trial:
    """``count`` hostile samples of ``kind`` per topic the nodes read (:mod:`.hostile`), sent by a
    foreign participant while an executed goal runs on the serving graph the input trials share
    (:mod:`.shared`): no node may die (the graph still serves), and the goal's answer is
    the loopback run's (``authenticate``: the graph's setting; without a key the samples reach the
    nodes' checks of their content). Penalty: the goal's wall time over the same goal without it.
    ``fresh``: on a serving graph started for this trial (its logs then hold this trial's lines only:
    :meth:`Context.serving_log`)."""
    from ..client import ClientError  # noqa: PLC0415  (rclpy only where a trial runs)

    problem = api.resolve(ctx.scenario, 0, 0).problem
    batches = hostile_batches(kind, problem, count, seed=int(rng.integers(2**31)))
    key = "input" if authenticate else "input-unsigned"
    try:
        g, (base_wall, _) = ctx.shared_graphs().graph(key, "--set", "node_timeout=20", "--set",
                                                      f"authenticate={str(authenticate).lower()}", fresh=fresh)
    except (GraphError, ClientError) as e:
        return Trial(False, False, None, f"{kind}: the serving graph: {str(e).splitlines()[0]}")
    try:
        with Injector(batches, readers=SERVING_READERS) as inj:  # it floods once it sees this goal's request
            t0 = time.monotonic()
            a = g.client.solve(problem.x0, execute=True, problem=problem, timeout=120)
            wall = time.monotonic() - t0
            deadline = time.monotonic() + 30.0
            while inj.ended_at is None and time.monotonic() < deadline:  # the whole flood, then the health check
                time.sleep(0.05)
        g.client.wait_until_serving(30.0)
    except ClientError as e:
        return Trial(False, False, None, f"{kind}: {str(e).splitlines()[0]}")
    serving = g.proc.poll() is None and a.status == "succeeded"
    if a.result is None:
        return Trial(False, False, None, f"{kind}: the goal was {a.status} ({a.stop_reason} {a.detail})")
    out = api.summary(api.resolve(ctx.scenario, 0, 0), a.result)
    return Trial(serving, same_answer(out, ctx.baseline), wall - base_wall,
                 f"{kind}: {inj.sent} sent in {((inj.ended_at or 0) - (inj.started_at or 0)):.2f} s")


# ---- forged requests (issue 20, item 1) -----------------------------------------------------------
class _Forger:
    """A foreign node (a thread) that reads the plant's requests off the wire and, once the plant
    reaches step :data:`FORGED_AT_STEP`, sends three SolveRequests with its next three solve ids
    and graph id ``graph_id`` (None: the graph's own, as read off the wire), from a state 0.3 off."""

    def __init__(self, problem, graph_id: int | None) -> None:
        self.problem, self.graph_id = problem, graph_id
        self.latest = self.own = 0
        self.step = 0
        self.sent: list[tuple[int, int]] = []  # (solve id, graph id) of each forged request
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _seen(self, m) -> None:
        if int(m.graph_id):  # the plant's (a launch has a graph id)
            self.latest, self.own = max(self.latest, int(m.solve_id)), int(m.graph_id)

    def _run(self) -> None:
        node = RosNode("/lca_foreign/forger")
        try:
            pub = node.create_publisher(c.SolveRequest, T["solve_request"], TOPICS["solve_request"].writer)
            node.create_subscription(c.SolveRequest, T["solve_request"], self._seen, QOS_READER)
            node.create_subscription(c.PlantState, T["plant/state"], lambda m: setattr(self, "step", int(m.step)))
            while not self.stop.is_set() and not (self.step >= FORGED_AT_STEP and self.latest):
                node.spin_once(0.02)
            p = self.problem
            for sid in range(self.latest + 1, self.latest + 4):
                gid = self.own if self.graph_id is None else self.graph_id
                pub.publish(c.request_msg(sid, np.asarray(p.x0, dtype=float) + 0.3, p.m, graph_id=gid))
                self.sent.append((sid, gid))
            while not self.stop.is_set():
                node.spin_once(0.05)
        finally:
            node.shutdown()


def forged_requests(ctx: Context, rng, index: int, authenticate: bool = True) -> Trial:
    """Three forged SolveRequests with the plant's next three solve ids during receding MPC
    (:data:`FORGED_MPC`: an executed goal on the serving graph these trials share), their graph id
    cycling with ``index`` through 0, a foreign one and the graph's own (without ``authenticate``: 0
    and a foreign one; the graph's own then passes for the graph's, which a key prevents). Survived:
    re-planning goes on, at most 5 overruns more than the same goal without the attack and a terminal
    error within twice its; penalty: the goal's extra wall time over that one's."""
    from ..client import ClientError  # noqa: PLC0415  (rclpy only where a trial runs)

    key = "forged-ids" if authenticate else "forged-ids-unsigned"
    args = ["--mpc", "--set", f"authenticate={str(authenticate).lower()}",
            *(a for k, v in FORGED_MPC.items() for a in ("--set", f"{k}={v}"))]
    kinds = [0, int(rng.integers(1, 2**62)), None] if authenticate else [0, int(rng.integers(1, 2**62))]
    try:
        g, (base_wall, base) = ctx.shared_graphs().graph(key, *args)
    except (GraphError, ClientError) as e:
        return Trial(False, None, None, f"the serving graph: {str(e).splitlines()[0]}")
    problem = api.resolve(ctx.scenario, 0, 0).problem
    forger = _Forger(problem, kinds[index % len(kinds)])
    forger.thread.start()
    t0 = time.monotonic()
    try:
        a = g.client.solve(problem.x0, execute=True, timeout=120)
    except ClientError as e:
        return Trial(False, None, None, f"graph id {kinds[index % len(kinds)]}: {str(e).splitlines()[0]}")
    finally:
        forger.stop.set()
        forger.thread.join(timeout=10)
    wall = time.monotonic() - t0
    if a.closed_loop is None:
        return Trial(False, None, None, f"graph id {kinds[index % len(kinds)]}: the goal was {a.status} "
                     f"({a.stop_reason} {a.detail})")
    cl = a.closed_loop
    which = {0: "0", None: "the graph's own"}.get(kinds[index % len(kinds)], "a foreign one")
    detail = (f"graph id {which}: {len(forger.sent)} sent at step {FORGED_AT_STEP}; overruns {cl['mpc_overruns']} "
              f"(without: {base['mpc_overruns']}), solves {cl['mpc_solves']} ({base['mpc_solves']}), terminal "
              f"error {cl['terminal_error']:.3g} ({base['terminal_error']:.3g})")
    ok = (len(forger.sent) == 3 and cl["mpc_overruns"] <= base["mpc_overruns"] + 5
          and cl["terminal_error"] <= 2 * base["terminal_error"] and cl["steps"] == base["steps"])
    return Trial(ok, None, wall - base_wall, detail)


# ---- two hosts and loss ------------------------------------------------------------------------
SPLIT_NODE_TIMEOUT_S = 60.0  # a lost sample is repaired at the writer's next heartbeat (3 s), maybe twice


def split_trial(ctx: Context, rng, index: int, loss: int) -> Trial:
    """One goal to the serving graph split across two hosts that the trials of a kind share
    (:meth:`.shared.SharedGraphs.split`: planner and dual in one network namespace, tracker and
    plant in the other, a veth pair between, static peers, UDP only), with ``loss`` % of the UDP
    packets entering the second dropped at random (nftables) while it runs: the graph must still
    serve and the answer must be the loopback run's; the penalty is the goal's solve time (the
    plant's request to final Dual) over the same goal's on a loopback serving graph."""

    from ..client import ClientError  # noqa: PLC0415  (rclpy only where a trial runs)

    why = netns.missing()
    if why:
        return Trial(False, None, None, f"skipped: {why}", skipped=True)
    try:
        g, base_s = ctx.shared_graphs().split({"node_timeout": SPLIT_NODE_TIMEOUT_S})
        run = g.solve(loss)
    except (SplitError, netns.NetnsError, GraphError, ClientError) as e:
        return Trial(False, False, None, f"loss {loss} %: {str(e).splitlines()[0]}")
    crossed = run.crossed.tx_packets + run.crossed.rx_packets
    return Trial(g.alive(), same_answer(run.summary, ctx.baseline), run.solve_s - base_s,
                 f"loss {loss} %: {run.dropped} packets dropped, {crossed} crossed the veth")


# ---- a foreign writer's lapse (issue 29) ----------------------------------------------------------
#: The foreign-lapse trials' foreign writer: its lease, and the plant step of its one assertion.
LAPSE_LEASE_S = 1.0
LAPSE_AT_STEP = 50


def foreign_lapse(ctx: Context, rng, index: int) -> Trial:
    """A foreign writer on a node's liveliness topic (cycling through the four) asserts once, at
    step :data:`LAPSE_AT_STEP` of a receding MPC run (:data:`FORGED_MPC`, node_timeout
    :data:`NODE_TIMEOUT_S`), and falls silent: its lease runs out while the graph runs (and, before
    the graph starts, it announces the node ready, unsigned: :mod:`.impostor`). Survived:
    the launch returns the graph's own result (no node named), every step run; the foreign
    writer logged by the node's watchers. Penalty: the extra wall time over the run without it."""
    name = ALL_NODES[index % len(ALL_NODES)]
    base = ctx.mpc_baseline()
    log_dir = ctx.log_dir("foreign-lapse", index)
    t0 = time.monotonic()
    cover = Impostor(name, LAPSE_LEASE_S, once_at=LAPSE_AT_STEP)
    try:
        with cover:
            out = launch(ctx.scenario, mpc=True, overrides={**FORGED_MPC, "node_timeout": NODE_TIMEOUT_S},
                         verbose=False, log_dir=log_dir)
    except GraphError as e:
        return Trial(False, None, None, f"{name}: {str(e).splitlines()[0]} ({cover.output.strip() or 'no assertion'})")
    wall = time.monotonic() - t0
    cl = out["closed_loop"]
    asserted = "asserted once" in cover.output
    logged = None
    if log_dir is not None:  # a watcher of the node's names the foreign writer once
        watcher = "plant" if name != "plant" else "planner"
        with open(os.path.join(log_dir, f"{watcher}.log")) as fh:
            logged = sum(f"a foreign writer on /lca/alive/{name}" in line for line in fh)
    ok = asserted and cl["steps"] == base["steps"] and bool(cl["success"]) and logged in (None, 1)
    detail = (f"{name}: {cover.output.strip() or 'never asserted'}; the graph finished: {cl['steps']} steps, "
              f"success {cl['success']}, stop_reason {cl['stop_reason']}"
              + ("" if logged is None else f"; foreign writer logged {logged} time(s)"))
    return Trial(ok, None, wall - base["wall_s"], detail)


def _impostor(ctx: Context, rng, index: int, authenticate: bool) -> Trial:
    """SIGSTOP during MPC of the plant, the planner, the tracker, the dual (cycling) under an impostor."""
    name = ("plant", *LAYER_NODES)[index % len(ALL_NODES)]
    return node_fault(ctx, rng, index, signal.SIGSTOP, True, name=name, impostor=True, authenticate=authenticate)


def _kinds() -> dict:
    out = {
        "kill": ("SIGKILL of a node at an ADMM iteration",
                 lambda ctx, rng, i: node_fault(ctx, rng, i, signal.SIGKILL, False)),
        "stop": ("SIGSTOP of a node at an ADMM iteration",
                 lambda ctx, rng, i: node_fault(ctx, rng, i, signal.SIGSTOP, False)),
        "kill-mpc": ("SIGKILL of a node during MPC", lambda ctx, rng, i: node_fault(ctx, rng, i, signal.SIGKILL, True)),
        "stop-mpc": ("SIGSTOP of a node during MPC", lambda ctx, rng, i: node_fault(ctx, rng, i, signal.SIGSTOP, True)),
        "kill-launcher": ("SIGKILL of the launcher (MPC)", launcher_kill),
        "stop-impostor": ("SIGSTOP of a node during MPC while a foreign process asserts its liveliness (and "
                          "sends PlantStates for the plant)", lambda ctx, rng, i: _impostor(ctx, rng, i, True)),
        "stop-impostor-unsigned": ("the same without a message key (the PlantStates reach the launcher)",
                                   lambda ctx, rng, i: _impostor(ctx, rng, i, False)),
        "foreign-lapse": ("a foreign writer on a node's liveliness topic asserts once during MPC and falls silent "
                          "(the graph must finish with its own result)", foreign_lapse),
        "forged-ids": ("3 SolveRequests with the plant's next 3 ids during MPC (graph id 0, foreign, the "
                       "graph's own)", forged_requests),
        "forged-ids-unsigned": ("the same without a message key (graph id 0, foreign)",
                                lambda ctx, rng, i: forged_requests(ctx, rng, i, authenticate=False)),
        "two-hosts": ("the graph split across two hosts (network namespaces, a veth pair)",
                      lambda ctx, rng, i: split_trial(ctx, rng, i, 0)),
        "loss-10": ("two hosts, 10 % of UDP packets into one dropped", lambda ctx, rng, i: split_trial(ctx, rng, i,
                                                                                                       10)),
        "loss-30": ("two hosts, 30 % of UDP packets into one dropped", lambda ctx, rng, i: split_trial(ctx, rng, i,
                                                                                                       30)),
    }
    for kind, what in KINDS.items():
        out[f"input-{kind}"] = (what, (lambda k: lambda ctx, rng, i: hostile_input(ctx, rng, i, k))(kind))
    return out


#: trial kind -> (what it does, function(ctx, rng, trial index) -> Trial)
TRIAL_KINDS = _kinds()
#: Seconds a trial of a kind may take (start-up included, up to the launch's 180 s) before the
#: report calls it failed, stops what it started and goes on (:func:`.report.run_trial`); the
#: kinds not named here get :data:`DEFAULT_TRIAL_LIMIT_S`.
DEFAULT_TRIAL_LIMIT_S = 300.0
TRIAL_LIMIT_S = {"two-hosts": 600.0, "loss-10": 600.0, "loss-30": 900.0}
