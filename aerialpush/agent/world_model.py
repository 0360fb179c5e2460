"""The DreamerV3 world model: encoders (MLP on symlog vectors, CNN on images), the RSSM, decoders,
a two-hot reward head and a continue head, and its loss on replayed sequences.

Optional deviations from the reference, each off by default (see WorldModelConfig): an alive
bonus on the reward targets, a running per-dimension scale of the vector inputs, and a burn-in
that keeps each sequence's cold-started first steps out of the losses."""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from aerialpush.agent.distributions import TWO_HOT_SPACES, make_two_hot, symlog
from aerialpush.agent.networks import ConvDecoder, ConvEncoder, mlp
from aerialpush.agent.obs_scale import RunningScale
from aerialpush.agent.rssm import RSSM, RSSMConfig, kl_loss

# the metrics of the reward head at completion steps: NaN in a batch without any
COMPLETION_METRICS = (
    "wm/reward_pred_completion",
    "wm/reward_true_completion",
    "wm/completion_steps",
)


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
    # episode" the best early policy; see docs/agent.md.
    learn_terminations: bool = True
    # reward head's two-hot: "symlog" (bins evenly spaced in symlog space, decoded as
    # symexp(E[symlog r]): the 2023 reference) | "raw" (symexp-spaced bins in raw space, decoded
    # as E[r]: the 2024+ reference's symexp_twohot; unbiased for stochastic rewards)
    two_hot_space: str = "symlog"
    # reward units, added to every reward target of the reward head (so imagined rewards, and
    # the values learned from them, include it; logged env returns do not). Deviation from the
    # reference: an alive bonus. With learn_terminations, a termination then forfeits
    # reward_offset / (1 - gamma) of future reward, so ending the episode is not the best move
    # when every navigation reward is negative (set it >= the largest per-step cost).
    reward_offset: float = 0.0
    # vector inputs before symlog, in the encoder and the decoder target: "none" (the
    # reference) | "running" (divided per dim, not centred, by the running std of the training
    # batches, floored at vector_scale_floor; statistics saved in the state_dict). Deviation.
    vector_scale: str = "none"
    vector_scale_floor: float = 1e-2  # observation units, the smallest divisor
    burn_in: int = 0  # steps at the start of each training sequence kept out of the losses
    # the posterior scan over time under the agent's bfloat16 autocast too (agent.precision=bf16);
    # False keeps it in float32: eager, its matmuls of 16 rows gain less than the casts cost
    scan_autocast: bool = False
    # reward units; diagnostics only: the reward head's prediction is reported at replayed
    # steps whose real reward exceeds this (the push task's completion reward is 1500)
    diag_reward_threshold: float = 500.0

    def __post_init__(self):
        if self.two_hot_space not in TWO_HOT_SPACES:
            raise ValueError(
                f"two_hot_space must be one of {', '.join(TWO_HOT_SPACES)}, "
                f"got {self.two_hot_space!r}"
            )
        if self.vector_scale not in ("none", "running"):
            raise ValueError(f"vector_scale must be 'none' or 'running', got {self.vector_scale!r}")
        if self.vector_scale_floor <= 0 or self.burn_in < 0:
            raise ValueError("vector_scale_floor must be > 0 and burn_in >= 0")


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
        # registered only when used, so state_dicts without it (older runs) load unchanged
        self.vec_scale = (
            RunningScale(vec_dim, c.vector_scale_floor)
            if c.vector_scale == "running" and self.vector_keys
            else None
        )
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
        self.two_hot = make_two_hot(c.two_hot_space, c.bins)
        self.vec_sizes = [inputs[k][0][0] for k in self.vector_keys]

    @property
    def input_keys(self) -> list[str]:
        """The observation entries the model encodes (vectors, then images)."""
        return self.vector_keys + self.image_keys

    def vectors(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The vector inputs [..., D] as the model sees them (before symlog): concatenated, and
        divided by the running scale where vector_scale is "running"."""
        vec = torch.cat([obs[k] for k in self.vector_keys], -1)
        if self.vec_scale is not None:
            vec = vec / self.vec_scale.scale()
        return vec

    def reward_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """[T, B] the reward head's targets: the env reward plus reward_offset."""
        if self.config.reward_offset:
            return batch["reward"] + self.config.reward_offset
        return batch["reward"]

    def continue_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """[T, B] the continue head's targets: 0 at terminations where learn_terminations, else
        1 everywhere."""
        if self.config.learn_terminations:
            return (~batch["is_terminal"].bool()).float()
        return torch.ones_like(batch["reward"])

    def encode(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Observation tensors [..., ...] -> embeddings [..., E] (any leading dims)."""
        parts = []
        lead = None
        if self.vector_keys:
            vec = self.vectors(obs)
            lead = vec.shape[:-1]
            parts.append(self.vec_enc(symlog(vec)))
        for k in self.image_keys:
            img = obs[k]
            lead = img.shape[:-3]
            parts.append(self.img_encs[k](img.reshape(-1, *img.shape[-3:])).view(*lead, -1))
        return torch.cat(parts, -1)

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict, dict]:
        """batch: {name: [T, B, ...]} with `action` (the action before each step). Returns the
        mean loss over steps burn_in..T-1, the posterior states [T, B, ...] (all T steps, for
        imagination) and metrics. Updates the running vector scale, if any, with the batch
        first: call it on training batches only."""
        c = self.config
        steps = batch["reward"].shape[0]
        if c.burn_in >= steps:
            raise ValueError(f"burn_in {c.burn_in} leaves nothing of a {steps}-step sequence")
        self.two_hot.to(batch["reward"].device)
        if self.vec_scale is not None:
            self.vec_scale.update(torch.cat([batch[k] for k in self.vector_keys], -1))
        embed = self.encode(batch)
        # the scan over time in float32 even under bfloat16 autocast unless c.scan_autocast: at 16
        # sequences per step its matmuls are small, and eager the casts cost more than they gain
        scan_inputs = (embed, batch["action"])
        scan_precision = contextlib.nullcontext()
        if not c.scan_autocast:
            scan_precision = torch.autocast(embed.device.type, enabled=False)
            scan_inputs = tuple(x.float() for x in scan_inputs)
        with scan_precision:
            posts, priors = self.rssm.observe(*scan_inputs, batch["is_first"])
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
            target = symlog(self.vectors(batch))
            losses["vector"] = ((self.vec_dec(feat).float() - target) ** 2).sum(-1)
        for k in self.image_keys:
            img = batch[k]
            pred = self.img_decs[k](feat.reshape(-1, feat.shape[-1])).view(img.shape)
            losses[k] = ((pred - img) ** 2).sum((-3, -2, -1))
        reward_logits = self.reward_head(feat)
        losses["reward"] = self.two_hot.loss(reward_logits, self.reward_target(batch))
        losses["continue"] = F.binary_cross_entropy_with_logits(
            self.cont_head(feat)[..., 0].float(), self.continue_target(batch), reduction="none"
        )
        # the first burn_in steps start from a zero state mid-episode: not trained on
        losses = {k: v[c.burn_in :] for k, v in losses.items()}
        total = sum(v.mean() for v in losses.values())
        metrics = {f"wm/{k}": v.mean().detach() for k, v in losses.items()}
        metrics["wm/kl_dyn"] = dyn[c.burn_in :].mean().detach()
        metrics["wm/kl_rep"] = rep[c.burn_in :].mean().detach()
        metrics.update(self._completion_metrics(reward_logits, batch["reward"]))
        return total, posts, metrics

    @torch.no_grad()
    def _completion_metrics(self, reward_logits: torch.Tensor, reward: torch.Tensor) -> dict:
        """The reward head's mean prediction (env units: reward_offset taken off) at the steps
        burn_in.. whose real reward exceeds diag_reward_threshold, their true mean and their
        count; NaN (not reported, see `MetricMeans`) where there are none. 0-dim tensors, read
        without a host synchronisation."""
        c = self.config
        reward = reward[c.burn_in :].float()
        hits = (reward > c.diag_reward_threshold).float()
        count = hits.sum()
        pred = self.two_hot.mean(reward_logits[c.burn_in :].detach()) - c.reward_offset
        none = torch.full_like(count, math.nan)
        return {
            "wm/reward_pred_completion": torch.where(count > 0, (pred * hits).sum() / count, none),
            "wm/reward_true_completion": torch.where(
                count > 0, (reward * hits).sum() / count, none
            ),
            "wm/completion_steps": torch.where(count > 0, count, none),
        }
