"""``lca-ros solve SCENARIO --graph [NS]``: the starts as goals to a serving graph (:mod:`lca_ros.client`).

It prints what the in-process ``solve`` prints (the same format and JSON fields; the values those of
``--set fused=false``, the graph's layered loop), a progress line from the feedback on stderr, and
whether the answer's signature verified. ``--set tol=`` / ``max_iters=`` travel with each goal;
any other setting that differs from the server's (its ``server_info``) is bad input (exit 2, naming
them). No server within ``--graph-timeout``: exit 1; a server lost mid-goal: exit 1, naming it.
"""

from __future__ import annotations

import sys
import time

from ..api import jsonsafe
from .common import EXIT_ERROR, EXIT_NOT_CONVERGED, EXIT_OK, CliError, emit_summary, print_batch

__all__ = ["solve_on_graph"]

#: Goals a client keeps in flight to one server (its queue takes 8 behind the executing one).
IN_FLIGHT = 4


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


def solve_on_graph(args, ic, overrides: dict) -> int:
    """``--graph``: every start of ``--ic`` (one, or ``A:B``) as a goal; exit 0 when all converged."""
    import numpy as np  # noqa: PLC0415  (a command loads what it runs)

    from .. import api, scenarios  # noqa: PLC0415  (a command loads what it runs)
    from ..api.spec import server_settings, settings_differences, split_overrides  # noqa: PLC0415  (as above)
    from ..client import ClientError, GraphClient  # noqa: PLC0415  (rclpy only for --graph)
    from ..graph.env import ros_environment  # noqa: PLC0415  (the loopback rule)

    if args.method != "admm":
        raise CliError("--graph solves with the graph's ADMM layers; --method ilqr is in-process only")
    if args.x0_file:
        raise CliError("--graph takes --ic K or --ic A:B (--x0-file is in-process only)")
    starts = list(ic) if isinstance(ic, range) else [ic]
    spec = api.resolve(args.scenario, ic=starts[0], seed=args.seed, overrides=overrides)
    if isinstance(ic, range):
        x0s = scenarios.initial_states(args.scenario, ic.stop, args.seed)[ic.start:] \
            if args.scenario in scenarios.SCENARIOS else \
            np.stack([api.resolve(args.scenario, ic=k, seed=args.seed, overrides=overrides).problem.x0 for k in ic])
    else:
        x0s = [spec.problem.x0]
    try:
        ros_environment()  # a bad ROS_DOMAIN_ID before any participant
    except ValueError as e:
        raise CliError(str(e)) from None
    ov = split_overrides(overrides)
    goal = ov.build.get("goal")
    ns = args.graph
    try:
        with GraphClient(ns, server_timeout=args.graph_timeout) as client:
            info = client.wait_until_serving()
            diff = settings_differences(server_settings(args.scenario, ov.problem, spec.options), info["settings"])
            if diff:
                raise CliError(f"the server in {ns} ({info['host']}) solves another problem: " + "; ".join(diff))
            limits = _goal_limits(spec, info)
            answers = _run(client, spec, x0s, goal, limits, starts)
    except ClientError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    bad = [(k, a) for k, a in zip(starts, answers) if a.result is None]
    for k, a in bad:
        detail = f": {a.detail}" if a.detail else ""
        print(f"lca-ros: error: start {k}: the goal was {a.status} ({a.stop_reason}{detail})", file=sys.stderr)
    if bad:
        return EXIT_ERROR
    verified = {a.verified for a in answers}
    note = "verified" if verified == {True} else "NOT verified: a wrong signature" if False in verified else \
        "unverified (no LCA_ROS_KEY_FILE)"
    print(f"lca-ros: answered by {info['action']} on {info['host']} ({note})", file=sys.stderr)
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


def _run(client, spec, x0s, goal, limits: dict, labels) -> list:
    """Every start as a goal, :data:`IN_FLIGHT` at a time; the answers in start order."""
    answers: list = [None] * len(x0s)
    pending: dict = {}
    nxt = 0
    while nxt < len(x0s) or pending:
        while nxt < len(x0s) and len(pending) < IN_FLIGHT:
            g = client.goal(x0s[nxt], goal, max_iters=limits.get("max_iters", 0), tol=limits.get("tol", 0.0))
            label = f"start {labels[nxt]}" if len(x0s) > 1 else spec.name
            pending[nxt] = client.send(g, on_feedback=_progress(label)).get_result_async()
            nxt += 1
        done = [i for i, f in pending.items() if f.done()]
        for i in done:
            f = pending.pop(i)
            answers[i] = client.answer(f.result().status, f.result().result, spec.problem)
        if not done:
            client.check_server("while its goals were under way")
            client.spin()
    return answers
