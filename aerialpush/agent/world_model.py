"""The DreamerV3 world model: encoders (MLP on symlog vectors, CNN on images), the RSSM, decoders,
a two-hot reward head and a continue head, and its loss on replayed sequences."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from aerialpush.agent.distributions import TwoHot, symlog
from aerialpush.agent.networks import ConvDecoder, ConvEncoder, mlp
from aerialpush.agent.rssm import RSSM, RSSMConfig, kl_loss


@dataclass(frozen=True)
class WorldModelConfig:
    rssm: RSSMConfig = field(default_factory=RSSMConfig)
    units: int = 64  # MLP width
    layers: int = 2  # MLP depth
    cnn_depth: int = 16  # first conv layer's channels
    free_nats: float = 1.0
    dyn_scale: float = 0.5
    rep_scale: float = 0.1
    bins: int = 255
    # False: the continue head learns 1 everywhere, so an episode's end by termination is treated
    # like a time limit (the value of a crash state is its own running cost, not zero). With a
    # task whose per-step rewards are negative until it pushes, true terminations make "end the
    # episode" the best early policy; see README "The agent".
    learn_terminations: bool = True


class WorldModel(nn.Module):
    """obs_space: {name: (shape, dtype)}; vectors (1-D float) go through the MLP encoder, images
    ([C, S, S]) through the CNN; both are reconstructed. Flags are not model inputs."""

    FLAGS = ("reward", "is_first", "is_last", "is_terminal")

    def __init__(self, obs_space: dict, action_dim: int, config: WorldModelConfig | None = None):
        super().__init__()
        self.config = c = config or WorldModelConfig()
        inputs = {
            k: v for k, v in obs_space.items() if k not in self.FLAGS and not k.startswith("log/")
        }
        self.vector_keys = [k for k, (shape, _) in inputs.items() if len(shape) == 1]
        self.image_keys = [k for k, (shape, _) in inputs.items() if len(shape) == 3]
        vec_dim = sum(inputs[k][0][0] for k in self.vector_keys)
        embed_dim = 0
        if self.vector_keys:
            self.vec_enc = mlp(vec_dim, c.units, c.layers, c.units)
            embed_dim += c.units
        self.img_encs = nn.ModuleDict()
        for k in self.image_keys:
            channels, size, _ = inputs[k][0]
            self.img_encs[k] = ConvEncoder(size, channels, c.cnn_depth)
            embed_dim += self.img_encs[k].out_dim
        self.rssm = RSSM(c.rssm, embed_dim, action_dim)
        feat = self.rssm.feat_dim
        if self.vector_keys:
            self.vec_dec = mlp(feat, vec_dim, c.layers, c.units)
        self.img_decs = nn.ModuleDict(
            {
                k: ConvDecoder(feat, inputs[k][0][1], inputs[k][0][0], c.cnn_depth)
                for k in self.image_keys
            }
        )
        self.reward_head = mlp(feat, c.bins, c.layers, c.units)
        self.cont_head = mlp(feat, 1, c.layers, c.units)
        nn.init.zeros_(self.reward_head[-1].weight)  # zero-init the output, as the reference does
        nn.init.zeros_(self.reward_head[-1].bias)
        self.two_hot = TwoHot(c.bins)
        self.vec_sizes = [inputs[k][0][0] for k in self.vector_keys]

    @property
    def input_keys(self) -> list[str]:
        """The observation entries the model encodes (vectors, then images)."""
        return self.vector_keys + self.image_keys

    def encode(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Observation tensors [..., ...] -> embeddings [..., E] (any leading dims)."""
        parts = []
        lead = None
        if self.vector_keys:
            vec = torch.cat([obs[k] for k in self.vector_keys], -1)
            lead = vec.shape[:-1]
            parts.append(self.vec_enc(symlog(vec)))
        for k in self.image_keys:
            img = obs[k]
            lead = img.shape[:-3]
            parts.append(self.img_encs[k](img.reshape(-1, *img.shape[-3:])).view(*lead, -1))
        return torch.cat(parts, -1)

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict, dict]:
        """batch: {name: [T, B, ...]} with `action` (the action before each step). Returns the
        mean loss, the posterior states [T, B, ...] (for imagination) and metrics."""
        self.two_hot.to(batch["reward"].device)
        embed = self.encode(batch)
        # the scan over time runs in float32 even under bfloat16 autocast: at 16 sequences per
        # step its matmuls are too small to gain, and the casts cost more (bench/train_speed.py)
        with torch.autocast(embed.device.type, enabled=False):
            posts, priors = self.rssm.observe(
                embed.float(), batch["action"].float(), batch["is_first"]
            )
        feat = self.rssm.feat(posts)
        losses = {}
        kl, dyn, rep = kl_loss(
            posts["logits"],
            priors["logits"],
            self.config.free_nats,
            self.config.dyn_scale,
            self.config.rep_scale,
            self.rssm.config.unimix,
        )
        losses["kl"] = kl
        if self.vector_keys:
            target = symlog(torch.cat([batch[k] for k in self.vector_keys], -1))
            losses["vector"] = ((self.vec_dec(feat).float() - target) ** 2).sum(-1)
        for k in self.image_keys:
            img = batch[k]
            pred = self.img_decs[k](feat.reshape(-1, feat.shape[-1])).view(img.shape)
            losses[k] = ((pred - img) ** 2).sum((-3, -2, -1))
        losses["reward"] = self.two_hot.loss(self.reward_head(feat), batch["reward"])
        if self.config.learn_terminations:
            cont_target = (~batch["is_terminal"]).float()
        else:
            cont_target = torch.ones_like(batch["reward"])
        losses["continue"] = F.binary_cross_entropy_with_logits(
            self.cont_head(feat)[..., 0].float(), cont_target, reduction="none"
        )
        total = sum(v.mean() for v in losses.values())
        metrics = {f"wm/{k}": v.mean().item() for k, v in losses.items()}
        metrics["wm/kl_dyn"] = dyn.mean().item()
        metrics["wm/kl_rep"] = rep.mean().item()
        return total, posts, metrics
