"""The paper's own numbers (Tables 1-3), from ``sim/experiments.yaml``, keyed by the row labels of the experiments.

Each entry is ``(iterations_mean, iterations_std, success_percent)``; the paper ran
:data:`PAPER_N_ICS` (20) initial states per table. :func:`paper_row` gives ``None`` where the paper
reports no such row.
"""

from __future__ import annotations

from ..scenarios.data import experiments as _data

__all__ = ["PAPER", "PAPER_N_ICS", "TABLE_NUMBER", "VARIANT_SUFFIX", "format_paper", "paper_row"]

PAPER_N_ICS = int(_data()["paper_n_ics"])

VARIANT_SUFFIX = ", paper's ADMM"
"""The label suffix of a row solved by the paper's algorithm (``--set variant=paper``); such a
row shows the paper's number of the row it repeats."""

#: Table 1 (cart-pole), Table 2 (unicycle), Table 3 (quadrotor): ``sim/experiments.yaml``'s ``paper``.
PAPER: dict[str, dict[str, tuple[float, float, float]]] = {
    name: {label: tuple(float(v) for v in cell) for label, cell in e["paper"].items()}
    for name, e in _data()["experiments"].items() if e.get("paper")}

TABLE_NUMBER = {name: int(e["table"]) for name, e in _data()["experiments"].items() if e.get("table")}


def paper_row(experiment: str, label: str) -> tuple[float, float, float] | None:
    """``(iterations mean, iterations std, success %)`` of the paper's row, or None."""
    return PAPER.get(experiment, {}).get(label.removesuffix(VARIANT_SUFFIX))


def format_paper(experiment: str, label: str) -> str:
    """The paper's cell as shown in our table: ``"428.4 ± 328.7 / 100"`` or ``"—"``."""
    p = paper_row(experiment, label)
    if p is None:
        return "—"
    mean, std, success = p
    return f"{mean:g} ± {std:g} / {success:g}"
