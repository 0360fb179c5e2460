"""Lambda-returns (imagined and replayed) and the percentile return normaliser of DreamerV3."""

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


def replay_lambda_returns(
    rewards: torch.Tensor,
    is_terminal: torch.Tensor,
    is_first: torch.Tensor,
    is_last: torch.Tensor,
    bootstrap: torch.Tensor,
    lam: float = 0.95,
    gamma: float = 0.997,
) -> tuple[torch.Tensor, torch.Tensor]:
    """TD(lambda) targets along replayed sequences (dim 0 is time), as the reference's replay
    value loss (`repl_loss`), with episode boundaries inside the window.

    All inputs [T, ...], aligned with the replay: index t holds o_t and the reward r_t received
    on arriving at o_t (0 where is_first) and its flags. So the transition t -> t+1 earns
    rewards[t + 1] and continues with gamma (1 - is_terminal[t + 1]). It is a real env step
    unless o_t is the last of its episode or o_{t+1} the first of the next (NEXT_STEP autoreset
    stores them side by side; a reset without is_last, as after a prefill, shows only is_first).
    A return follows real steps and is cut where the next step is not real, or at the window's
    end, bootstrapping there from bootstrap[t + 1] (a value estimate of o_{t+1}):

        R_t = r_{t+1} + gamma (1 - term_{t+1}) ((1 - l_{t+1}) B_{t+1} + l_{t+1} R_{t+1}),
        l_{t+1} = lam if the step t+1 -> t+2 is real and t+2 < T, else 0.

    Returns (returns [T - 1, ...], weights [T - 1, ...]): weight 1 where the step t -> t+1 is
    real, 0 where R_t would mix two episodes (the step at o_{T-1} has no target).
    """
    real = ~(is_last[:-1].bool() | is_first[1:].bool())  # [T - 1]: the step t -> t+1
    live = gamma * (1.0 - is_terminal[1:].float())  # [T - 1]
    chain = torch.zeros_like(live)
    chain[:-1] = lam * real[1:].float()
    out = torch.empty_like(live)
    last = bootstrap[-1]
    for t in reversed(range(live.shape[0])):
        last = rewards[t + 1] + live[t] * ((1.0 - chain[t]) * bootstrap[t + 1] + chain[t] * last)
        out[t] = last
    return out, real.float()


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
