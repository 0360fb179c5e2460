"""Taichi kernels of the aerial push scene: rigid bodies, contacts, quadrotor, depth camera.

Nothing here knows of torch, files or the command line. `World` (world.py) owns the fields and the
kernels; the physics laws are small `@ti.func`s in the other modules.
"""
