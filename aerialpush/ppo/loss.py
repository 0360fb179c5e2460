"""`ppo_loss`: the clipped surrogate objective, the (optionally clipped) value loss and the
entropy bonus on one minibatch, with the usual diagnostics (approximate KL, clip fraction)."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class PPOLoss:
    """Scalar tensors: `total` = policy + value_coef value - entropy_coef entropy is minimised."""

    total: torch.Tensor
    policy: torch.Tensor  # -mean min(ratio A, clip(ratio) A)
    value: torch.Tensor  # 0.5 mean (V - R)^2, or of the clipped V where larger
    entropy: torch.Tensor  # mean policy entropy, nats
    approx_kl: torch.Tensor  # mean (ratio - 1) - log ratio (Schulman's k3 estimator, >= 0)
    clip_fraction: torch.Tensor  # of the samples with |ratio - 1| > clip

    def metrics(self, prefix: str = "ppo/") -> dict[str, torch.Tensor]:
        """Each part as a detached 0-dim tensor (read from the device by the caller, once)."""
        return {
            f"{prefix}{name}": getattr(self, name).detach()
            for name in ("total", "policy", "value", "entropy", "approx_kl", "clip_fraction")
        }


def ppo_loss(
    log_prob: torch.Tensor,
    old_log_prob: torch.Tensor,
    advantages: torch.Tensor,
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    entropy: torch.Tensor,
    clip: float,
    value_clip: float = 0.0,
    value_coef: float = 0.5,
    entropy_coef: float = 0.0,
) -> PPOLoss:
    """All inputs [B] (log-probabilities summed over action dims, advantages already normalised
    if wanted). value_clip > 0 clips the new values to old_values +- value_clip and takes the
    larger of the clipped and unclipped squared errors (as PPO2's baselines); 0 turns it off."""
    log_ratio = log_prob - old_log_prob
    ratio = log_ratio.exp()
    surrogate = ratio * advantages
    clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * advantages
    policy = -torch.min(surrogate, clipped).mean()
    value_error = (values - returns) ** 2
    if value_clip > 0:
        values_clipped = old_values + (values - old_values).clamp(-value_clip, value_clip)
        value_error = torch.max(value_error, (values_clipped - returns) ** 2)
    value = 0.5 * value_error.mean()
    entropy = entropy.mean()
    total = policy + value_coef * value - entropy_coef * entropy
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - log_ratio).mean()
        clip_fraction = ((ratio - 1.0).abs() > clip).float().mean()
    return PPOLoss(total, policy, value, entropy, approx_kl, clip_fraction)
