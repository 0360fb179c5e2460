"""Building blocks: MLPs with LayerNorm + SiLU, and the CNN encoder/decoder for depth images."""

from __future__ import annotations

import math

import torch
from torch import nn


def mlp(in_dim: int, out_dim: int, layers: int, units: int) -> nn.Sequential:
    """`layers` hidden layers of `units` (Linear, LayerNorm, SiLU), then a linear output."""
    blocks: list[nn.Module] = []
    dim = in_dim
    for _ in range(layers):
        blocks += [nn.Linear(dim, units), nn.LayerNorm(units), nn.SiLU()]
        dim = units
    blocks.append(nn.Linear(dim, out_dim))
    return nn.Sequential(*blocks)


class ConvEncoder(nn.Module):
    """[B, C, S, S] images (S a power of two >= 8) -> [B, out_dim]: stride-2 convolutions that
    double the channels until the map is 4x4."""

    def __init__(self, size: int, channels: int = 1, depth: int = 16):
        super().__init__()
        if size < 8 or size & (size - 1):
            raise ValueError(f"image size must be a power of two >= 8, got {size}")
        stages = int(math.log2(size // 4))
        blocks: list[nn.Module] = []
        c_in, c_out = channels, depth
        for _ in range(stages):
            blocks += [
                nn.Conv2d(c_in, c_out, 4, stride=2, padding=1),
                nn.GroupNorm(1, c_out),
                nn.SiLU(),
            ]
            c_in, c_out = c_out, c_out * 2
        self.net = nn.Sequential(*blocks, nn.Flatten()).to(memory_format=torch.channels_last)
        self.out_dim = c_in * 16

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        # channels-last: oneDNN's convolutions (forward and backward) run faster on CPU
        return self.net((images - 0.5).contiguous(memory_format=torch.channels_last))


class ConvDecoder(nn.Module):
    """[B, in_dim] features -> [B, C, S, S] float32 images (the mirror of ConvEncoder)."""

    def __init__(self, in_dim: int, size: int, channels: int = 1, depth: int = 16):
        super().__init__()
        stages = int(math.log2(size // 4))
        c = depth * 2 ** (stages - 1)
        self.start = (c, 4, 4)
        self.linear = nn.Linear(in_dim, c * 16)
        blocks: list[nn.Module] = []
        for k in range(stages):
            last = k == stages - 1
            c_out = channels if last else c // 2
            blocks.append(nn.ConvTranspose2d(c, c_out, 4, stride=2, padding=1))
            if not last:
                blocks += [nn.GroupNorm(1, c_out), nn.SiLU()]
            c = c_out
        self.net = nn.Sequential(*blocks).to(memory_format=torch.channels_last)

    def forward(self, feat: torch.Tensor) -> torch.Tensor:
        x = self.linear(feat).view(-1, *self.start)
        return self.net(x.contiguous(memory_format=torch.channels_last)).float() + 0.5
