"""``lca-ros solve SCENARIO --graph [NS]`` / ``--graphs all|NS,NS``: the starts as goals to serving graphs
(:mod:`lca_ros.client`; several graphs: :func:`~lca_ros.client.solve_all`, each kept ``IN_FLIGHT`` goals deep, a
start whose graph is lost sent again to another, the answers in start order).

It prints what the in-process ``solve`` prints (the same format and JSON fields; the values those of
``--set fused=false``, the graph's layered loop), a progress line from the feedback on stderr, and
whether the answer's signature verified. ``--set tol=`` / ``max_iters=`` travel with each goal;
any other setting that differs from the server's (its ``server_info``) is bad input (exit 2, naming
them); graphs whose settings differ from each other: exit 2, naming them. No server within
``--graph-timeout``: exit 1; a server lost mid-goal: exit 1, naming it (with ``--graphs``: only
once every graph is lost, the starts not answered named).
"""

from __future__ import annotations

import sys
import time

from ..api import jsonsafe
from .common import EXIT_ERROR, EXIT_NOT_CONVERGED, EXIT_OK, CliError, emit_summary, print_batch

__all__ = ["solve_on_graph"]

def _progress(label: str):
    """A feedback callback that writes at most ~4 progress lines a second to stderr."""
    last = [0.0]

    def on_feedback(fb) -> None:
        now = time.monotonic()
        if now - last[0] >= 0.25:
            last[0] = now
            if fb.executing:
                what = f"executing: step {fb.step}, tracking error {fb.tracking_error:.3g}"
            elif fb.iteration == 0:
                what = f"solving (rho {fb.rho:.3g})"
            else:
                what = (f"ADMM iteration {fb.iteration}, primal {fb.primal_residual:.3g}, dual {fb.dual_residual:.3g}, "
                        f"rho {fb.rho:.3g}, oracle calls {fb.oracle_calls}")
            print(f"lca-ros: {label}: {what}", file=sys.stderr)

    return on_feedback


def _goal_limits(spec, server: dict) -> dict:
    """The per-goal limits of ``spec`` where they differ from the server's (``tol``, ``max_iters``)."""
    opts = server["settings"]["options"]
    out = {}
    if float(spec.options.tol) != float(opts["tol"]):
        out["tol"] = float(spec.options.tol)
    if int(spec.options.max_iters) != int(opts["max_iters"]):
        out["max_iters"] = int(spec.options.max_iters)
    return out


def _namespaces(args, scenario: str) -> list[str]:
    """The graphs to use: ``--graph NS`` (one), ``--graphs NS,NS`` or ``--graphs all`` (every serving
    graph of ``scenario`` on the domain: exit 1 saying what was seen if none)."""
    from ..client import discover  # noqa: PLC0415  (rclpy only for --graph)
    from ..graph.node import check_namespace  # noqa: PLC0415  (as above)

    if args.graphs is None:
        return [args.graph]
    if args.graphs != "all":
        names = [n.strip() for n in args.graphs.split(",") if n.strip()]
        if not names or len(set(names)) != len(names):
            raise CliError(f"--graphs takes all or a comma-separated list of namespaces without repeats, got "
                           f"{args.graphs!r}")
        for n in names:
            try:
                check_namespace(n)
            except ValueError as e:
                raise CliError(f"--graphs: {e}") from None
        return names
    seen = discover(min(args.graph_timeout, 5.0))
    mine = [g["namespace"] for g in seen if g["scenario"] == scenario and g["serving"] == "yes"]
    if not mine:
        what = "; ".join(f"{g['namespace']} ({g['scenario']}, serving: {g['serving']})" for g in seen) or "nothing"
        raise _NoGraph(f"--graphs all: no graph serving {scenario} on this domain; seen: {what}")
    return mine


class _NoGraph(Exception):
    """No graph to send to (exit 1)."""


def solve_on_graph(args, ic, overrides: dict) -> int:
    """``--graph`` / ``--graphs``: every start of ``--ic`` (one, or ``A:B``) as a goal; exit 0 when
    all converged."""
    import numpy as np  # noqa: PLC0415  (a command loads what it runs)

    from .. import api, scenarios  # noqa: PLC0415  (a command loads what it runs)
    from ..api.spec import server_settings, settings_differences, split_overrides  # noqa: PLC0415  (as above)
    from ..client import ClientError, FleetError, GraphClient, solve_all  # noqa: PLC0415  (rclpy only for --graph)
    from ..graph.env import ros_environment  # noqa: PLC0415  (the loopback rule)

    if args.graph is not None and args.graphs is not None:
        raise CliError("--graph NS and --graphs NS,... exclude each other (one graph, or several)")
    if args.method != "admm":
        raise CliError("--graph solves with the graph's ADMM layers; --method ilqr is in-process only "
                       "(lca-ros solve SCENARIO --method ilqr)")
    if args.x0_file:
        raise CliError("--graph takes --ic K or --ic A:B (--x0-file is in-process only)")
    try:
        ros_environment()  # a bad ROS_DOMAIN_ID before any participant
    except ValueError as e:
        raise CliError(str(e)) from None
    starts = list(ic) if isinstance(ic, range) else [ic]
    spec = api.resolve(args.scenario, ic=starts[0], seed=args.seed, overrides=overrides)
    if isinstance(ic, range):
        x0s = scenarios.initial_states(args.scenario, ic.stop, args.seed)[ic.start:] \
            if args.scenario in scenarios.SCENARIOS else \
            np.stack([api.resolve(args.scenario, ic=k, seed=args.seed, overrides=overrides).problem.x0 for k in ic])
    else:
        x0s = [spec.problem.x0]
    ov = split_overrides(overrides)
    goal = ov.build.get("goal")
    mine = server_settings(args.scenario, ov.problem, spec.options)
    clients = {}
    try:
        names = _namespaces(args, args.scenario)
        for ns in names:
            clients[ns] = GraphClient(ns, server_timeout=args.graph_timeout)
        infos = {ns: c.wait_until_serving() for ns, c in clients.items()}
        for ns, info in infos.items():
            diff = settings_differences(mine, info["settings"])
            if diff:
                raise CliError(f"the server in {ns} ({info['host']}) solves another problem: " + "; ".join(diff))
        if len({i["settings_hash"] for i in infos.values()}) > 1:
            raise CliError("the graphs' settings differ: " + ", ".join(f"{ns} {i['settings_hash']}"
                                                                       for ns, i in infos.items()))
        limits = _goal_limits(spec, next(iter(infos.values())))
        goals = [next(iter(clients.values())).goal(x0, goal, max_iters=limits.get("max_iters", 0),
                                                   tol=limits.get("tol", 0.0)) for x0 in x0s]
        label = (lambda i: _progress(spec.name)) if len(x0s) == 1 else None
        answers = solve_all(clients, goals, spec.problem, on_event=lambda t: print(
            f"lca-ros: note: {t}", file=sys.stderr), on_feedback=label)
    except _NoGraph as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return EXIT_ERROR
    except FleetError as e:  # what was answered is printed (nothing computed is lost), then the rest named
        got = [(k, x0, a) for k, x0, a in zip(starts, x0s, e.answers) if a is not None and a.result is not None]
        if got:
            done = [api.summary(api.with_x0(spec, x0), a.result) for _, x0, a in got]
            if args.json:
                print(jsonsafe.dumps({"results": done, "starts": [k for k, _, _ in got]}))
            else:
                print_batch(done, [k for k, _, _ in got], "ic", sum(a.result.wall_time_s for _, _, a in got))
        missing = [k for k, a in zip(starts, e.answers) if a is None or a.result is None]
        print(f"lca-ros: error: {e}; starts not answered: {missing}", file=sys.stderr)
        return EXIT_ERROR
    except ClientError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    finally:
        for c in clients.values():
            c.close()
    bad = [(k, a) for k, a in zip(starts, answers) if a.result is None]
    for k, a in bad:
        detail = f": {a.detail}" if a.detail else ""
        print(f"lca-ros: error: start {k}: the goal was {a.status} ({a.stop_reason}{detail})", file=sys.stderr)
    if bad:
        return EXIT_ERROR
    verified = {a.verified for a in answers}
    note = "verified" if verified == {True} else "NOT verified: a wrong signature" if False in verified else \
        "unverified (no LCA_ROS_KEY_FILE)"
    hosts = sorted({f"{infos[ns]['action']} on {infos[ns]['host']}" for ns in infos})
    print(f"lca-ros: answered by {', '.join(hosts)} ({note})", file=sys.stderr)
    if False in verified:
        return EXIT_ERROR
    summaries = [api.summary(api.with_x0(spec, x0), a.result) for x0, a in zip(x0s, answers)]
    if not isinstance(ic, range):
        return emit_summary(summaries[0], args.json)
    if args.json:
        print(jsonsafe.dumps({"results": summaries}))
    else:
        print_batch(summaries, starts, "ic", sum(a.result.wall_time_s for a in answers))
    return EXIT_OK if all(s["converged"] for s in summaries) else EXIT_NOT_CONVERGED
