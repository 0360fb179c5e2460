"""Running statistics for normalisation: `RunningMeanStd` (per-dimension mean and variance of
every sample seen) for observations, and `ReturnScaler`, which divides rewards by the running
standard deviation of the discounted return (the reward scaling of Engstrom et al. 2020)."""

from __future__ import annotations

import torch


class RunningMeanStd:
    """Mean and (population) variance of [..., D] samples over every `update`, merged in float64
    with Chan et al.'s parallel formula. `normalise(x)` is (x - mean) / sqrt(var + eps), clipped
    to +-clip; before the first update it is the identity (clipped)."""

    def __init__(self, shape: tuple[int, ...], eps: float = 1e-8, clip: float = 10.0):
        self.shape, self.eps, self.clip = tuple(shape), eps, clip
        self.count = torch.zeros((), dtype=torch.float64)
        self.mean = torch.zeros(self.shape, dtype=torch.float64)
        self.var = torch.ones(self.shape, dtype=torch.float64)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the samples x [..., *shape] into the statistics."""
        x = x.detach().reshape(-1, *self.shape).to(torch.float64).cpu()
        n = x.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        m2 = self.var * self.count + batch_var * n + delta**2 * (self.count * n / total)
        self.mean = self.mean + delta * (n / total)
        self.var = m2 / total
        self.count = total

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        """x [..., *shape] -> float32, standardised and clipped."""
        if self.count == 0:
            return x.float().clamp(-self.clip, self.clip)
        mean = self.mean.to(x.device, torch.float32)
        std = (self.var + self.eps).sqrt().to(x.device, torch.float32)
        return ((x.float() - mean) / std).clamp(-self.clip, self.clip)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"count": self.count.clone(), "mean": self.mean.clone(), "var": self.var.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if tuple(state["mean"].shape) != self.shape:
            raise ValueError(
                f"statistics of shape {tuple(state['mean'].shape)}, expected {self.shape}"
            )
        self.count = state["count"].to(torch.float64).clone()
        self.mean = state["mean"].to(torch.float64).clone()
        self.var = state["var"].to(torch.float64).clone()


class ReturnScaler:
    """Per env, the running discounted return G <- gamma G + r (reset to 0 where an episode
    starts); its standard deviation over every step seen scales the rewards: r / sqrt(var(G) + eps).
    Rewards keep their sign and zero; only their scale changes."""

    def __init__(self, num_envs: int, gamma: float, eps: float = 1e-8):
        self.gamma, self.eps = gamma, eps
        self.returns = torch.zeros(num_envs, dtype=torch.float64)
        self.stats = RunningMeanStd((), eps=eps, clip=float("inf"))

    @torch.no_grad()
    def update(self, reward: torch.Tensor, is_first: torch.Tensor) -> None:
        """reward [N] (that of the step which led to this observation), is_first [N] bool."""
        reward = reward.detach().to(torch.float64).cpu()
        first = is_first.bool().cpu()
        self.returns = torch.where(first, 0.0, self.gamma * self.returns + reward)
        self.stats.update(self.returns)

    def scale(self, reward: torch.Tensor) -> torch.Tensor:
        """reward [...] -> float32 reward divided by the return's std (unchanged before any update)."""
        if self.stats.count == 0:
            return reward.float()
        std = float((self.stats.var + self.eps).sqrt())
        return reward.float() / std

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"returns": self.returns.clone(), **self.stats.state_dict()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if state["returns"].shape == self.returns.shape:  # per-env sums: only for the same batch
            self.returns = state["returns"].to(torch.float64).clone()
        self.stats.load_state_dict({k: state[k] for k in ("count", "mean", "var")})
