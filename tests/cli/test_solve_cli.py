"""The command line as a user runs it: output, JSON fields, exit codes, error messages."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def lca(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "lca_ros", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def test_scenarios_lists_every_built_in_name():
    from lca_ros.scenarios import SCENARIOS

    out = lca("scenarios")
    assert out.returncode == 0
    names = [line.split()[0] for line in out.stdout.splitlines()]
    assert names == list(SCENARIOS)


def test_solve_json_has_the_documented_fields_and_consistent_values():
    out = lca("solve", "unicycle", "--ic", "1", "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    for key in ("scenario", "method", "converged", "admm_iterations", "oracle_calls", "primal_residual",
                "dual_residual", "rho", "cost", "terminal_error", "success", "wall_time_s", "x", "u", "r"):
        assert key in s
    x, u = np.array(s["x"]), np.array(s["u"])
    assert x.shape == (21, 3) and u.shape == (20, 2) and np.array(s["r"]).shape == (21, 3)
    assert s["converged"] and s["primal_residual"] <= 1e-2 and s["dual_residual"] <= 1e-2
    assert s["success"] == (s["terminal_error"] <= 0.5)
    from lca_ros import scenarios

    np.testing.assert_allclose(x[0], scenarios.initial_state("unicycle", 1, 0))


def test_ilqr_method_gives_the_same_output_shape():
    out = lca("solve", "unicycle", "--method", "ilqr", "--json")
    s = json.loads(out.stdout)
    assert s["method"] == "ilqr" and s["admm_iterations"] is None and s["oracle_calls"] >= 1
    assert s["primal_residual"] is None and s["dual_residual"] is None and s["rho"] is None  # iLQR has none
    assert s["stop_reason"] in ("converged", "max_iters", "no_decrease")
    assert out.returncode in (0, 3)


def test_not_converged_exits_3_and_still_prints_json():
    out = lca("solve", "unicycle", "--set", "max_iters=2", "--json")
    assert out.returncode == 3
    s = json.loads(out.stdout)
    assert not s["converged"] and s["admm_iterations"] == 2


@pytest.mark.parametrize("args, message", [
    (["solve", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
    (["solve", "unicycle", "--set", "banana=1"], "unknown parameter(s) ['banana']"),
    (["solve", "unicycle", "--set", "x0=[1, 2]"], "x0 has shape (2,), expected (3,)"),
    (["solve", "unicycle", "--set", "rho=-1"], "rho must be positive"),
    (["solve", "unicycle", "--set", "novalue"], "--set expects KEY=VALUE"),
    (["solve", "unicycle", "--set", "cost_form=weird"], "unknown cost_form 'weird'"),
    (["solve", "nosuchmodule:make"], "cannot load the problem factory"),
])
def test_bad_input_exits_2_with_one_line(args, message):
    out = lca(*args)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]


def test_malformed_and_unknown_yaml_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: unicycle\nhorizon: [1, 2\n")
    out = lca("solve", str(bad))
    assert out.returncode == 2 and "malformed YAML" in out.stderr
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("scenario: unicycle\nhorizn: 30\n")
    out = lca("solve", str(unknown))
    assert out.returncode == 2 and "unknown key(s) ['horizn']" in out.stderr


def test_infeasible_planning_problem_exits_2_naming_the_constraint(tmp_path):
    f = tmp_path / "infeasible.yaml"
    f.write_text("scenario: unicycle-loworder\nconstraints:\n  bounds:\n"
                 "    - {name: impossible band, axis: 0, lower: 2.0, upper: 1.0, steps: [3, 3]}\n")
    out = lca("solve", str(f))
    assert out.returncode == 2
    assert "infeasible" in out.stderr and "impossible band" in out.stderr


def test_yaml_and_python_user_problems_solve():
    out = lca("solve", "examples/unicycle_lane.yaml", "--json")
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert len(s["x"]) == 31 and s["success"]
    assert max(v for v in s["constraint_violation"].values()) <= 1e-6
    out = lca("solve", "examples.pendulum:make_problem", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["success"]


def test_python_module_entry_point_equals_console_script():
    import shutil

    exe = shutil.which("lca-ros", path=str(Path(sys.executable).parent))
    assert exe is not None
    out = subprocess.run([exe, "scenarios"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "unicycle" in out.stdout


# ---- batches: --ic A:B and --x0-file -------------------------------------------------------
def test_ic_range_json_is_one_result_per_start_equal_to_single_solves():
    from lca_ros import api

    out = lca("solve", "unicycle", "--ic", "0:5", "--json")
    assert out.returncode == 0, out.stderr
    results = json.loads(out.stdout)["results"]
    assert len(results) == 5
    for ic, r in enumerate(results):
        spec = api.resolve("unicycle", ic=ic)
        s = api.summary(spec, api.solve(spec))
        assert set(r) == set(s)
        for key in ("scenario", "method", "converged", "stop_reason", "admm_iterations", "oracle_calls", "success",
                    "x0"):
            assert r[key] == s[key], key
        for key in ("x", "u", "r"):
            np.testing.assert_allclose(r[key], s[key], atol=1e-9, rtol=0)
        assert r["cost"] == pytest.approx(s["cost"], rel=1e-9)


def test_ic_range_that_does_not_converge_exits_3_with_every_result():
    out = lca("solve", "unicycle", "--ic", "2:5", "--set", "max_iters=2", "--json")
    assert out.returncode == 3
    results = json.loads(out.stdout)["results"]
    assert len(results) == 3 and not any(r["converged"] for r in results)
    assert all(r["admm_iterations"] == 2 for r in results)


def test_ic_range_of_the_ilqr_baseline_and_readable_output():
    out = lca("solve", "unicycle", "--ic", "1:3", "--method", "ilqr")
    assert out.returncode in (0, 3), out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0].startswith("unicycle [ilqr]: 2 starts") and len(lines) == 4


def test_x0_file_csv_and_npy_solve_each_row(tmp_path):
    starts = np.array([[0.0, 0.0, 0.0], [0.5, -0.5, 0.3]])
    csv, npy = tmp_path / "starts.csv", tmp_path / "starts.npy"
    np.savetxt(csv, starts, delimiter=",")
    np.save(npy, starts)
    for f in (csv, npy):
        out = lca("solve", "unicycle", "--x0-file", str(f), "--json")
        assert out.returncode == 0, out.stderr
        results = json.loads(out.stdout)["results"]
        np.testing.assert_allclose([r["x0"] for r in results], starts)
        np.testing.assert_allclose([r["x"][0] for r in results], starts)


def test_a_layered_scenario_batches_sequentially_and_says_so_once():
    out = lca("solve", "linear2d", "--ic", "0:3", "--json")
    assert out.returncode == 0, out.stderr
    assert len(json.loads(out.stdout)["results"]) == 3
    notes = [line for line in out.stderr.splitlines() if "one by one" in line]
    assert len(notes) == 1 and "LQR" in notes[0]


@pytest.mark.parametrize("ic, message", [
    ("5:5", "--ic 5:5: the range is empty"),
    ("5:2", "--ic 5:2: the range is reversed"),
    ("a:3", "--ic expects K or A:B"),
    ("-2:3", "must start at 0 or later"),
])
def test_bad_ic_range_exits_2_with_one_line(ic, message):
    out = lca("solve", "unicycle", f"--ic={ic}", "--json")
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and out.stdout == ""


@pytest.mark.parametrize("content, suffix, message", [
    (np.zeros((3, 2)), ".npy", "starts have shape (3, 2), expected (B, 3): the unicycle state is 3-D"),
    (np.zeros((2, 4)), ".csv", "starts have shape (2, 4), expected (B, 3)"),
    ("1,2,3\n4,5\n", ".csv", "cannot read the starts"),
    (None, ".npy", "cannot read the starts"),
    ("1,2,3\n", ".txt", "expected a .npy or .csv file"),
])
def test_bad_starts_file_exits_2_with_one_line(tmp_path, content, suffix, message):
    f = tmp_path / f"starts{suffix}"
    if isinstance(content, np.ndarray):
        np.save(f, content) if suffix == ".npy" else np.savetxt(f, content, delimiter=",")
    elif content is not None:
        f.write_text(content)
    out = lca("solve", "unicycle", "--x0-file", str(f))
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
