"""The same answer on every CPU: the fused, layered and batched solves of the problems that used to
amplify rounding (the low-order quadrotor, the authors' cart-pole) end at the same point for every
start, whatever instruction set XLA generates code for (``XLA_FLAGS=--xla_cpu_max_isa``) and NumPy
dispatches to (``NPY_DISABLE_CPU_FEATURES``).

Each instruction set is its own process (the flags are read when XLA starts); two of them run here,
SSE4.2 and AVX2 (a machine with AVX-512 runs AVX2 and below alike). docs/method.md has the spreads
over all paths and AVX, AVX2, SSE4.2 on 20 starts.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
ISAS = {"SSE4_2": {"NPY_DISABLE_CPU_FEATURES": "X86_V3"}, "AVX2": {}}
SCENARIOS = ("quadrotor-loworder", "cartpole")
STARTS = 6

CODE = r"""
import json, sys
import numpy as np
from lca_ros import api, scenarios
out = {}
for name in sys.argv[1].split(","):
    x0s = scenarios.initial_states(name, int(sys.argv[2]), 0)
    rows = {}
    for mode, extra in (("fused", {}), ("layered", {"fused": False})):
        spec = api.resolve(name, 0, 0, overrides=extra)
        rows[mode] = [api.solve(api.with_x0(spec, x0)) for x0 in x0s]
    spec = api.resolve(name, 0, 0)
    rows["batched"] = api.solve_batch(spec, x0s)
    out[name] = {mode: [[r.iterations, r.history["stop_reason"], api.with_x0(spec, x0).problem.cost(r.x, r.u),
                         np.asarray(r.x).ravel().tolist()] for x0, r in zip(x0s, rs)] for mode, rs in rows.items()}
print(json.dumps(out))
"""


def _start(isa: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": f"--xla_cpu_max_isa={isa}", **ISAS[isa],
           # a compile cache of its own: the cache key does not hold every flag
           "LCA_ROS_JAX_CACHE": ""}
    return subprocess.Popen([sys.executable, "-c", CODE, ",".join(SCENARIOS), str(STARTS)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)


def _answers(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=1200)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def answers() -> dict:
    """Each instruction set's answers, the processes run at once (each compiles on one core)."""
    procs = {isa: _start(isa) for isa in ISAS}
    try:
        return {isa: _answers(proc) for isa, proc in procs.items()}
    finally:  # (one that failed leaves no other running)
        for proc in procs.values():
            proc.kill()


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_path_and_instruction_set_ends_at_the_same_point(answers, name):
    variants = [(isa, mode, rows) for isa, d in answers.items() for mode, rows in d[name].items()]
    for i in range(STARTS):
        ref_isa, ref_mode, ref = variants[0][0], variants[0][1], variants[0][2][i]
        for isa, mode, rows in variants[1:]:
            it, stop, cost, x = rows[i]
            where = f"{name} start {i}: {isa}/{mode} against {ref_isa}/{ref_mode}"
            assert stop == ref[1], where
            assert cost == pytest.approx(ref[2], rel=1e-6), where
            np.testing.assert_allclose(x, ref[3], rtol=1e-6, atol=1e-6, err_msg=where)
