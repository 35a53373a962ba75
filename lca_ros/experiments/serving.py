"""A serving graph as a process of its own (:class:`ServingGraph`: the closed-loop study's graph rows,
the benchmark), and ``lca-ros bench --graph``'s serving rows: goals against one-shot graph solves.

Both sides timed client-side in one run, the same starts: a one-shot launch's solve (its
``SolveRequest`` to the final ``Dual``, as the launcher sees it) against a goal to a serving graph
(``send_goal`` to the result in :class:`~lca_ros.client.GraphClient`), warm (after three goals);
then the solves per second one client gets back to back, and two clients at once (each checks it
got its own answers: the iterations of its own starts).
"""

from __future__ import annotations

import contextlib
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from .. import api
from ..api.launcher import DEFAULT_STARTUP_TIMEOUT, GraphError

__all__ = ["ServingGraph", "bench_serving"]


class ServingGraph(contextlib.AbstractContextManager):
    """``with ServingGraph("unicycle", "/study", "--mpc") as g:`` a serving graph as a process of its own
    (``lca-ros launch SCENARIO --serve --namespace NS ARGS...``), up (every node active) when the
    block starts, stopped (SIGINT: deactivated, shut down, every process gone) when it ends; ``g.client``
    its :class:`~lca_ros.client.GraphClient`. GraphError if it does not come up within ``timeout`` s
    (with the last lines of its output)."""

    def __init__(self, scenario: str, namespace: str, *args: str, timeout: float = DEFAULT_STARTUP_TIMEOUT) -> None:
        self.scenario, self.namespace, self.args, self.timeout = scenario, namespace, args, timeout
        self.proc = self.client = None

    def __enter__(self) -> "ServingGraph":
        from ..client import GraphClient, NoServer  # noqa: PLC0415  (rclpy only where a graph is started)

        self._out = tempfile.TemporaryFile()
        self.proc = subprocess.Popen([sys.executable, "-m", "lca_ros", "launch", self.scenario, "--serve", "--quiet",
                                      "--namespace", self.namespace, *self.args], stdin=subprocess.DEVNULL,
                                     stdout=self._out, stderr=subprocess.STDOUT, start_new_session=True)
        self.client = GraphClient(self.namespace, server_timeout=self.timeout)
        try:
            deadline = time.monotonic() + self.timeout
            while True:  # the launcher logs nothing (--quiet): the plant's server_info says when it serves
                try:
                    self.client.wait_until_serving(timeout=1.0)
                    break
                except NoServer:
                    if self.proc.poll() is not None or time.monotonic() > deadline:
                        raise GraphError(f"the serving graph {self.namespace} did not come up: "
                                         f"{self.output()[-1500:]}", node=self.namespace) from None
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def output(self) -> str:
        self._out.seek(0)
        return self._out.read().decode(errors="replace")

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._out.close()


def bench_serving(scenario: str = "unicycle", starts: int = 5, goals: int = 20, namespace: str = "/bench_serving"):
    """``{"oneshot_ms", "serving_ms", "serving_solve_ms", "rate_one", "rate_piped", "rate_two", "two_own"}``:
    the medians (ms) of ``starts`` one-shot graph solves and of ``goals`` warm goals over the same starts,
    the plant's own request-to-final-Dual time of those goals, the goals per second of one client
    waiting for each answer before the next goal, of one client keeping :data:`~lca_ros.client.IN_FLIGHT` goals
    in flight (:func:`~lca_ros.client.solve_all`, as ``lca-ros solve --graph --ic A:B``), and of each of
    two clients at once, and whether every client got its own answers."""
    from ..api.launcher import launch  # noqa: PLC0415  (rclpy only for the graph's rows)
    from ..client import GraphClient, solve_all  # noqa: PLC0415  (as above)

    specs = [api.resolve(scenario, ic=k) for k in range(starts)]
    expected = [api.solve(api.resolve(scenario, ic=k, overrides={"fused": False})).iterations for k in range(starts)]
    oneshot = [1e3 * launch(scenario, ic=k, verbose=False)["graph"]["solve_time_s"] for k in range(starts)]
    with ServingGraph(scenario, namespace, timeout=240) as g:
        client = g.client
        for s in specs[:3]:  # warm
            client.solve(s.problem.x0, problem=s.problem)
        times, inside = [], []
        for j in range(goals):
            s = specs[j % starts]
            t0 = time.perf_counter()
            a = client.solve(s.problem.x0, problem=s.problem)
            times.append(1e3 * (time.perf_counter() - t0))
            inside.append(1e3 * a.result.wall_time_s)
        t0 = time.perf_counter()
        for j in range(goals):
            client.solve(specs[j % starts].problem.x0)
        rate_one = goals / (time.perf_counter() - t0)
        t0 = time.perf_counter()  # as `lca-ros solve --graph --ic 0:N` sends them: the next goal queued in the plant
        piped = solve_all({namespace: client}, [client.goal(specs[j % starts].problem.x0) for j in range(goals)],
                          specs[0].problem)
        rate_piped = goals / (time.perf_counter() - t0)
        piped_own = [a.result.iterations for a in piped] == [expected[j % starts] for j in range(goals)]
        rates, own = [0.0, 0.0], [False, False]

        def second(i: int) -> None:
            with GraphClient(namespace, server_timeout=60) as c:
                t = time.perf_counter()
                got = [c.solve(specs[(j + i) % starts].problem.x0, problem=specs[0].problem).result.iterations
                       for j in range(goals)]
                rates[i] = goals / (time.perf_counter() - t)
                own[i] = got == [expected[(j + i) % starts] for j in range(goals)]

        threads = [threading.Thread(target=second, args=(i,)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    return {"oneshot_ms": statistics.median(oneshot), "serving_ms": statistics.median(times),
            "serving_solve_ms": statistics.median(inside), "rate_one": rate_one, "rate_piped": rate_piped,
            "rate_two": rates, "two_own": all(own) and piped_own}
