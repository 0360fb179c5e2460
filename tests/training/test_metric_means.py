"""Update metrics averaged between log lines: floats (PPO) and 0-dim tensors (DreamerV3, summed
on their device), NaN and infinities skipped per key."""

import math

import pytest
import torch

from aerialpush.training.loop import MetricMeans


def test_each_metric_is_averaged_over_the_updates_that_report_it():
    means = MetricMeans()
    means.add({"loss": torch.tensor(1.0), "rare": torch.tensor(math.nan), "ppo": 2.0})
    means.add({"loss": torch.tensor(3.0), "rare": torch.tensor(10.0), "ppo": math.inf})
    means.add({"loss": torch.tensor(5.0), "rare": torch.tensor(math.nan)})
    out = means.pop()
    assert out == pytest.approx({"loss": 3.0, "rare": 10.0, "ppo": 2.0})
    assert all(isinstance(v, float) for v in out.values())
    assert means.pop() == {}


def test_a_metric_never_finite_is_left_out():
    means = MetricMeans()
    means.add({"rare": torch.tensor(math.nan), "loss": torch.tensor(0.5, dtype=torch.float32)})
    assert means.pop() == {"loss": 0.5}
