"""Rows of an experiment as numbers (JSON) and as the paper's Markdown table.

The JSON numbers are rounded to exactly what the table shows, so the table parsed back
(:func:`parse_markdown`) gives the JSON numbers again:

* rates in ``[0, 1]`` with 4 decimals, shown as percent with up to 2 decimals;
* oracle calls (the paper's "No. of iterations") mean ± population std, 1 decimal;
* median wall time in seconds with 5 decimals, shown in ms with 2 decimals;
* mean terminal error (of the executed rollout) with 4 decimals.

An entry whose solve raised counts as failed and unconverged; it has no oracle calls, wall
time or terminal error, so it is left out of those statistics (``n_errors`` counts them).
"""

from __future__ import annotations

import math
import re

import numpy as np

from .paper import format_paper, paper_row

__all__ = ["COLUMNS", "markdown", "parse_markdown", "row_cells", "row_stats"]

COLUMNS = (
    "Method",
    "No. of iterations",
    "Success rate (%)",
    "Converged (%)",
    "Median wall time (ms)",
    "Mean terminal error",
    "Paper (iterations / success %)",
)


def _nan_to_none(v: float) -> float | None:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def row_stats(experiment: str, label: str, scenario: str, method: str, entries: list[dict]) -> dict:
    """The JSON row of one table line from its per-initial-state entries."""
    n = len(entries)
    ok = [e for e in entries if not e.get("error")]
    calls = np.array([e["oracle_calls"] for e in ok], dtype=float)
    wall = np.array([e["wall_time_s"] for e in ok], dtype=float)
    err = np.array([e["terminal_error"] for e in ok], dtype=float)
    paper = paper_row(experiment, label)
    return {
        "method": label,
        "scenario": scenario,
        "solver": method,
        "n_ics": n,
        "n_errors": n - len(ok),
        "success_rate": round(sum(bool(e["success"]) for e in entries) / n, 4) if n else None,
        "converged_rate": round(sum(bool(e["converged"]) for e in entries) / n, 4) if n else None,
        "oracle_calls_mean": _nan_to_none(round(float(calls.mean()), 1)) if len(ok) else None,
        "oracle_calls_std": _nan_to_none(round(float(calls.std()), 1)) if len(ok) else None,
        "wall_time_median_s": _nan_to_none(round(float(np.median(wall)), 5)) if len(ok) else None,
        "terminal_error_mean": _nan_to_none(round(float(err.mean()), 4)) if len(ok) else None,
        "paper": None if paper is None else {
            "oracle_calls_mean": paper[0], "oracle_calls_std": paper[1], "success_rate": paper[2] / 100.0,
        },
    }


def _pct(rate: float | None) -> str:
    if rate is None:
        return "—"
    return f"{100.0 * rate:.2f}".rstrip("0").rstrip(".")


def row_cells(experiment: str, row: dict) -> list[str]:
    """A JSON row's cells as the table shows them."""
    it = "—" if row["oracle_calls_mean"] is None else f"{row['oracle_calls_mean']:.1f} ± {row['oracle_calls_std']:.1f}"
    wall = "—" if row["wall_time_median_s"] is None else f"{row['wall_time_median_s'] * 1e3:.2f}"
    term = "—" if row["terminal_error_mean"] is None else f"{row['terminal_error_mean']:.4f}"
    return [row["method"], it, _pct(row["success_rate"]), _pct(row["converged_rate"]), wall, term,
            format_paper(experiment, row["method"])]


def markdown(experiment: str, title: str, rows: list[dict], n_ics: int, seed: int, notes: list[str] = ()) -> str:
    """The table in the paper's form with our columns beside the paper's."""
    lines = [f"### {title}", "", f"{n_ics} initial state(s), seed {seed}.", "",
             "| " + " | ".join(COLUMNS) + " |", "|" + "|".join([":---"] + ["---:"] * (len(COLUMNS) - 1)) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(row_cells(experiment, row)) + " |")
    lines.append("")
    lines.append("No. of iterations: oracle calls, mean ± std (population) over the initial states that "
                 "did not raise; success: terminal error of the executed rollout <= 0.5 in the goal's "
                 "coordinates; converged: both ADMM residuals <= tol (iLQR: its own stopping rule).")
    errors = [r for r in rows if r.get("n_errors")]
    for r in errors:
        lines.append(f"{r['method']}: {r['n_errors']} solve(s) raised (counted as failed, unconverged).")
    lines.extend(notes)
    return "\n".join(lines) + "\n"


_NUM = r"(-?\d+(?:\.\d+)?)"


def parse_markdown(text: str) -> list[dict]:
    """The rows of a table written by :func:`markdown`, as JSON-row numbers (for the tests)."""
    rows = []
    for line in text.splitlines():
        if not line.startswith("| ") or line.startswith("| Method"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != len(COLUMNS):
            continue
        label, it, succ, conv, wall, term, _paper = cells
        m = re.fullmatch(_NUM + r" ± " + _NUM, it)
        rows.append({
            "method": label,
            "oracle_calls_mean": float(m.group(1)) if m else None,
            "oracle_calls_std": float(m.group(2)) if m else None,
            "success_rate": None if succ == "—" else float(succ) / 100.0,
            "converged_rate": None if conv == "—" else float(conv) / 100.0,
            "wall_time_median_s": None if wall == "—" else float(wall) / 1e3,
            "terminal_error_mean": None if term == "—" else float(term),
        })
    return rows
