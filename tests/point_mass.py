"""A tiny env with PushEnv's contract: a 2-D point mass that must reach the origin."""

from __future__ import annotations

import torch


class PointMass:
    """state [N, 4]: position, velocity; action [N, 2]: acceleration in [-1, 1] (m/s^2, x2);
    reward -|p| per step; episodes of 50 steps (0.1 s each) from random starts in [-1, 1]^2."""

    action_dim = 2
    episode_steps = 50

    def __init__(self, num_envs: int, seed: int = 0):
        self.num_envs = num_envs
        self.generator = torch.Generator().manual_seed(seed)
        self.pos = torch.zeros(num_envs, 2)
        self.vel = torch.zeros(num_envs, 2)
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.needs_reset = torch.ones(num_envs, dtype=torch.bool)

    @property
    def obs_space(self):
        return {
            "state": ((4,), torch.float32),
            "reward": ((), torch.float32),
            "is_first": ((), torch.bool),
            "is_last": ((), torch.bool),
            "is_terminal": ((), torch.bool),
        }

    def _reset(self, mask):
        n = int(mask.sum())
        self.pos[mask] = torch.rand(n, 2, generator=self.generator) * 2 - 1
        self.vel[mask] = 0.0
        self.t[mask] = 0

    def _obs(self, reward, first, last):
        return {
            "state": torch.cat([self.pos, self.vel], -1),
            "reward": reward,
            "is_first": first,
            "is_last": last,
            "is_terminal": torch.zeros_like(last),
        }

    def reset(self):
        self._reset(torch.ones(self.num_envs, dtype=torch.bool))
        self.needs_reset[:] = False
        z = torch.zeros(self.num_envs, dtype=torch.bool)
        return self._obs(torch.zeros(self.num_envs), ~z, z)

    def step(self, action):
        first = self.needs_reset.clone()
        a = action.clamp(-1, 1) * 2.0
        self.vel = 0.9 * self.vel + 0.1 * a
        self.pos = (self.pos + 0.1 * self.vel).clamp(-2, 2)
        self.t += 1
        self._reset(first)
        reward = torch.where(first, 0.0, -self.pos.norm(dim=-1))
        last = ~first & (self.t >= self.episode_steps)
        self.needs_reset = last
        return self._obs(reward, first, last)
