"""Taichi kernels of the aerial push scene: rigid bodies, contacts, quadrotor, depth camera.

Nothing here knows of torch, files or the command line. `World` (world.py) owns the fields, their
state I/O and `advance`; one file per phase does the work over them: dynamics.py (forces and
integration), scene.py (shapes and contact generation), contact_solver.py (sequential impulses),
camera.py and shaded.py (images). The physics laws are small `@ti.func`s (quadrotor.py,
contact_laws.py, collide.py, raycast.py, geometry.py); constants.py holds the shared codes and
params.py the compile-time numbers.
"""
