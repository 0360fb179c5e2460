"""`gae`: generalised advantage estimation (Schulman et al. 2016) over a [T, N] rollout, with
time-limit truncations bootstrapped from the value of the episode's last observation."""

from __future__ import annotations

import torch


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminations: torch.Tensor,
    truncations: torch.Tensor,
    last_value: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Advantages and value targets (returns), both [T, N].

    Transition t goes from s_t to s_{t+1} with reward rewards[t] [T, N]; values[t] [T, N] is
    V(s_t) and last_value [N] is V(s_T). terminations[t] [T, N] bool: s_{t+1} is terminal (its
    value is 0). truncations[t] [T, N] bool: the episode was cut after s_{t+1} by a time limit
    (bootstrap from V(s_{t+1}), but do not carry the advantage of the following, unrelated,
    transition back). So V(s_{t+1}) must be the value of the episode's last observation, which
    is what a NEXT_STEP autoreset env provides (values[t + 1] is the value of the `is_last` step):

        delta_t = r_t + gamma (1 - term_t) V(s_{t+1}) - V(s_t)
        A_t     = delta_t + gamma lam (1 - term_t) (1 - trunc_t) A_{t+1}
        R_t     = A_t + V(s_t)
    """
    steps = rewards.shape[0]
    next_values = torch.cat([values[1:], last_value[None]], 0)
    alive = 1.0 - terminations.float()
    carry = alive * (1.0 - truncations.float())
    deltas = rewards + gamma * alive * next_values - values
    advantages = torch.zeros_like(values)
    running = torch.zeros_like(last_value)
    for t in reversed(range(steps)):
        running = deltas[t] + gamma * lam * carry[t] * running
        advantages[t] = running
    return advantages, advantages + values
