"""The recurrent state-space model of DreamerV3: a deterministic GRU state and 32 groups of
categorical latents (1 % uniform mix, straight-through samples), with KL balancing and free nats.

Substitute, documented: torch's GRUCell with a LayerNorm'd input layer stands in for the
reference's normalised GRU block; the algorithm (prior from the recurrent state, posterior from
the recurrent state and the embedding) is the reference's.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from aerialpush.agent.distributions import categorical_kl, straight_through_sample, unimix_probs


@dataclass(frozen=True)
class RSSMConfig:
    deter: int = 512  # recurrent state size
    hidden: int = 64  # width of the input and head layers
    groups: int = 32  # categorical latents
    classes: int = 4  # classes per latent
    unimix: float = 0.01


def kl_loss(
    post_logits: torch.Tensor,
    prior_logits: torch.Tensor,
    free_nats: float = 1.0,
    dyn_scale: float = 0.5,
    rep_scale: float = 0.1,
    unimix: float = 0.01,
):
    """KL balancing: dyn_scale max(free, KL(sg(post) || prior)) + rep_scale max(free, KL(post ||
    sg(prior))). Logits [..., groups, classes]; returns (loss, dyn KL, rep KL), each [...]."""
    dyn = categorical_kl(post_logits.detach(), prior_logits, unimix)
    rep = categorical_kl(post_logits, prior_logits.detach(), unimix)
    loss = dyn_scale * torch.clamp(dyn, min=free_nats) + rep_scale * torch.clamp(rep, min=free_nats)
    return loss, dyn, rep


class RSSM(nn.Module):
    """State: dict with `deter` [B, deter], `stoch` [B, groups, classes] (one-hot), `logits`."""

    def __init__(self, config: RSSMConfig, embed_dim: int, action_dim: int):
        super().__init__()
        self.config = c = config
        stoch_dim = c.groups * c.classes
        self.inp = nn.Sequential(
            nn.Linear(stoch_dim + action_dim, c.hidden), nn.LayerNorm(c.hidden), nn.SiLU()
        )
        self.gru = nn.GRUCell(c.hidden, c.deter)
        self.prior_head = nn.Sequential(
            nn.Linear(c.deter, c.hidden),
            nn.LayerNorm(c.hidden),
            nn.SiLU(),
            nn.Linear(c.hidden, stoch_dim),
        )
        self.post_head = nn.Sequential(
            nn.Linear(c.deter + embed_dim, c.hidden),
            nn.LayerNorm(c.hidden),
            nn.SiLU(),
            nn.Linear(c.hidden, stoch_dim),
        )
        self.action_dim = action_dim

    @property
    def feat_dim(self) -> int:
        return self.config.deter + self.config.groups * self.config.classes

    def initial(self, batch: int, device=None) -> dict[str, torch.Tensor]:
        c = self.config
        return {
            "deter": torch.zeros(batch, c.deter, device=device),
            "stoch": torch.zeros(batch, c.groups, c.classes, device=device),
            "logits": torch.zeros(batch, c.groups, c.classes, device=device),
        }

    def feat(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([state["deter"], state["stoch"].flatten(-2)], -1)

    def _sample(self, logits: torch.Tensor) -> torch.Tensor:
        return straight_through_sample(unimix_probs(logits, self.config.unimix))

    def img_step(
        self, state: dict[str, torch.Tensor], action: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Prior step: s_{t+1} ~ p(. | h_{t+1}), h_{t+1} = GRU(h_t, [z_t, a_t])."""
        c = self.config
        x = self.inp(torch.cat([state["stoch"].flatten(-2), action], -1))
        deter = self.gru(x, state["deter"])
        logits = self.prior_head(deter).view(-1, c.groups, c.classes)
        return {"deter": deter, "stoch": self._sample(logits), "logits": logits}

    def obs_step(self, state, action, embed, is_first):
        """Posterior step; envs with is_first start from the initial state and a zero action."""
        c = self.config
        keep = (~is_first).to(embed.dtype)
        state = {k: v * keep.view(-1, *([1] * (v.dim() - 1))) for k, v in state.items()}
        action = action * keep[:, None]
        prior = self.img_step(state, action)
        logits = self.post_head(torch.cat([prior["deter"], embed], -1)).view(
            -1, c.groups, c.classes
        )
        post = {"deter": prior["deter"], "stoch": self._sample(logits), "logits": logits}
        return post, prior

    def observe(self, embed, actions, is_first, state=None):
        """embed [T, B, E], actions [T, B, A] (the action before each observation), is_first
        [T, B] -> (posts, priors), dicts of [T, B, ...]."""
        state = state or self.initial(embed.shape[1], embed.device)
        posts, priors = [], []
        for t in range(embed.shape[0]):
            state, prior = self.obs_step(state, actions[t], embed[t], is_first[t])
            posts.append(state)
            priors.append(prior)
        stack = lambda seq: {k: torch.stack([s[k] for s in seq]) for k in seq[0]}  # noqa: E731
        return stack(posts), stack(priors)
