"""Batched solves (many initial states in one compiled call) against single solves, start by start."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

from lca_ros import api, scenarios
from lca_ros.core.admm import solve_admm, solve_ilqr
from lca_ros.core.batch import solve_admm_batch, solve_ilqr_batch


def _singles(name, x0s, method="admm"):
    sc = scenarios.get(name)
    out = []
    for x0 in x0s:
        p = sc.build(x0=x0)
        out.append(solve_admm(p, sc.options) if method == "admm" else solve_ilqr(p, sc.baseline_iters))
    return out


@pytest.mark.parametrize("name, count", [("unicycle", 6), ("quadrotor", 3)])
def test_batch_equals_single_solves_per_start(name, count):
    """Each start of a batch stops at its own convergence: the same iterations and states as its
    single solve (the masked loop body is a no-op once a start has stopped)."""
    sc = scenarios.get(name)
    x0s = scenarios.initial_states(name, count, 0)
    batch = solve_admm_batch(sc.build(x0=x0s[0]), sc.options, x0s)
    single = _singles(name, x0s)
    assert len({b.iterations for b in batch}) > 1  # the starts stop at different iterations
    for b, s, x0 in zip(batch, single, x0s):
        assert b.iterations == s.iterations and b.oracle_calls == s.oracle_calls
        assert b.converged == s.converged and b.history["stop_reason"] == s.history["stop_reason"]
        np.testing.assert_allclose(b.x[0], x0, atol=0)
        np.testing.assert_allclose(b.x, s.x, atol=1e-9, rtol=0)
        np.testing.assert_allclose(b.u, s.u, atol=1e-9, rtol=0)
        np.testing.assert_allclose(b.history["primal_residual"], s.history["primal_residual"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name, strict_flags", [("cartpole", True), ("quadrotor-loworder", False)])
def test_batch_on_problems_that_amplify_rounding_keeps_flags_and_cost(name, strict_flags):
    """The authors' cart-pole and the low-order quadrotor amplify rounding (README): per start the
    same converged and success flags, and the cost within 1 % wherever rounding does not decide
    it, i.e. where the single fused solve and the single layered solve (the project's two
    references, which differ only in rounding) agree to 1 % themselves. (Elsewhere the three end
    iterations apart: cart-pole start 0 by 3 %, the low-order quadrotor by up to 2x.) On the
    low-order quadrotor the flags too are compared only there: with over-relaxation and the
    spectral rule (the defaults since issue 11) its iterates part from iteration 2 on (relative
    1e-11 -> 1e-5 in one iteration, batch vs single as much as single vs layered), and start 3
    of this draw ends converged at a point that misses the goal in the batch while both single
    solves reach it, 266 and 666 iterations apart themselves."""
    from dataclasses import replace

    sc = scenarios.get(name)
    x0s = scenarios.initial_states(name, 4, 0)
    spec = api.resolve(name, ic=0)
    decided = 0
    for b, s, x0 in zip(api.solve_batch(spec, x0s), _singles(name, x0s), x0s):
        p = sc.build(x0=x0)
        sb, ss = api.summary(api.with_x0(spec, x0), b), api.summary(api.with_x0(spec, x0), s)
        layered = solve_admm(p, replace(sc.options, fused=False))
        cost, ref = p.cost(b.x, b.u), p.cost(s.x, s.u)
        rounding_decides = abs(p.cost(layered.x, layered.u) - ref) > 0.01 * abs(ref)
        if strict_flags or not rounding_decides:
            assert sb["converged"] == ss["converged"] and sb["success"] == ss["success"]
        if not rounding_decides:
            decided += 1
            assert abs(cost - ref) <= 0.01 * abs(ref)
    assert decided >= (2 if name == "cartpole" else 0)


def test_ilqr_baseline_batches_the_same_way():
    x0s = scenarios.initial_states("unicycle", 4, 0)
    sc = scenarios.get("unicycle")
    batch = solve_ilqr_batch(sc.build(x0=x0s[0]), x0s, sc.baseline_iters)
    for b, s in zip(batch, _singles("unicycle", x0s, "ilqr")):
        assert b.method == "ilqr" and b.iterations == s.iterations and b.converged == s.converged
        np.testing.assert_allclose(b.x, s.x, atol=1e-9, rtol=0)
        assert b.history["cost"][0] == pytest.approx(s.history["cost"][0], rel=1e-9)


def test_batched_corridor_and_speed_limit_hold_their_constraints():
    """The clipped closed forms in the batched loop: every start's plan satisfies the corridor and
    |v| <= 7, and equals its single (and layered) solve; a start that cannot reach the corridor
    stalls, as one by one."""
    name = "unicycle-loworder-corridor-speed"
    sc = scenarios.get(name)
    x0s = scenarios.initial_states(name, 5, 0)
    p0 = sc.build(x0=x0s[0])
    batch = solve_admm_batch(p0, sc.options, x0s)
    reasons = set()
    for b, s, x0 in zip(batch, _singles(name, x0s), x0s):
        p = sc.build(x0=x0)
        assert b.iterations == s.iterations and b.history["stop_reason"] == s.history["stop_reason"]
        np.testing.assert_allclose(b.x, s.x, atol=1e-9, rtol=0)
        assert b.a is not None and b.w is not None
        viol = p.constraint_violation(b.r, b.a)
        assert set(viol) == {"corridor x in [0, 1]", "corridor y in [1.5, 2.5]", "speed limit |v| <= 7"}
        assert max(viol.values()) <= 1e-9
        reasons.add(b.history["stop_reason"])
    assert reasons == {"converged", "stalled"}  # starts 3 and 4 cannot reach the corridor at step 1


def test_layered_problems_are_solved_one_by_one_and_say_so_once():
    spec = api.resolve("linear2d", ic=0)
    x0s = np.array([[0.0, 0.0], [0.5, -0.5], [1.0, 1.0]])
    notes = []
    out = api.solve_batch(spec, x0s, note=notes.append)
    assert len(notes) == 1 and "one by one" in notes[0] and "LQR" in notes[0]
    for x0, b in zip(x0s, out):
        s = api.solve(api.with_x0(spec, x0))
        assert b.iterations == s.iterations
        np.testing.assert_allclose(b.x, s.x, atol=1e-12)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        api.solve_batch(spec, x0s[:2])
    assert len(w) == 1


@pytest.mark.parametrize("x0s, message", [
    (np.zeros((2, 4)), "expected (B, 3)"),
    (np.zeros((0, 3)), "expected (B, 3)"),
    (np.zeros((2, 3, 1)), "expected (B, 3)"),
    (np.array([[0.0, np.nan, 0.0]]), "finite"),
])
def test_bad_starts_are_input_errors(x0s, message):
    with pytest.raises(api.InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        api.solve_batch(api.resolve("unicycle"), x0s)


def test_the_batched_solve_imports_only_the_core():
    """Nothing outside lca_ros.core (and JAX/NumPy) on the batched path: no cvxpy, no middleware,
    so it runs wherever JAX does (a GPU machine without ROS included)."""
    code = r"""
import sys
import numpy as np
from lca_ros.core.batch import solve_admm_batch, solve_ilqr_batch
from lca_ros.core.admm import ADMMOptions
from lca_ros.core.problem import InputBox, Problem, AffineConstraint
from lca_ros.core.fused import eligible
import jax.numpy as jnp

def f(x, u, t):
    return x + 0.1 * jnp.stack([u[0] * jnp.cos(x[2]), u[0] * jnp.sin(x[2]), u[1]])

N = 10
Q = np.concatenate([np.tile(0.1 * np.eye(2), (N, 1, 1)), 1000 * np.eye(2)[None]])
band = AffineConstraint(G=np.array([[0.0, 1.0], [0.0, -1.0]]), h=np.array([2.5, 1.0]), steps=tuple(range(1, N + 1)))
p = Problem(name="toy", dynamics=f, x0=np.zeros(3), horizon=N, m=2, C=np.eye(3)[:2], Q=Q,
            goal_ref=np.tile([3.0, 2.0], (N + 1, 1)), R=0.01 * np.eye(2), u_ref=np.zeros(2), goal=np.array([3.0, 2.0]),
            goal_index=(0, 1), state_constraints=(band,),
            input_box=InputBox(lower=np.array([-7.0, -np.inf]), upper=np.array([7.0, np.inf])))
assert eligible(p)
out = solve_admm_batch(p, ADMMOptions(), np.random.default_rng(0).standard_normal((3, 3)))
assert len(out) == 3 and all(r.converged for r in out), [r.history["stop_reason"] for r in out]
assert len(solve_ilqr_batch(p, np.zeros((2, 3)), 20)) == 2
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("cvxpy", "cyclonedds", "rclpy", "scipy_sparse_never")
             or (m.startswith("lca_ros") and not (m in ("lca_ros", "lca_ros._jax") or m.startswith("lca_ros.core"))))
print("BAD", bad)
assert not bad, bad
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
