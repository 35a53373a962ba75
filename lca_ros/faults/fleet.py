"""Many serving graphs, one client, over DDS between hosts: the fan-out measured on one machine.

:func:`measure_fleet` puts ``n`` serving graphs on ``n`` hosts (network namespaces on one bridge,
:func:`~.netns.switched_hosts`; graph ``k`` in namespace ``/fleetK``, one message key on every
host) and a client on one more host, every participant on loopback plus the other hosts as static
peers (:func:`~.split.host_env`). The client (this module run as ``python -m lca_ros.faults.fleet``
inside the client host) times the same starts sent three ways after a warm-up goal per graph: to
one graph, fanned out over all ``n`` (:func:`lca_ros.client.solve_all`, each graph kept
``in_flight`` goals deep), and fanned out again with one host killed when a given goal is sent
(every process of that namespace SIGKILLed: a machine lost). The caller checks the answers
against the in-process layered solve (``fused=false``: iterations equal, x within 1e-9) and that
each start was answered once.

On one 2-core machine N graphs share the same two cores: the fan-out's time against one graph is
its overhead (discovery, a client serving N action servers), not a throughput figure.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..graph.auth import KEY_ENV, new_key, write_key
from .netns import switched_hosts
from .split import host_env

__all__ = ["measure_fleet", "print_fleet"]

KILL_LINE = "kill-now"


def _graph_argv(scenario: str, namespace: str) -> list[str]:
    return [sys.executable, "-m", "lca_ros", "launch", scenario, "--serve", "--quiet", "--namespace", namespace]


def _kill_host(netns: str) -> int:
    """SIGKILL every process of network namespace ``netns`` (a host lost); how many there were."""
    pids = subprocess.run(["ip", "netns", "pids", netns], capture_output=True, text=True).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(pid), signal.SIGKILL)
    return len(pids)


def measure_fleet(n: int, scenario: str = "unicycle", starts: int = 24, in_flight: int = 4,
                  kill_at: int | None = None, timeout: float = 600.0, log_dir=None) -> dict:
    """Fan-out over ``n`` hosts (see the module docstring); ``kill_at`` (default ``starts // 3``)
    the goal whose sending kills the last host. Returns the client's figures (``one_s``,
    ``fanout_s``, ``killed_s``, each sweep's answers as ``{"iterations", "x", "status"}`` per
    start, the notes of the killed sweep) and ``killed_host``. RuntimeError when the client fails."""
    kill_at = starts // 3 if kill_at is None else int(kill_at)
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lca_ros_fleet_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    with switched_hosts(n + 1) as sw, tempfile.TemporaryDirectory(prefix="lca_ros_key_") as key_dir:
        env = {**os.environ, KEY_ENV: str(write_key(Path(key_dir) / "graph.key", new_key()))}
        *graph_hosts, client_host = sw.hosts
        names = [f"/fleet{k}" for k in range(n)]
        for host, ns in zip(graph_hosts, names):
            with open(log_dir / f"{ns.strip('/')}.log", "wb") as fh:
                host.popen(_graph_argv(scenario, ns), env=host_env(host, sw, env), stdin=subprocess.DEVNULL,
                           stdout=fh, stderr=subprocess.STDOUT)
        argv = [sys.executable, "-m", "lca_ros.faults.fleet", scenario, ",".join(names), str(starts),
                str(in_flight), str(kill_at), f"{timeout:g}"]
        client = client_host.popen(argv, env=host_env(client_host, sw, env), stdin=subprocess.DEVNULL,
                                   stdout=subprocess.PIPE, stderr=open(log_dir / "client.log", "wb"), text=True)
        killed = None
        out = []
        deadline = time.monotonic() + timeout
        for line in client.stdout:  # the client says when to kill; its last line is the figures
            if line.strip() == KILL_LINE:
                killed = (names[-1], _kill_host(graph_hosts[-1].netns))
            else:
                out.append(line)
            if time.monotonic() > deadline:
                break
        try:
            rc = client.wait(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            client.kill()
            rc = client.wait()
        if rc != 0 or not out:
            tail = (log_dir / "client.log").read_text(errors="replace")[-3000:]
            raise RuntimeError(f"the fleet client exited {rc} (logs in {log_dir}):\n{tail}")
    figures = json.loads(out[-1])
    figures["killed_host"] = None if killed is None else {"namespace": killed[0], "processes": killed[1]}
    figures["log_dir"] = str(log_dir)
    return figures


def print_fleet(sizes, scenario: str = "unicycle", starts: int = 24) -> int:
    """``lca-ros bench --fleet N...``: :func:`measure_fleet` for each N of ``sizes``, each answer checked
    against the in-process layered solve (``fused=false``: iterations equal, the largest |dx|)."""
    import numpy as np  # noqa: PLC0415  (the caller's process only)

    from .. import api  # noqa: PLC0415  (as above)
    from ..api.spec import InputError  # noqa: PLC0415  (as above)
    from .netns import missing  # noqa: PLC0415  (as above)

    why = missing()
    if why is not None:
        raise InputError(f"--fleet needs network namespaces: {why}")
    ref = [api.solve(api.resolve(scenario, ic=k, overrides={"fused": False})) for k in range(starts)]
    print(f"lca-ros bench --fleet: {scenario}, {starts} starts, each graph on its own host (network namespace), "
          "the client on one more")
    head = (f"{'hosts':<7}{'one graph s':>12}{'fan-out s':>11}{'ratio':>7}{'host killed s':>15}{'answered':>10}"
            f"{'iters equal':>13}{'max |dx|':>10}")
    print(head)
    print("-" * len(head))
    for n in sizes:
        f = measure_fleet(n, scenario, starts)
        rows = f["one"] + f["fanout"] + f["killed"]
        answered = sum(r is not None and r["status"] == "succeeded" for r in f["killed"])
        same = all(r is not None and r["iterations"] == ref[k % starts].iterations for k, r in enumerate(rows))
        dx = max(float(np.max(np.abs(np.asarray(r["x"]) - ref[k % starts].x))) for k, r in enumerate(rows)
                 if r is not None)
        print(f"{n:<7}{f['one_s']:>12.2f}{f['fanout_s']:>11.2f}{f['fanout_s'] / f['one_s']:>7.2f}"
              f"{f['killed_s']:>15.2f}{f'{answered}/{starts}':>10}{'yes' if same else 'NO':>13}{dx:>10.1e}",
              flush=True)
        for note in f["notes"]:
            print(f"       killed sweep: {note}")
    print("(one graph = the starts to one serving graph; fan-out = the same starts over every graph, each kept 4 goals"
          " deep; host killed = the fan-out again, every process of the last host SIGKILLed when goal "
          f"{starts // 3} is sent: its goals go to the others once its action server leaves the graph (the DDS "
          "participant lease, 10 s, then 2 s absent); 2 cores: N graphs share them, so the ratio is the fan-out's "
          "overhead, not a throughput figure)")
    return 0


def _client(scenario: str, names: list[str], starts: int, in_flight: int, kill_at: int, timeout: float) -> dict:
    """The client host's part: the three sweeps, timed (see the module docstring)."""
    from .. import api  # noqa: PLC0415  (the client host's process)
    from ..client import FleetError, GraphClient, solve_all  # noqa: PLC0415  (as above)

    problem = api.resolve(scenario).problem
    specs = [api.resolve(scenario, ic=k) for k in range(starts)]
    clients = {ns: GraphClient(ns, server_timeout=timeout) for ns in names}
    try:
        for c in clients.values():
            c.wait_until_serving()
        goals = [next(iter(clients.values())).goal(s.problem.x0) for s in specs]
        for c in clients.values():  # warm: one goal per graph
            c.solve(specs[0].problem.x0)
        notes: list[str] = []

        def sweep(which: dict, on_feedback=None) -> tuple[float, list]:
            t0 = time.perf_counter()
            try:
                answers = solve_all(which, goals, problem, in_flight, on_event=notes.append, on_feedback=on_feedback)
            except FleetError as e:
                answers = e.answers
            return time.perf_counter() - t0, answers

        def kill_when(i: int):
            if i == kill_at:
                print(KILL_LINE, flush=True)
            return None

        one_s, one = sweep({names[0]: clients[names[0]]})
        fan_s, fan = sweep(clients)
        notes.clear()
        killed_s, killed = sweep(clients, on_feedback=kill_when)
    finally:
        for c in clients.values():
            c.close()

    def rows(answers: list) -> list:
        return [None if a is None or a.result is None else
                {"iterations": int(a.result.iterations), "x": a.result.x.tolist(),
                 "status": a.status} for a in answers]

    return {"hosts": len(names), "starts": starts, "in_flight": in_flight, "kill_at": kill_at, "one_s": one_s,
            "fanout_s": fan_s, "killed_s": killed_s, "one": rows(one), "fanout": rows(fan), "killed": rows(killed),
            "notes": notes}


if __name__ == "__main__":  # the client host's process (measure_fleet starts it)
    _scenario, _names, _starts, _in_flight, _kill_at, _timeout = sys.argv[1:7]
    print(json.dumps(_client(_scenario, _names.split(","), int(_starts), int(_in_flight), int(_kill_at),
                             float(_timeout))), flush=True)
