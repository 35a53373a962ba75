"""The one check that two runs of the graph (or the graph and the layered in-process loop) gave
the same answer: used by the launch, two-host and loss tests."""

from __future__ import annotations

import numpy as np
import pytest


def assert_same_answer(got: dict, ref: dict, closed_loop: bool = False) -> None:
    """Same convergence, iterations and oracle calls; ``x``, ``u``, ``r`` within 1e-9; rho and the
    primal residual equal; with ``closed_loop``, the same closed loop (steps, errors, violation)."""
    assert got["converged"] == ref["converged"]
    assert got["admm_iterations"] == ref["admm_iterations"]
    assert got["oracle_calls"] == ref["oracle_calls"]
    for key in ("x", "u", "r"):
        np.testing.assert_allclose(got[key], ref[key], atol=1e-9, rtol=0)
    assert got["rho"] == pytest.approx(ref["rho"], rel=1e-12)
    assert got["primal_residual"] == pytest.approx(ref["primal_residual"], rel=1e-6, abs=1e-12)
    if closed_loop:
        cl, want = got["closed_loop"], ref["closed_loop"]
        assert cl["steps"] == want["steps"]
        for key in ("terminal_error", "rms_tracking_error", "max_violation"):
            assert cl[key] == pytest.approx(want[key], abs=1e-9), key
