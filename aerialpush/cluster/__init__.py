"""Ray, for `--ray` on `sweep` and `train`: connecting and what an address means
(connection.py), sweep cells as tasks (sweep.py) and training seeds as tasks (train.py)."""
