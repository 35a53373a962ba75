"""Every built-in scenario's closed loop, through the graph and in process: finite, and the same.

The graph's plant executes the solution the graph computed (the layered solve's) with
the same settings as :func:`lca_ros.api.closed_loop` runs in process, so the two closed loops are
the same run; a state that went NaN/Inf (the low-order quadrotor's did, before its free states had
a cost) would end both with ``stop_reason: non_finite``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lca_ros import api, scenarios
from lca_ros.api.launcher import launch

pytestmark = [pytest.mark.graph, pytest.mark.timeout(600)]


@pytest.mark.parametrize("name", sorted(scenarios.SCENARIOS))
def test_closed_loop_is_finite_and_the_same_through_the_graph(name):
    out = launch(name, verbose=False)
    graph = out["closed_loop"]
    spec = api.resolve(name, 0, 0, overrides={"fused": False})
    mine = api.closed_loop(spec, api.solve(spec))
    assert graph["stop_reason"] == mine["stop_reason"] == "finished", (graph, mine)
    assert np.isfinite(graph["terminal_error"]) and np.isfinite(mine["terminal_error"])
    assert graph["success"] == mine["success"]
    # equal but where a QP solver decides (the obstacle's planner warm-starts OSQP from its warm-up
    # in the node, from cold in process): to its tolerance
    assert graph["terminal_error"] == pytest.approx(mine["terminal_error"], rel=1e-6, abs=1e-7)
    assert graph["steps"] == mine["steps"] and graph["constraint_violations"] == mine["constraint_violations"]
