"""A Gymnasium `VectorEnv` over `PushEnv` (NumPy arrays, NEXT_STEP autoreset like PushEnv itself)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from aerialpush.config import EnvConfig
from aerialpush.task.env import PushEnv


class PushVectorEnv(gym.vector.VectorEnv):
    """`reset` -> (obs, info); `step(actions [N, 4])` -> (obs, rewards, terminations, truncations,
    infos). obs is a dict with `state` (and `depth`); infos holds the `log/...` entries."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, config: EnvConfig | None = None):
        self.env = PushEnv(config)
        self.num_envs = self.env.num_envs
        # the model inputs of obs_space (vectors unbounded, images in [0, 1]); flags and rewards
        # are returned separately, as Gymnasium's step does
        spaces = {
            name: gym.spaces.Box(
                *((0.0, 1.0) if len(shape) == 3 else (-np.inf, np.inf)), shape, np.float32
            )
            for name, (shape, _) in self.env.obs_space.items()
            if name not in ("reward", "is_first", "is_last", "is_terminal")
        }
        self.single_observation_space = gym.spaces.Dict(spaces)
        shape, low, high = self.env.act_space
        self.single_action_space = gym.spaces.Box(low, high, shape, np.float32)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    def _split(self, obs: dict[str, torch.Tensor]):
        model = {k: obs[k].cpu().numpy() for k in self.single_observation_space.spaces}
        info = {k: v.cpu().numpy() for k, v in obs.items() if k.startswith("log/")}
        return model, info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.env.seed(seed)
        mask = None if options is None else options.get("reset_mask")
        model, info = self._split(self.env.reset(mask))
        return model, info

    def step(self, actions):
        obs = self.env.step(torch.as_tensor(np.asarray(actions), dtype=torch.float32))
        model, info = self._split(obs)
        terminated = obs["is_terminal"].cpu().numpy()
        truncated = (obs["is_last"] & ~obs["is_terminal"]).cpu().numpy()
        return model, obs["reward"].cpu().numpy(), terminated, truncated, info
