"""`ActorCritic`: separate MLPs for the policy mean and the value, and a state-independent log
standard deviation: pi(u | s) = Normal(mean(s), exp(log_std)). The env receives clamp(u, -1, 1);
log-probabilities are those of the unclamped sample u (the env does the clipping, as CleanRL)."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Normal


def mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...], out_gain: float) -> nn.Sequential:
    """Linear + tanh hidden layers, orthogonal initialisation (gain sqrt 2; `out_gain` on the
    output layer), zero biases."""
    layers: list[nn.Module] = []
    dim = in_dim
    for units in hidden:
        layers += [_orthogonal(nn.Linear(dim, units), math.sqrt(2.0)), nn.Tanh()]
        dim = units
    layers.append(_orthogonal(nn.Linear(dim, out_dim), out_gain))
    return nn.Sequential(*layers)


def _orthogonal(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain)
    nn.init.zeros_(layer.bias)
    return layer


class ActorCritic(nn.Module):
    """obs [B, obs_dim] (normalised) -> a Normal over actions [B, action_dim] and values [B]."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: tuple[int, ...], init_log_std: float):
        super().__init__()
        self.actor = mlp(obs_dim, action_dim, hidden, out_gain=0.01)  # near-zero initial mean
        self.critic = mlp(obs_dim, 1, hidden, out_gain=1.0)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_log_std)))

    def policy(self, obs: torch.Tensor) -> Normal:
        mean = self.actor(obs).float()  # float32 under a bfloat16 autocast too
        return Normal(mean, self.log_std.expand_as(mean).exp())

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1).float()

    @staticmethod
    def env_action(raw_action: torch.Tensor) -> torch.Tensor:
        """A policy sample [B, A] -> the action the env expects, in [-1, 1]."""
        return raw_action.clamp(-1.0, 1.0)
