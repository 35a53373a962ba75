"""``lca-ros bench --graph``'s serving rows: goals to a serving graph against one-shot graph solves.

Both sides timed client-side in one run, the same starts: a one-shot launch's solve (its
``SolveRequest`` to the final ``Dual``, as the launcher sees it) against a goal to a serving graph
(``send_goal`` to the result in :class:`~lca_ros.client.GraphClient`), warm (after three goals);
then the solves per second one client gets back to back, and two clients at once (each checks it
got its own answers: the iterations of its own starts).
"""

from __future__ import annotations

import os
import signal
import statistics
import subprocess
import sys
import threading
import time

from .. import api

__all__ = ["bench_serving"]


def _start(scenario: str, namespace: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "lca_ros", "launch", scenario, "--serve", "--quiet",
                             "--namespace", namespace], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def bench_serving(scenario: str = "unicycle", starts: int = 5, goals: int = 20, namespace: str = "/bench_serving"):
    """``{"oneshot_ms", "serving_ms", "serving_solve_ms", "rate_one", "rate_two", "two_own"}``: the
    medians (ms) of ``starts`` one-shot graph solves and of ``goals`` warm goals over the same starts,
    the plant's own request-to-final-Dual time of those goals, the goals per second of one client
    and of each of two clients at once, and whether both got their own answers."""
    from ..api.launcher import launch  # noqa: PLC0415  (rclpy only for the graph's rows)
    from ..client import GraphClient  # noqa: PLC0415  (as above)

    specs = [api.resolve(scenario, ic=k) for k in range(starts)]
    expected = [api.solve(api.resolve(scenario, ic=k, overrides={"fused": False})).iterations for k in range(starts)]
    oneshot = [1e3 * launch(scenario, ic=k, verbose=False)["graph"]["solve_time_s"] for k in range(starts)]
    proc = _start(scenario, namespace)
    try:
        with GraphClient(namespace, server_timeout=240) as client:
            client.server_info()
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
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return {"oneshot_ms": statistics.median(oneshot), "serving_ms": statistics.median(times),
            "serving_solve_ms": statistics.median(inside), "rate_one": rate_one, "rate_two": rates,
            "two_own": all(own)}
