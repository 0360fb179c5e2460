"""Lambda-returns and the percentile return normaliser of DreamerV3."""

from __future__ import annotations

import torch


def lambda_returns(
    rewards: torch.Tensor,
    values: torch.Tensor,
    continues: torch.Tensor,
    lam: float = 0.95,
    gamma: float = 0.997,
) -> torch.Tensor:
    """TD(lambda) targets along time (dim 0).

    rewards, continues: [T, ...] for the transitions t -> t+1; values: [T + 1, ...] (the last is the
    bootstrap). R_t = r_t + gamma c_t ((1 - lam) v_{t+1} + lam R_{t+1}), R_T = v_T. Returns [T, ...].
    """
    horizon = rewards.shape[0]
    out = torch.empty_like(rewards)
    last = values[-1]
    for t in reversed(range(horizon)):
        last = rewards[t] + gamma * continues[t] * ((1.0 - lam) * values[t + 1] + lam * last)
        out[t] = last
    return out


class ReturnNormalizer:
    """Scale S = EMA of (95th - 5th percentile) of returns (decay 0.99); returns are divided by
    max(1, S), so small returns are not amplified."""

    def __init__(
        self, decay: float = 0.99, low: float = 0.05, high: float = 0.95, limit: float = 1.0
    ):
        self.decay, self.low, self.high, self.limit = decay, low, high, limit
        self.lo: torch.Tensor | None = None
        self.hi: torch.Tensor | None = None

    def update(self, returns: torch.Tensor) -> None:
        flat = returns.detach().flatten().float()
        lo, hi = torch.quantile(flat, self.low), torch.quantile(flat, self.high)
        if self.lo is None:
            self.lo, self.hi = lo, hi
        else:
            self.lo = self.decay * self.lo + (1 - self.decay) * lo
            self.hi = self.decay * self.hi + (1 - self.decay) * hi

    def scale(self) -> torch.Tensor:
        if self.lo is None:
            return torch.tensor(1.0)
        return torch.clamp(self.hi - self.lo, min=self.limit)

    def state_dict(self) -> dict:
        return {"lo": self.lo, "hi": self.hi}

    def load_state_dict(self, state: dict) -> None:
        self.lo, self.hi = state["lo"], state["hi"]
