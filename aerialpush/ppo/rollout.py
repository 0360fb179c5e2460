"""`Rollout`: the [T, N] buffer of one PPO rollout, filled in the env's own layout (each row an
observation with the flags and reward of the step that led to it) and turned into transitions.

With NEXT_STEP autoreset the observation after an `is_last` one is the next episode's
`is_first` (reward 0, the action ignored): the row of an `is_last` observation is no transition
of the policy, so it is left out of the loss (`valid`), but its value bootstraps the step before
it when the episode ended by the time limit.
"""

from __future__ import annotations

import torch

from aerialpush.ppo.gae import gae


class Rollout:
    """Rows t = 0..T-1: obs [T, N, D] (normalised), raw_actions [T, N, A] (unclamped policy
    samples), log_probs [T, N], values [T, N]; outcomes of row t (from the observation of row
    t + 1): rewards [T, N] (scaled), terminations and truncations [T, N] bool; valid [T, N] bool
    (row t's observation is not an episode's last)."""

    def __init__(self, steps: int, num_envs: int, obs_dim: int, action_dim: int, device):
        t, n = steps, num_envs
        self.steps, self.num_envs = steps, num_envs
        self.obs = torch.zeros(t, n, obs_dim, device=device)
        self.raw_actions = torch.zeros(t, n, action_dim, device=device)
        self.log_probs = torch.zeros(t, n, device=device)
        self.values = torch.zeros(t, n, device=device)
        self.rewards = torch.zeros(t, n, device=device)
        self.terminations = torch.zeros(t, n, dtype=torch.bool, device=device)
        self.truncations = torch.zeros(t, n, dtype=torch.bool, device=device)
        self.valid = torch.zeros(t, n, dtype=torch.bool, device=device)
        self.position = 0  # rows filled

    @property
    def full(self) -> bool:
        return self.position == self.steps

    def add(self, obs, raw_action, log_prob, value, is_last) -> None:
        """Row `position`: the observation [N, D], its action [N, A], log_prob [N], value [N]."""
        t = self.position
        self.obs[t], self.raw_actions[t] = obs, raw_action
        self.log_probs[t], self.values[t], self.valid[t] = log_prob, value, ~is_last
        self.position += 1

    def add_outcome(self, reward, is_last, is_terminal) -> None:
        """The outcome of the last row's action, from the next observation's reward [N] (scaled)
        and flags [N] bool."""
        t = self.position - 1
        self.rewards[t] = reward
        self.terminations[t] = is_terminal
        self.truncations[t] = is_last & ~is_terminal

    def advantages(self, last_value: torch.Tensor, gamma: float, lam: float):
        """(advantages, returns) [T, N] by GAE, last_value [N] the value of the observation after
        the last row."""
        return gae(
            self.rewards,
            self.values,
            self.terminations,
            self.truncations,
            last_value,
            gamma,
            lam,
        )

    ROWS = (
        "obs",
        "raw_actions",
        "log_probs",
        "values",
        "rewards",
        "terminations",
        "truncations",
        "valid",
    )

    def state_dict(self) -> dict:
        """The rows so far and how many there are (tensors and an int)."""
        return {**{k: getattr(self, k).clone() for k in self.ROWS}, "position": self.position}

    def load_state_dict(self, state: dict) -> None:
        for key in self.ROWS:
            getattr(self, key).copy_(state[key])
        self.position = int(state["position"])

    def clear(self) -> None:
        self.position = 0
