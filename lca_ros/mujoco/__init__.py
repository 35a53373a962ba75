"""MuJoCo as the plant and as the robot: the physics the closed loop runs on instead of its own model.

Imported only where a MuJoCo plant or robot runs (the plant and robot nodes, the closed-loop
experiment), never by the core; ``import mujoco`` happens inside these modules, so a graph
without MuJoCo never loads it. May import: core, systems (and the ``mujoco`` package).
"""
