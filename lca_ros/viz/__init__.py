"""Visualisation of the graph: constraint markers (markers.py), the Foxglove bridge (foxglove.py), bag plots
(bagplot.py).

May import lca_ros.core, lca_ros.graph, the topic table of lca_ros.graph (and visualization_msgs, foxglove-sdk,
                                                                          matplotlib lazily); never launch or the CLI.
"""
