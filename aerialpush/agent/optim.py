"""LaProp with adaptive gradient clipping, DreamerV3's optimiser, and the linear warm-up of the
learning rate.

LaProp (Ziyin et al. 2020) divides each gradient by the running RMS of the gradients first and
applies momentum to the result (Adam does the reverse). Per parameter tensor p with gradient g,
at step t = 1, 2, ...:

    g <- g * min(1, agc * max(|p|, floor) / |g|)       adaptive clipping (agc > 0), norms per tensor
    v <- b2 v + (1 - b2) g^2,   v_hat = v / (1 - b2^t)
    u = g / (sqrt(v_hat) + eps)
    m <- b1 m + (1 - b1) u,     m_hat = m / (1 - b1^t)
    p <- p - lr m_hat

The reference: b1 0.9, b2 0.999, eps 1e-20, agc 0.3, floor 1e-3, lr 4e-5 after 1,000 updates of
linear warm-up.
"""

from __future__ import annotations

import torch


class LaProp(torch.optim.Optimizer):
    """LaProp with adaptive gradient clipping (agc = 0: none); see the module docstring."""

    def __init__(
        self,
        params,
        lr: float = 4e-5,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-20,
        agc: float = 0.3,
        agc_floor: float = 1e-3,
    ):
        if lr <= 0 or eps < 0 or agc < 0 or agc_floor <= 0:
            raise ValueError("LaProp needs lr > 0, eps >= 0, agc >= 0, agc_floor > 0")
        if not all(0.0 <= b < 1.0 for b in betas):
            raise ValueError(f"LaProp betas must lie in [0, 1), got {betas}")
        defaults = dict(lr=lr, betas=tuple(betas), eps=eps, agc=agc, agc_floor=agc_floor)
        super().__init__(params, defaults)

    @torch.no_grad()
    def step(self, closure=None):
        if closure is not None:
            raise ValueError("LaProp.step takes no closure")
        for group in self.param_groups:
            params = [p for p in group["params"] if p.grad is not None]
            if not params:
                continue
            grads = [p.grad for p in params]
            for p in params:
                if not self.state[p]:
                    self.state[p]["step"] = torch.zeros((), dtype=torch.float32)
                    self.state[p]["rms"] = torch.zeros_like(p)
                    self.state[p]["momentum"] = torch.zeros_like(p)
            if group["agc"] > 0:
                grads = _adaptive_clip(params, grads, group["agc"], group["agc_floor"])
            b1, b2 = group["betas"]
            state = [self.state[p] for p in params]
            step = float(state[0]["step"]) + 1.0
            for s in state:
                s["step"].fill_(step)
            rms = [s["rms"] for s in state]
            momentum = [s["momentum"] for s in state]
            torch._foreach_mul_(rms, b2)
            torch._foreach_addcmul_(rms, grads, grads, value=1.0 - b2)
            denom = torch._foreach_div(rms, 1.0 - b2**step)
            torch._foreach_sqrt_(denom)
            torch._foreach_add_(denom, group["eps"])
            scaled = torch._foreach_div(grads, denom)
            torch._foreach_mul_(momentum, b1)
            torch._foreach_add_(momentum, scaled, alpha=1.0 - b1)
            torch._foreach_add_(params, momentum, alpha=-group["lr"] / (1.0 - b1**step))


def _adaptive_clip(params, grads, ratio: float, floor: float) -> list[torch.Tensor]:
    """Each gradient scaled down to at most `ratio` times its parameter's norm (at least
    `floor`): new tensors, the .grad fields left alone."""
    grad_norms = torch.stack(torch._foreach_norm(grads))
    param_norms = torch.stack(torch._foreach_norm(params))
    limit = ratio * torch.clamp(param_norms, min=floor)
    scale = torch.clamp(limit / torch.clamp(grad_norms, min=1e-30), max=1.0)
    return torch._foreach_mul(grads, list(scale.unbind()))


def warmup_factor(update: int, warmup: int) -> float:
    """The learning rate's factor at update `update` (0-based) of a linear warm-up over
    `warmup` updates (0: none): (update + 1) / warmup, then 1."""
    if warmup <= 0:
        return 1.0
    return min(1.0, (update + 1) / warmup)
