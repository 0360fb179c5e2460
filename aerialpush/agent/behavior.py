"""Actor-critic in imagination (DreamerV3): roll the world model forward from replayed posterior
states with the actor, compute lambda-returns from predicted rewards, continues and critic values,
and train the critic (two-hot regression with a slow-critic regulariser) and the actor with
percentile-normalised returns and an entropy bonus.

Two actor gradients (`actor_grad`): "reinforce" (the 2025 reference: score-function gradient of
the normalised advantage) and "dynamics" (the 2023 reference's choice for continuous actions:
backpropagate the normalised lambda-return through the frozen world model's imagined rollout).
"reinforce" is the default. "dynamics" learned the point-mass test env in fewer updates, but on
the push task it exploited the world model's errors (imagined rewards far above the real ones)."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from aerialpush.agent.distributions import BoundedNormal, TwoHot
from aerialpush.agent.networks import mlp
from aerialpush.agent.returns import ReturnNormalizer, lambda_returns


@dataclass(frozen=True)
class BehaviorConfig:
    horizon: int = 15
    gamma: float = 0.997
    lam: float = 0.95
    entropy: float = 3e-4
    slow_critic_decay: float = 0.98  # EMA of the slow critic, updated every train step
    slow_critic_reg: float = 1.0  # weight of the regulariser towards the slow critic
    units: int = 64
    layers: int = 2
    bins: int = 255
    imagine_starts: int = 0  # 0: imagine from every replayed state; K > 0: the last K per sequence
    actor_grad: str = "reinforce"  # "reinforce" | "dynamics"

    def __post_init__(self):
        if self.actor_grad not in ("dynamics", "reinforce"):
            raise ValueError(
                f"actor_grad must be 'dynamics' or 'reinforce', got {self.actor_grad!r}"
            )


class Behavior(nn.Module):
    def __init__(self, feat_dim: int, action_dim: int, config: BehaviorConfig | None = None):
        super().__init__()
        self.config = c = config or BehaviorConfig()
        self.actor = mlp(feat_dim, 2 * action_dim, c.layers, c.units)
        self.critic = mlp(feat_dim, c.bins, c.layers, c.units)
        nn.init.zeros_(self.critic[-1].weight)
        nn.init.zeros_(self.critic[-1].bias)
        self.slow_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.two_hot = TwoHot(c.bins)
        self.normalizer = ReturnNormalizer()

    def policy(self, feat: torch.Tensor) -> BoundedNormal:
        raw_mean, raw_std = self.actor(feat).chunk(2, -1)
        return BoundedNormal(raw_mean, raw_std)

    def value(self, feat: torch.Tensor, slow: bool = False) -> torch.Tensor:
        return self.two_hot.mean((self.slow_critic if slow else self.critic)(feat))

    def imagine(self, world_model, start: dict[str, torch.Tensor], grad: bool = False):
        """Roll out `horizon` steps from start states [B, ...]; with grad, the rollout is
        differentiable with respect to the actions (reparameterised samples). Returns feats
        [H + 1, B, F], actions [H, B, A] (unclipped samples), rewards [H, B], continues [H, B]."""
        rssm = world_model.rssm
        state = start
        feats, actions = [rssm.feat(state)], []
        with torch.set_grad_enabled(grad):
            for _ in range(self.config.horizon):
                action = self.policy(feats[-1].detach()).sample_raw()
                state = rssm.img_step(state, action.clamp(-1.0, 1.0))
                feats.append(rssm.feat(state))
                actions.append(action)
            feat = torch.stack(feats)
            rewards = world_model.two_hot.mean(world_model.reward_head(feat[1:]))
            continues = torch.sigmoid(world_model.cont_head(feat[1:])[..., 0])
        return feat, torch.stack(actions), rewards, continues

    def loss(self, world_model, posts: dict[str, torch.Tensor]):
        """posts: posterior states [T, B, ...] from the world model (detached here)."""
        c = self.config
        self.two_hot.to(posts["deter"].device)
        if c.imagine_starts > 0:
            posts = {k: v[-c.imagine_starts :] for k, v in posts.items()}
        start = {k: v.detach().reshape(-1, *v.shape[2:]) for k, v in posts.items()}
        dynamics = c.actor_grad == "dynamics"
        feat, actions, rewards, continues = self.imagine(world_model, start, grad=dynamics)
        # In "dynamics" mode returns carry gradients to the actor through the rollout; the caller
        # restricts the backward pass to the actor's parameters (the model and critic stay fixed).
        with torch.set_grad_enabled(dynamics):
            values = self.value(feat)
            returns = lambda_returns(rewards, values, continues, c.lam, c.gamma)  # [H, B]
        with torch.no_grad():
            # weight of each imagined step: the probability that the episode is still running
            weights = torch.cumprod(
                torch.cat([torch.ones_like(continues[:1]), c.gamma * continues[:-1]]), 0
            ).detach()
            self.normalizer.update(returns)
            scale = self.normalizer.scale().to(returns.device)
            slow_target = self.value(feat[:-1].detach(), slow=True)
        dist = self.policy(feat[:-1].detach())
        if dynamics:
            objective = returns / scale
        else:
            objective = dist.log_prob(actions.detach()) * ((returns - values[:-1]) / scale).detach()
        actor_loss = -(weights * (objective + c.entropy * dist.entropy())).mean()
        returns, feat = returns.detach(), feat.detach()
        logits = self.critic(feat[:-1])
        critic_loss = weights * (
            self.two_hot.loss(logits, returns)
            + c.slow_critic_reg * self.two_hot.loss(logits, slow_target)
        )
        metrics = {
            "ac/return": returns.mean().item(),
            "ac/value": values.mean().item(),
            "ac/return_scale": float(scale),
            "ac/entropy": dist.entropy().mean().item(),
            "ac/imagined_reward": rewards.mean().item(),
        }
        return actor_loss, critic_loss.mean(), metrics

    @torch.no_grad()
    def update_slow_critic(self) -> None:
        d = self.config.slow_critic_decay
        for slow, fast in zip(self.slow_critic.parameters(), self.critic.parameters(), strict=True):
            slow.mul_(d).add_(fast, alpha=1 - d)
