"""The paper's studies: tables 1-3 and the figures of sec. 5 and the appendix.

``lca-ros experiment NAME`` (:mod:`lca_ros.sim_cli`) runs :func:`run_experiment` for one of
:data:`NAMES` (or all), writing ``table.md``, ``results.json`` and PNG figures.
"""

from .experiments import EXPERIMENTS, NAMES, Experiment, Row, run_experiment

__all__ = ["EXPERIMENTS", "NAMES", "Experiment", "Row", "run_experiment"]
