"""`rollout`: run a policy in a batched env for a number of steps, the one loop that evaluation,
rendering, baselines and tests share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

StepHook = Callable[[int, dict[str, torch.Tensor]], bool | None]


@dataclass(frozen=True)
class RolloutResult:
    """Per env [N]: goals completed and return of its first episode (counting stops at its end),
    whether that episode ended, and the number of env steps run."""

    goals: torch.Tensor  # [N] int64
    returns: torch.Tensor  # [N] float64
    finished: torch.Tensor  # [N] bool
    steps: int
    last_obs: dict[str, torch.Tensor]


def rollout(env, policy, steps: int, on_step: StepHook | None = None) -> RolloutResult:
    """Reset `env`, then `steps` times: act with `policy.act(obs)` and step. `on_step(k, obs)`
    sees each new observation; returning True stops early. Works with any env of PushEnv's
    contract (flags, `log/goals_completed` where the task counts goals)."""
    obs = env.reset()
    n = env.num_envs
    goals = torch.zeros(n, dtype=torch.int64)
    returns = torch.zeros(n, dtype=torch.float64)
    finished = torch.zeros(n, dtype=torch.bool)
    done_steps = 0
    for k in range(steps):
        obs = env.step(policy.act(obs))
        done_steps = k + 1
        live = ~finished
        returns += torch.where(live, obs["reward"].double().cpu(), 0.0)
        if "log/goals_completed" in obs:
            goals = torch.where(live, obs["log/goals_completed"].long().cpu(), goals)
        finished |= obs["is_last"].cpu()
        if on_step is not None and on_step(k, obs):
            break
    return RolloutResult(goals, returns, finished, done_steps, obs)
