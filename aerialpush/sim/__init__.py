"""The simulator layer: the one Taichi runtime (runtime.py), the scene's parameters read from
assets/ (assets.py), named views of the packed body state (body_views.py) and `Simulator`, the
batched worlds' Python API over the forward kernels (simulator.py)."""
