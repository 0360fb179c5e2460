"""Evaluation: policies (built-ins and trained agents, policies.py), the one rollout loop
(rollout.py), the paper's protocol (evaluate.py), checkpoint selection: latest, first-goal, best
(selection.py), friction sweeps and their figure (sweep.py), videos (video.py) and learning
curves (learning_curve.py)."""
