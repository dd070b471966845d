"""The cell: the pybullet world (table, arm, target, background), the target's mesh, the touching program and the robot's error model.

Nothing here knows the cameras (``sim.sensors``); ``sim.twin`` composes the two.
"""
