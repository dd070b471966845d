"""The cameras: profiles and intrinsics, the structured-light sensor model, ray casting and KinectFusion.

Nothing here knows the cell (``sim.cell``); ``sim.twin`` composes the two.
"""
