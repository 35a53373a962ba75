"""Results as they happened: every solve's ``stop_reason`` is its solver's own, and what a method
does not have is absent (None / JSON null / ``n/a``), never 0.

The iLQR baseline's result is built in one place (:func:`lca_ros.core.result.from_ilqr`) from
iLQR's own status, single and batched. (The graph's stop reason is its dual node's, on its last
``Dual``: ``tests/nodes/test_launch.py`` holds it to the in-process one, ``tests/nodes/test_serving.py``
a deadline's.)
"""

from __future__ import annotations

import dataclasses
import io
import json
from types import SimpleNamespace

import numpy as np
import pytest

from lca_ros import api
from lca_ros.api import jsonsafe
from lca_ros.core.tracker.ilqr import STATUS, solve_ilqr_baseline

ABSENT = ("admm_iterations", "primal_residual", "dual_residual", "rho")


def _ilqr(name: str, ic: int, iters: int | None = None):
    spec = api.resolve(name, ic=ic, seed=0)
    if iters is not None:
        spec = dataclasses.replace(spec, baseline_iters=iters)
    return spec, api.solve(spec, "ilqr")


@pytest.mark.parametrize("name,ic,iters,why", [
    ("unicycle", 0, None, "converged"),
    ("unicycle", 0, 2, "max_iters"),
])
def test_an_ilqr_solve_reports_its_own_status_and_no_admm_quantity(name, ic, iters, why):
    spec, res = _ilqr(name, ic, iters)
    own = solve_ilqr_baseline(spec.problem, max_iters=spec.baseline_iters)
    assert res.history["stop_reason"] == own.status == why
    s = api.summary(spec, res)
    assert s["stop_reason"] == why and s["converged"] == (why == "converged")
    assert all(s[k] is None for k in ABSENT), {k: s[k] for k in ABSENT}
    assert s["oracle_calls"] == own.iterations
    assert all(json.loads(jsonsafe.dumps(s))[k] is None for k in ABSENT)  # null in the JSON
    from lca_ros.cli.common import print_summary

    buf = io.StringIO()
    print_summary(s, file=buf)
    text = buf.getvalue()
    assert "ADMM iterations n/a" in text and "rho n/a" in text and "primal residual n/a" in text
    assert "dual residual n/a" in text and (why == "converged" or f"({why})" in text)


def test_no_decrease_is_reported_as_no_decrease_single_and_batched(monkeypatch):
    """An iLQR solve whose line search found no decrease is reported as ``no_decrease`` (not
    ``max_iters``), single and batched: the baseline's status goes through ``from_ilqr`` as is."""
    from lca_ros.core import admm, batch
    from lca_ros.core.tracker import ilqr

    def stuck(res):
        return dataclasses.replace(res, converged=False, status="no_decrease")

    real, real_batch = ilqr.solve_ilqr_baseline, ilqr.solve_ilqr_baseline_batch
    monkeypatch.setattr(admm, "solve_ilqr_baseline", lambda *a, **k: stuck(real(*a, **k)))
    monkeypatch.setattr(batch, "solve_ilqr_baseline_batch", lambda *a, **k: [stuck(r) for r in real_batch(*a, **k)])
    spec = api.resolve("unicycle", ic=0, seed=0)
    s = api.summary(spec, api.solve(spec, "ilqr"))
    assert s["stop_reason"] == "no_decrease" and not s["converged"]
    x0s = np.stack([api.resolve("unicycle", ic=i, seed=0).problem.x0 for i in range(2)])
    assert [r.history["stop_reason"] for r in api.solve_batch(spec, x0s, "ilqr")] == ["no_decrease"] * 2
    assert "no_decrease" in STATUS.values()


def test_batched_ilqr_says_what_each_single_solve_says():
    spec = dataclasses.replace(api.resolve("unicycle", ic=0, seed=0), baseline_iters=12)
    x0s = np.stack([api.resolve("unicycle", ic=i, seed=0).problem.x0 for i in range(4)])
    single = [api.solve(api.with_x0(spec, x0), "ilqr") for x0 in x0s]
    batched = api.solve_batch(spec, x0s, "ilqr")
    reasons = [r.history["stop_reason"] for r in single]
    assert reasons == [r.history["stop_reason"] for r in batched]
    assert set(reasons) <= set(STATUS.values())
    assert all(r.rho is None and r.primal_residual is None and r.dual_residual is None for r in single + batched)


def test_admm_results_keep_their_measured_quantities():
    spec = api.resolve("unicycle", ic=0, seed=0)
    s = api.summary(spec, api.solve(spec))
    assert s["stop_reason"] == "converged" and s["admm_iterations"] >= 1
    assert all(isinstance(s[k], float) and s[k] > 0 for k in ("primal_residual", "dual_residual", "rho"))


def _duals(primal, dual=None):
    dual = dual or [1.0] * len(primal)
    return [SimpleNamespace(primal_residual=p, dual_residual=d) for p, d in zip(primal, dual)]


