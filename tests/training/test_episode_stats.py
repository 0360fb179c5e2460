"""Training-episode statistics: return, length and how each episode ended."""

import torch

from aerialpush.task.logic import END_CAUSES
from aerialpush.training.loop import EpisodeStats
from aerialpush.training.train import _episode_metrics


def _obs(reward, first, last, cause):
    return {
        "reward": torch.tensor(reward, dtype=torch.float32),
        "is_first": torch.tensor(first),
        "is_last": torch.tensor(last),
        "log/goals_completed": torch.zeros(2),
        "log/end_cause": torch.tensor(cause, dtype=torch.float32),
    }


def test_lengths_returns_and_end_causes():
    stats = EpisodeStats(2)
    table = END_CAUSES.index("vehicle_table_contact")
    limit = END_CAUSES.index("time_limit")
    stats.record(_obs([0.0, 0.0], [True, True], [False, False], [0, 0]))
    stats.record(_obs([-1.0, -2.0], [False, False], [False, True], [0, table]))
    stats.record(_obs([-1.0, 0.0], [False, True], [True, False], [limit, 0]))
    episodes = stats.pop()
    assert episodes == [
        {"return": -2.0, "length": 1, "goals": 0.0, "end_cause": table},
        {"return": -2.0, "length": 2, "goals": 0.0, "end_cause": limit},
    ]
    metrics = _episode_metrics(episodes, "train")
    assert metrics["train/length"] == 1.5 and metrics["train/episodes"] == 2
    assert metrics["train/end/vehicle_table_contact"] == 0.5
    assert metrics["train/end/time_limit"] == 0.5
    assert metrics["train/end/too_far"] == 0.0
