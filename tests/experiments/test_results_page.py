"""docs/results.md's tables are its committed result file's (no solve): the page's generated block is
what ``lca-ros docs results`` prints from ``docs/paper_results.json``, every row of the
studies is in that file from the starts the page names, and each row's numbers are those of the
file's own per-start outcomes. (tests/experiments/test_experiments.py holds the file's first starts
to a fresh solve; tests/core/test_success_rates.py its success rates over all 20 starts.)"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from lca_ros.cli import main as sim_main
from lca_ros.experiments import published
from lca_ros.experiments import studies as experiments
from lca_ros.experiments.paper import paper_row

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "results.md"
DATA = published.load(ROOT / published.RESULTS_FILE)


def test_the_page_is_generated_from_the_committed_result_file():
    block = published.block_of(PAGE.read_text())
    assert block is not None, "docs/results.md has no generated results block"
    assert block == published.page_block(DATA), "docs/results.md is stale: run `lca-ros docs results --from results`"


def test_lca_ros_docs_results_checks_the_page(capsys):
    assert sim_main(["docs", "results", "--check", str(PAGE)]) == 0
    assert sim_main(["docs", "results"]) == 0
    assert capsys.readouterr().out.strip() == published.page_block(DATA)


def test_a_stale_page_is_refused(tmp_path, capsys):
    stale = tmp_path / "results.md"
    stale.write_text(PAGE.read_text().replace("| Ours | ", "| Ours | 1", 1))
    assert sim_main(["docs", "results", "--check", str(stale)]) == 1
    assert "not what `lca-ros docs results` prints" in capsys.readouterr().err


def test_every_row_of_the_studies_is_in_the_file_from_20_starts_seed_0():
    assert list(DATA["experiments"]) == list(experiments.NAMES)
    for name, exp in experiments.EXPERIMENTS.items():
        e = DATA["experiments"][name]
        assert (e["n_ics"], e["seed"]) == (20, 0), name
        assert [r["method"] for r in e["rows"]] == [row.label for row in exp.rows], name
        for row in exp.rows:
            entries = e["entries"][row.label]
            assert [x["ic"] for x in entries] == list(range(20)), row.label
            assert all(x["error"] is None for x in entries), row.label


@pytest.mark.parametrize("name", experiments.NAMES)
def test_each_row_is_its_per_start_outcomes(name):
    """Success and converged rates, oracle calls (mean, std) and mean terminal error of each row
    are recomputed from the file's per-start entries; the paper's column is the paper's."""
    recomputed = published.row_stats_of(DATA, name)
    for row, mine in zip(DATA["experiments"][name]["rows"], recomputed):
        for key in ("method", "n_ics", "n_errors", "success_rate", "converged_rate", "oracle_calls_mean",
                    "oracle_calls_std", "terminal_error_mean", "paper"):
            assert row[key] == mine[key], (name, row["method"], key)
        p = paper_row(name, row["method"])
        assert (row["paper"] is None) == (p is None)


def _entries(name: str, label: str) -> list[dict]:
    return DATA["experiments"][name]["entries"][label]


def _count(name: str, label: str, **where) -> int:
    return sum(all(e[k] == v for k, v in where.items()) for e in _entries(name, label))


def test_the_prose_figures_are_the_files():
    """Counts the page's prose states, against the file (a changed result fails here until the
    prose says what the file says)."""
    text = " ".join(PAGE.read_text().split())
    claims = {
        "Cart-pole success 15 %, not 100 %": _count("cartpole", "Ours", success=True) == 3,
        "ours from 3": _count("cartpole", "Ours", success=True) == 3,
        "(the paper's variant from none": _count("cartpole", "Ours, paper's ADMM", success=True) == 0,
        "ADMM swings up from 20 of 20 starts": _count("cartpole", "Ours (rk4)", success=True) == 20,
        "iLQR from 19": _count("cartpole", "iLQR (rk4)", success=True) == 19,
        "**Low order + corridor + speed: 100 % success, 55 % converged** (paper's variant: 50 %)":
            _count("unicycle", "Ours (low order, corr., vel constr)", success=True) == 20
            and _count("unicycle", "Ours (low order, corr., vel constr)", converged=True) == 11
            and _count("unicycle", "Ours (low order, corr., vel constr), paper's ADMM", converged=True) == 10,
        "its 9 starts that cannot reach the corridor end `stalled`":
            _count("unicycle", "Ours (low order, corr., vel constr)", stop_reason="stalled") == 9,
        "**Obstacle: 100 % converged** (paper's variant 95 %), 100 % success":
            _count("obstacle", "Ours (obstacle)", converged=True) == 20
            and _count("obstacle", "Ours (obstacle), paper's ADMM", converged=True) == 19
            and _count("obstacle", "Ours (obstacle)", success=True) == 20,
    }
    corridor = sorted(e["oracle_calls"] for e in _entries("unicycle", "Ours (corridor)"))
    low_corr = sorted(e["oracle_calls"] for e in _entries("unicycle", "Ours (low order corr.)"))
    speed = [e["oracle_calls"] for e in _entries("unicycle", "Ours (low order, corr., vel constr)")
             if e["converged"]]
    claims.update({
        "(corridor: 18 starts take 24-75 calls, one 146, one 606;":
            (corridor[0], corridor[17], corridor[18:]) == (24, 75, [146, 606]),
        "low order + corridor: 18 take 21-75, one 137, one 574)":
            (low_corr[0], low_corr[17], low_corr[18:]) == (21, 75, [137, 574]),
        "the 11 feasible starts converge in 93-192": (len(speed), min(speed), max(speed)) == (11, 93, 192),
    })
    for phrase, holds in claims.items():
        assert phrase in text, f"docs/results.md no longer says {phrase!r}: update this test with it"
        assert holds, f"docs/results.md says {phrase!r}; {published.RESULTS_FILE} says otherwise"
    m = re.search(r"hitting its 200-iteration cap on (\d+)", text)
    assert m and int(m.group(1)) == _count("cartpole", "iLQR (rk4)", stop_reason="max_iters"), m
