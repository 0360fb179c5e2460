"""`RunningScale`: a per-dimension scale for vector observations (their running standard
deviation, floored), applied before symlog so that dimensions with a tiny spread (a roll angle
of 0.014 rad, a distance change of 0.016 m per step) are not lost in the near-identity part of
symlog. Not in the reference (a documented, optional deviation: WorldModelConfig.vector_scale)."""

from __future__ import annotations

import torch
from torch import nn


class RunningScale(nn.Module):
    """Running standard deviation of [..., D] samples, per dimension, over every sample seen by
    `update` (Chan et al.'s parallel merge of count, mean and sum of squared deviations, in
    float64); `scale()` is max(std, floor), and 1 before the first update. No mean is subtracted:
    the inputs keep their sign and origin, they are only stretched.

    The statistics are buffers (`count` [], `mean` [D], `m2` [D]), so they are saved with the
    model's state_dict. Each update weighs its batch by its sample count: after 10^4 training
    batches the scale barely moves, close to frozen, and early data (the prefill) keeps its share.
    """

    def __init__(self, dim: int, floor: float = 1e-2):
        super().__init__()
        self.floor = floor
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the samples x [..., D] into the statistics."""
        x = x.detach().reshape(-1, self.mean.shape[0]).double()
        n = x.shape[0]
        if n == 0:
            return
        batch_mean = x.mean(0)
        batch_m2 = ((x - batch_mean) ** 2).sum(0)
        total = self.count + n
        delta = batch_mean - self.mean
        self.m2.add_(batch_m2 + delta**2 * (self.count * n / total))
        self.mean.add_(delta * (n / total))
        self.count.copy_(total)

    def scale(self) -> torch.Tensor:
        """[D] float32 divisors: max(std, floor), or 1 where nothing was seen yet."""
        std = (self.m2 / self.count.clamp(min=1.0)).sqrt().clamp(min=self.floor)
        return torch.where(self.count > 0, std, torch.ones_like(std)).float()
