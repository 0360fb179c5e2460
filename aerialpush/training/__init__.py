"""Training: a run built from its config (build.py), the loops that step the env and update a
learner (loop.py for DreamerV3, ppo_loop.py for PPO), when the loop logs, evaluates and saves
(schedule.py), `train` itself (train.py) and several seeds in turn (seed_runs.py)."""
