"""The distributions and transforms of DreamerV3: symlog/symexp, two-hot over symexp-spaced bins,
categorical latents with a uniform mix and straight-through samples, and the bounded normal
action distribution."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def symlog(x: torch.Tensor) -> torch.Tensor:
    """sign(x) log(1 + |x|)."""
    return torch.sign(x) * torch.log1p(x.abs())


def symexp(x: torch.Tensor) -> torch.Tensor:
    """Inverse of symlog: sign(x) (exp(|x|) - 1)."""
    return torch.sign(x) * torch.expm1(x.abs())


class TwoHot:
    """Two-hot encoding over `bins` values evenly spaced in symlog space on [low, high].

    A scalar y is split between its two neighbouring bins so that their weighted mean is y (in
    symlog space); the prediction is the symexp of the softmax-weighted mean of the bins.
    """

    def __init__(self, bins: int = 255, low: float = -20.0, high: float = 20.0, device=None):
        self.bins = torch.linspace(low, high, bins, device=device)

    def to(self, device) -> TwoHot:
        self.bins = self.bins.to(device)
        return self

    def encode(self, y: torch.Tensor) -> torch.Tensor:
        """[...] real values -> [..., bins] two-hot targets."""
        x = symlog(y).clamp(self.bins[0], self.bins[-1])
        above = torch.searchsorted(self.bins, x.contiguous(), right=False).clamp(
            1, len(self.bins) - 1
        )
        below = above - 1
        lo, hi = self.bins[below], self.bins[above]
        w_hi = ((x - lo) / (hi - lo)).clamp(0.0, 1.0)
        target = torch.zeros(*x.shape, len(self.bins), device=x.device, dtype=x.dtype)
        target.scatter_(-1, below[..., None], (1.0 - w_hi)[..., None])
        target.scatter_add_(-1, above[..., None], w_hi[..., None])
        return target

    def mean(self, logits: torch.Tensor) -> torch.Tensor:
        """[..., bins] logits -> [...] predicted values."""
        return symexp((logits.float().softmax(-1) * self.bins).sum(-1))

    def loss(self, logits: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the two-hot encoding of y, [...]."""
        return -(self.encode(y) * logits.float().log_softmax(-1)).sum(-1)


def unimix_probs(logits: torch.Tensor, unimix: float = 0.01) -> torch.Tensor:
    """Softmax mixed with a uniform distribution: (1 - u) softmax + u / K (float32)."""
    probs = logits.float().softmax(-1)
    return (1.0 - unimix) * probs + unimix / logits.shape[-1]


def straight_through_sample(
    probs: torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """One-hot sample of [..., K] probabilities whose gradient is that of the probabilities.

    Gumbel-max: argmax(log p + G) with G ~ Gumbel(0, 1) is distributed as p (one fused pass;
    several times faster than torch.multinomial on many small rows)."""
    uniform = torch.rand(probs.shape, generator=generator, device=probs.device, dtype=probs.dtype)
    gumbel = -torch.log(-torch.log(uniform.clamp_min(1e-20)))
    index = (probs.detach().log() + gumbel).argmax(-1)
    one_hot = F.one_hot(index, probs.shape[-1]).to(probs.dtype)
    return one_hot + (probs - probs.detach())  # the value is exactly one-hot


def categorical_kl(
    p_logits: torch.Tensor, q_logits: torch.Tensor, unimix: float = 0.01
) -> torch.Tensor:
    """KL(p || q) of groups of categoricals [..., G, K] (unimixed), summed over the G groups."""
    p = unimix_probs(p_logits, unimix)
    q = unimix_probs(q_logits, unimix)
    return (p * (p.log() - q.log())).sum((-2, -1))


class BoundedNormal:
    """The reference's bounded action distribution: mean tanh(m), std between min and max by a
    sigmoid, independent per dimension; samples are clipped to [-1, 1]."""

    def __init__(
        self,
        raw_mean: torch.Tensor,
        raw_std: torch.Tensor,
        min_std: float = 0.1,
        max_std: float = 1.0,
    ):
        self.mean = torch.tanh(raw_mean.float())
        self.std = (max_std - min_std) * torch.sigmoid(raw_std.float() + 2.0) + min_std
        self.normal = torch.distributions.Normal(self.mean, self.std)

    def sample(self) -> torch.Tensor:
        return self.normal.rsample().clamp(-1.0, 1.0)

    def sample_raw(self) -> torch.Tensor:
        """An unclipped sample; clip it before acting, score it unclipped (unbiased REINFORCE)."""
        return self.normal.rsample()

    def mode(self) -> torch.Tensor:
        return self.mean

    def log_prob(self, action: torch.Tensor) -> torch.Tensor:
        return self.normal.log_prob(action).sum(-1)

    def entropy(self) -> torch.Tensor:
        return self.normal.entropy().sum(-1)
