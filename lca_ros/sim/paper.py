"""The paper's own numbers (Tables 1-3) as data, keyed by the row labels of the experiments.

Each entry is ``(iterations_mean, iterations_std, success_percent, n_ics)``; the paper ran
20 initial states per table. ``None`` where the paper reports no such row.
"""

from __future__ import annotations

PAPER_N_ICS = 20

VARIANT_SUFFIX = ", paper's ADMM"
"""The label suffix of a row solved by the paper's algorithm (``--set variant=paper``); such a
row shows the paper's number of the row it repeats."""

#: Table 1 (cart-pole), Table 2 (unicycle), Table 3 (quadrotor).
PAPER: dict[str, dict[str, tuple[float, float, float]]] = {
    "cartpole": {
        "Ours": (428.4, 328.7, 100.0),
        "iLQR": (52.5, 41.4, 10.0),
    },
    "unicycle": {
        "Ours": (117.1, 6.3, 100.0),
        "Ours (corridor)": (214.1, 108.3, 100.0),
        "Ours (low order)": (113.8, 5.9, 100.0),
        "Ours (low order corr.)": (152.5, 51.5, 100.0),
        "Ours (low order, corr., vel constr)": (386.7, 74.1, 100.0),
        "iLQR": (6.6, 3.9, 20.0),
    },
    "quadrotor": {
        "Ours": (500.5, 83.6, 100.0),
        "Ours (low order)": (20103.6, 40500.0, 100.0),
        "iLQR": (4.5, 1.0, 0.0),
    },
}

TABLE_NUMBER = {"cartpole": 1, "unicycle": 2, "quadrotor": 3}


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
