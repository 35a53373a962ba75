"""MuJoCo as the plant and as the robot: the steppers that execute a law on a physics engine nobody here wrote.

It imports the core, the systems and the scenarios (the data folder ``sim/models/``) and the ``mujoco`` package;
only the plant and robot nodes, the launcher's pre-flight check, the closed-loop study and ``--render`` import it.
"""
