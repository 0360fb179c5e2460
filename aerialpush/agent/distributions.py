"""The distributions and transforms of DreamerV3: symlog/symexp, two-hot regression (bins evenly
spaced in symlog space as the 2023 reference, or symexp-spaced bins in raw space as the 2024+
reference's `symexp_twohot`), categorical latents with a uniform mix and straight-through
samples, and the bounded normal action distribution."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def symlog(x: torch.Tensor) -> torch.Tensor:
    """sign(x) log(1 + |x|)."""
    return torch.sign(x) * torch.log1p(x.abs())


def symexp(x: torch.Tensor) -> torch.Tensor:
    """Inverse of symlog: sign(x) (exp(|x|) - 1)."""
    return torch.sign(x) * torch.expm1(x.abs())


TWO_HOT_SPACES = ("symlog", "raw")


class TwoHot:
    """Two-hot encoding over `bins` values evenly spaced in symlog space on [low, high] (the 2023
    reference and NM512's dreamerv3-torch).

    A scalar y is split between its two neighbouring bins so that their weighted mean is y (in
    symlog space); the prediction is the symexp of the softmax-weighted mean of the bins. For a
    stochastic target the CE-optimal softmax is the mixture of the targets' encodings, so the
    prediction is symexp(E[symlog y]), not E[y]: biased towards the symlog-space median (a 2 %
    chance of +1500 on top of -5 decodes to about -4, not 25). `SymexpTwoHot` has no such bias.
    """

    def __init__(self, bins: int = 255, low: float = -20.0, high: float = 20.0, device=None):
        self.bins = torch.linspace(low, high, bins, device=device)

    def to(self, device) -> TwoHot:
        self.bins = self.bins.to(device)
        return self

    def encode(self, y: torch.Tensor) -> torch.Tensor:
        """[...] real values -> [..., bins] two-hot targets."""
        x = self.squash(y).clamp(self.bins[0], self.bins[-1])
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

    def squash(self, y: torch.Tensor) -> torch.Tensor:
        """Real values -> the space the bins live in."""
        return symlog(y)


class SymexpTwoHot(TwoHot):
    """Two-hot encoding over bins in raw space (the 2024+ reference's `symexp_twohot`): `bins`
    (odd) values at symexp(linspace(-20, 0, (bins + 1) / 2)) mirrored about exactly 0, i.e. from
    -4.85e8 to 4.85e8, dense near 0 (the first bins beyond 0 are at +-0.171) and about 17 % apart
    in magnitude far from it.

    y is split between its neighbouring bins so that their weighted mean is y in raw space, and
    the prediction is the softmax-weighted mean of the bins in raw space: the CE-optimal decode of
    a stochastic target is its mean. The sum is taken symmetrically (centre bin, then each lower
    bin paired with its mirror image): with bins up to 4.85e8, a left-to-right float32 sum of
    equal probabilities would leave a rounding residue, the pairs cancel exactly, so uniform
    logits (a zero-initialised head) decode to exactly 0.
    """

    def __init__(self, bins: int = 255, device=None):
        if bins < 3 or bins % 2 == 0:
            raise ValueError(f"raw-space two-hot needs an odd number of bins >= 3, got {bins}")
        half = symexp(torch.linspace(-20.0, 0.0, (bins + 1) // 2, device=device))  # ends at 0
        self.bins = torch.cat([half, -half[:-1].flip(0)])

    def squash(self, y: torch.Tensor) -> torch.Tensor:
        return y.float()

    def mean(self, logits: torch.Tensor) -> torch.Tensor:
        """[..., bins] logits -> [...] predicted values (the raw-space mean, summed
        symmetrically)."""
        probs = logits.float().softmax(-1)
        mid = (len(self.bins) - 1) // 2
        weighted = probs * self.bins
        centre = weighted[..., mid]  # the bin at exactly 0
        lower, upper = weighted[..., :mid].flip(-1), weighted[..., mid + 1 :]
        return centre + (lower + upper).sum(-1)


def make_two_hot(space: str, bins: int) -> TwoHot:
    """The two-hot of `space`: "symlog" (TwoHot on [-20, 20]) or "raw" (SymexpTwoHot)."""
    if space == "symlog":
        return TwoHot(bins)
    if space == "raw":
        return SymexpTwoHot(bins)
    raise ValueError(f"two-hot space must be one of {', '.join(TWO_HOT_SPACES)}, got {space!r}")


def unimix_probs(logits: torch.Tensor, unimix: float = 0.01) -> torch.Tensor:
    """Softmax mixed with a uniform distribution: (1 - u) softmax + u / K (float32)."""
    probs = logits.float().softmax(-1)
    return (1.0 - unimix) * probs + unimix / logits.shape[-1]


def straight_through_sample(
    probs: torch.Tensor,
    generator: torch.Generator | None = None,
    uniform: torch.Tensor | None = None,
) -> torch.Tensor:
    """One-hot sample of [..., K] probabilities whose gradient is that of the probabilities.

    Gumbel-max: argmax(log p + G) with G ~ Gumbel(0, 1) is distributed as p (one fused pass;
    several times faster than torch.multinomial on many small rows). The uniforms behind G are
    `uniform` (the shape of probs, in [0, 1)) when given, else drawn from `generator`."""
    if uniform is None:
        uniform = torch.rand(
            probs.shape, generator=generator, device=probs.device, dtype=probs.dtype
        )
    else:
        uniform = uniform.to(device=probs.device, dtype=probs.dtype)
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
