"""``lca-ros experiment``: a run of every study on its first 2 initial states (one ``all`` run,
shared by the tests), its files, the table against the JSON, every row's starts against the
committed result file docs/results.md is generated from, and the bad-name exit code."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lca_ros import scenarios
from lca_ros.cli import main as sim_main
from lca_ros.experiments import published, tables
from lca_ros.experiments import studies as experiments
from lca_ros.experiments.paper import VARIANT_SUFFIX

N_ICS = 2
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def all_result(tmp_path_factory):
    import contextlib
    import io

    out = tmp_path_factory.mktemp("experiments")
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = sim_main(["experiment", "all", "--ics", str(N_ICS), "--out", str(out), "--json", "--no-progress"])
    return code, out, buf.getvalue(), err.getvalue()


def test_all_exits_zero_and_prints_json(all_result):
    code, _out, stdout, stderr = all_result
    assert code == 0, stderr
    obj = json.loads(stdout.strip().splitlines()[-1])
    assert set(obj["experiments"]) == set(experiments.NAMES)
    for name, exp in obj["experiments"].items():
        labels = [r["method"] for r in exp["rows"]]
        assert labels == [row.label for row in experiments.EXPERIMENTS[name].rows]
        for r in exp["rows"]:
            assert r["n_ics"] == N_ICS
            for key in ("success_rate", "converged_rate", "oracle_calls_mean", "oracle_calls_std",
                        "wall_time_median_s"):
                assert key in r


@pytest.mark.parametrize("name", experiments.NAMES)
def test_files_written(all_result, name):
    _code, out, _stdout, _stderr = all_result
    d = out / name
    assert (d / "table.md").stat().st_size > 0
    res = json.loads((d / "results.json").read_text())
    assert res["complete"] and res["n_ics"] == N_ICS and not res["figure_errors"]
    for fname in experiments.EXPERIMENTS[name].figures:
        data = (d / fname).read_bytes()
        assert len(data) > 1000 and data[:8] == PNG_MAGIC, fname
    assert sorted(res["figures"]) == sorted(experiments.EXPERIMENTS[name].figures)


ROWS = [(name, row.label) for name, exp in experiments.EXPERIMENTS.items() for row in exp.rows]
COMMITTED = published.load(ROOT / published.RESULTS_FILE)
EXACT_ISA = published.same_isa_as_the_file()


@pytest.mark.parametrize("name,label", ROWS)
def test_the_first_starts_of_every_row_are_the_committed_ones(all_result, name, label):
    """The rows docs/results.md reports, regenerated on their first N_ICS starts (the `all` run
    above, shared with the other tests: no solve of its own) against the committed result file
    the page is generated from. On x86-64 AVX2 (the file's instruction set) every start exactly:
    success, converged, stop reason, oracle calls and ADMM iterations equal, the cost and the
    terminal error to 1e-6 (relative). Elsewhere one start of a row may differ in its outcome or
    counts, and a start that stopped at the iteration cap is not compared in cost and error (its
    iterate is no fixed point). Measured under XLA_FLAGS=--xla_cpu_max_isa=AVX (2026-12-22): every
    ADMM row the same; the authors' cart-pole iLQR start 0 converges in 93 iterations instead of
    83; cartpole-rk4 iLQR's start 1 ends its 200 iterations 0.75 % higher in cost. Wall times are
    not checked."""
    _code, out, _stdout, _stderr = all_result
    mine = json.loads((out / name / "results.json").read_text())["entries"][label]
    ref = COMMITTED["experiments"][name]["entries"][label][:N_ICS]
    assert len(mine) == len(ref) == N_ICS
    outcome, numbers = [], []
    for e, r in zip(mine, ref):
        assert e["error"] is None and r["error"] is None, (label, e["error"], r["error"])
        got = (e["success"], e["converged"], e["stop_reason"], e["oracle_calls"], e["admm_iterations"])
        want = (r["success"], r["converged"], r["stop_reason"], r["oracle_calls"], r["admm_iterations"])
        if got != want:
            outcome.append((e["ic"], got, want))
        elif EXACT_ISA or r["stop_reason"] != "max_iters":
            for key in ("cost", "terminal_error"):
                if e[key] != pytest.approx(r[key], rel=1e-6, abs=1e-9):
                    numbers.append((e["ic"], key, e[key], r[key]))
    assert len(outcome) <= (0 if EXACT_ISA else 1), (label, outcome)
    assert not numbers, (label, numbers)


@pytest.mark.parametrize("name", experiments.NAMES)
def test_json_numbers_are_the_table(all_result, name):
    _code, out, stdout, _stderr = all_result
    rows = json.loads((out / name / "results.json").read_text())["rows"]
    printed = json.loads(stdout.strip().splitlines()[-1])["experiments"][name]["rows"]
    assert printed == rows
    parsed = tables.parse_markdown((out / name / "table.md").read_text())
    assert [p["method"] for p in parsed] == [r["method"] for r in rows]
    for p, r in zip(parsed, rows):
        for key, v in p.items():
            if key == "method":
                continue
            assert (v is None) == (r[key] is None), key
            if v is not None:
                assert v == pytest.approx(r[key], rel=1e-9, abs=1e-12), (r["method"], key)
    # the combined table of `all` holds the same lines
    combined = tables.parse_markdown((out / "table.md").read_text())
    assert all(p in combined for p in parsed)


def test_same_initial_states_across_rows(all_result):
    _code, out, _stdout, _stderr = all_result
    for name, exp in experiments.EXPERIMENTS.items():
        res = json.loads((out / name / "results.json").read_text())
        x0s = np.array(res["x0s"])
        np.testing.assert_array_equal(x0s, scenarios.initial_states(exp.family, N_ICS, 0))
        for row in exp.rows:
            for e in res["entries"][row.label]:
                np.testing.assert_array_equal(e["x0"], x0s[e["ic"]])


def test_every_admm_row_has_its_paper_variant_row():
    from lca_ros.experiments.paper import paper_row

    for name, exp in experiments.EXPERIMENTS.items():
        rows = {row.label: row for row in exp.rows}
        for row in exp.rows:
            if row.method == "admm" and not row.label.endswith(VARIANT_SUFFIX):
                twin = rows[row.label + VARIANT_SUFFIX]
                assert twin.scenario == row.scenario and dict(twin.overrides) == {"variant": "paper"}
                assert paper_row(name, twin.label) == paper_row(name, row.label)


def test_family_draws_agree():
    for exp in experiments.EXPERIMENTS.values():
        experiments.check_initial_states(exp, 5, 3)


def test_failed_solve_is_recorded(monkeypatch, tmp_path):
    from lca_ros import api
    from lca_ros.core.planner import InfeasiblePlanError

    real = api.solve

    def flaky(spec, method="admm", **kw):
        if np.allclose(spec.problem.x0, scenarios.initial_states("linear2d", 1, 0)[0]) and spec.name == "linear2d":
            raise InfeasiblePlanError("no plan (test)")
        return real(spec, method, **kw)

    monkeypatch.setattr(api, "solve", flaky)
    res = experiments.run_experiment("linear", 1, 0, tmp_path, figures=False)
    e = res.runs["Ours (deterministic)"][0].entry
    assert not e["success"] and not e["converged"] and "no plan (test)" in e["error"]
    saved = json.loads((tmp_path / "results.json").read_text())
    rows = {r["method"]: r for r in saved["rows"]}
    assert rows["Ours (deterministic)"]["n_errors"] == 1 and rows["Ours (deterministic)"]["success_rate"] == 0.0
    assert rows["Ours (noise)"]["success_rate"] == 1.0  # the other row still ran


def test_unknown_experiment_exit_2(capsys):
    assert sim_main(["experiment", "nonsense", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nonsense" in err


def test_batched_rows_give_the_entries_of_one_by_one_solves(tmp_path):
    """The rows on the batched path (ADMM on the fused loop) give the same entries as
    solving their starts one by one (``--no-batch``); the timing says which rows batched."""
    b = experiments.run_experiment("unicycle", 3, 0, tmp_path / "b", figures=False, batch=True)
    s = experiments.run_experiment("unicycle", 3, 0, tmp_path / "s", figures=False, batch=False)
    for row in experiments.EXPERIMENTS["unicycle"].rows:
        assert b.row_times[row.label]["batched"] == (row.method == "admm") and not s.row_times[row.label]["batched"]
        for x, y in zip(b.runs[row.label], s.runs[row.label]):
            for key in ("converged", "success", "oracle_calls", "admm_iterations"):
                assert x.entry[key] == y.entry[key], (row.label, key)
            assert x.entry["cost"] == pytest.approx(y.entry["cost"], rel=1e-9)
    saved = json.loads((tmp_path / "b" / "results.json").read_text())
    assert set(saved["row_times"]) == {row.label for row in experiments.EXPERIMENTS["unicycle"].rows}
    lin = experiments.run_experiment("linear", 2, 0, tmp_path / "l", figures=False, batch=True)
    assert not any(t["batched"] for t in lin.row_times.values())  # the LQR tracker stays layered


def test_the_result_file_is_collected_from_a_run_and_reads_back(all_result, tmp_path):
    """What ``lca-ros docs results --from DIR`` keeps of a run: every row's statistics and each
    start's outcome, written and read back unchanged; the page's block renders from it."""
    _code, out, _stdout, _stderr = all_result
    obj = published.collect(out)
    assert obj["command"] == f"lca-ros experiment all --ics {N_ICS} --seed 0"
    published.save(obj, tmp_path / "r.json")
    back = published.load(tmp_path / "r.json")
    assert back["experiments"] == obj["experiments"]
    for name in experiments.NAMES:
        res = json.loads((out / name / "results.json").read_text())
        assert back["experiments"][name]["rows"] == res["rows"]
        for label, entries in res["entries"].items():
            assert back["experiments"][name]["entries"][label] == [
                {k: e.get(k) for k in published.ENTRY_KEYS} for e in entries]
    assert "| Ours (rk4) |" in published.page_block(back)


def test_the_start_up_row_times_whole_commands_and_a_failed_one_gives_no_figure():
    """``lca-ros bench``'s start-up rows time whole ``lca-ros`` processes; a command that exits other
    than it should (a refusal 2, anything else 0) raises, naming it, instead of being timed."""
    from lca_ros.experiments.bench import bench_startup

    t = bench_startup(1, {"refusal": ("solve", "nope")})
    assert set(t) == {"refusal"} and t["refusal"] > 0
    with pytest.raises(RuntimeError, match=r"lca-ros solve nope exited 2"):
        bench_startup(1, {"solve nope": ("solve", "nope")})
