"""Accuracy sweeps: factors x levels x trials of the twin, resumable, in process, in a pool or on Dask.

Kept import-light: a pool worker imports ``sim.sweeps.trial`` before it caps its threads.
"""
