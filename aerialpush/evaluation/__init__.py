"""Evaluation: policies (built-ins and trained agents, policies.py), the one rollout loop
(rollout.py), the paper's protocol (evaluate.py) and first-goal snapshot selection
(first_goal.py), friction sweeps and their figure (sweep.py), videos (video.py) and learning
curves (learning_curve.py)."""
