"""The recurrent state-space model of DreamerV3: a deterministic GRU state and 32 groups of
categorical latents (1 % uniform mix, straight-through samples), with KL balancing and free nats.

Substitute, documented: torch's GRUCell with a LayerNorm'd input layer stands in for the
reference's normalised GRU block; the algorithm (prior from the recurrent state, posterior from
the recurrent state and the embedding) is the reference's.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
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

    def _sample(self, logits: torch.Tensor, noise=None) -> torch.Tensor:
        """Straight-through one-hot samples of [B, G, K] logits; the uniforms from torch's
        global generator, or from `noise.uniform((G, K))` (per-env streams, see RecurrentActor)."""
        uniform = None if noise is None else noise.uniform(logits.shape[1:])
        return straight_through_sample(unimix_probs(logits, self.config.unimix), uniform=uniform)

    def _recur(self, deter, stoch, action) -> torch.Tensor:
        """h_{t+1} = GRU(h_t, [z_t, a_t]): the recurrent update shared by every step."""
        return self.gru(self.inp(torch.cat([stoch.flatten(-2), action], -1)), deter)

    def img_step(
        self, state: dict[str, torch.Tensor], action: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Prior step: s_{t+1} ~ p(. | h_{t+1}), h_{t+1} = GRU(h_t, [z_t, a_t])."""
        c = self.config
        deter = self._recur(state["deter"], state["stoch"], action)
        logits = self.prior_head(deter).view(-1, c.groups, c.classes)
        return {"deter": deter, "stoch": self._sample(logits), "logits": logits}

    def obs_step(self, state, action, embed, is_first, noise=None):
        """Posterior step; envs with is_first start from the initial state and a zero action.
        noise: None, or per-env streams for the posterior sample (see `_sample`)."""
        c = self.config
        keep = (~is_first).to(embed.dtype)
        state = {k: v * keep.view(-1, *([1] * (v.dim() - 1))) for k, v in state.items()}
        action = action * keep[:, None]
        prior = self.img_step(state, action)
        logits = self.post_head(torch.cat([prior["deter"], embed], -1)).view(
            -1, c.groups, c.classes
        )
        post = {"deter": prior["deter"], "stoch": self._sample(logits, noise), "logits": logits}
        return post, prior

    def observe(self, embed, actions, is_first, state=None):
        """embed [T, B, E], actions [T, B, A] (the action before each observation), is_first
        [T, B] -> (posts, priors): posts {deter, stoch, logits} and priors {deter, logits}, each
        [T, B, ...].

        The same steps as `obs_step`, with the work that does not feed the recurrence taken out
        of the loop over time: the prior head runs once on all steps' deter afterwards (the prior
        sample is not needed here), and the embedding's share of the posterior head's first
        layer is one matmul for all steps."""
        c = self.config
        T, B = embed.shape[:2]
        state = state or self.initial(B, embed.device)
        first = self.post_head[0]
        w_deter, w_embed = first.weight[:, : c.deter], first.weight[:, c.deter :]
        embed_part = F.linear(embed, w_embed, first.bias)  # [T, B, hidden]
        deter, stoch = state["deter"], state["stoch"]
        deters, stochs, logits = [], [], []
        for t in range(T):
            keep = (~is_first[t]).to(embed.dtype)[:, None]
            deter, stoch = deter * keep, stoch * keep[..., None]
            deter = self._recur(deter, stoch, actions[t] * keep)
            hidden = F.linear(deter, w_deter) + embed_part[t]
            logits.append(self.post_head[1:](hidden).view(B, c.groups, c.classes))
            stoch = self._sample(logits[-1])
            deters.append(deter)
            stochs.append(stoch)
        deter_all = torch.stack(deters)
        posts = {"deter": deter_all, "stoch": torch.stack(stochs), "logits": torch.stack(logits)}
        prior_logits = self.prior_head(deter_all).view(T, B, c.groups, c.classes)
        return posts, {"deter": deter_all, "logits": prior_logits}
