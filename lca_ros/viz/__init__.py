"""Visualisation of the graph: constraint markers (markers.py), the Foxglove bridge (foxglove.py), bag plots (bagplot.py).

May import lca_ros.core and lca_ros.graph (and visualization_msgs, foxglove-sdk, matplotlib lazily); never lca_ros.nodes, launch or the CLI.
"""
