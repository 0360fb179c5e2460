"""Actor-critic in imagination (DreamerV3): roll the world model forward from replayed posterior
states with the actor, compute lambda-returns from predicted rewards, continues and critic values,
and train the critic (two-hot regression with a slow-critic regulariser) and the actor with
percentile-normalised returns and an entropy bonus.

Two actor gradients (`actor_grad`): "reinforce" (the 2025 reference: score-function gradient of
the normalised advantage) and "dynamics" (the 2023 reference's choice for continuous actions:
backpropagate the normalised lambda-return through the frozen world model's imagined rollout).
"reinforce" is the default. "dynamics" learned the point-mass test env in fewer updates, but on
the push task it exploited the world model's errors (imagined rewards far above the real ones).

Replay value loss (`replay_value_scale`, the reference's `repval`, off by default): the critic is
also regressed on lambda-returns of the real replayed rewards, bootstrapped by the imagination
returns, so it sees real returns and not only imagined ones. With replayed sequences given,
`loss` also reports the critic's calibration against the real rewards (`diag/*`)."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from aerialpush.agent.distributions import TWO_HOT_SPACES, BoundedNormal, make_two_hot
from aerialpush.agent.networks import mlp
from aerialpush.agent.returns import ReturnNormalizer, lambda_returns, replay_lambda_returns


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
    # critic's two-hot: "symlog" (2023 reference, decodes symexp(E[symlog v]): biased towards
    # the median for uncertain returns) | "raw" (2024+ reference's symexp_twohot, decodes E[v])
    two_hot_space: str = "symlog"
    # weight of the replay value loss (reference: 0.3); 0: off. The critic is then also trained
    # on lambda-returns of the real rewards of the replayed imagination starts (the last
    # imagine_starts states of each sequence, or all), bootstrapped by their imagination returns
    replay_value_scale: float = 0.0

    def __post_init__(self):
        if self.actor_grad not in ("dynamics", "reinforce"):
            raise ValueError(
                f"actor_grad must be 'dynamics' or 'reinforce', got {self.actor_grad!r}"
            )
        if self.two_hot_space not in TWO_HOT_SPACES:
            raise ValueError(
                f"two_hot_space must be one of {', '.join(TWO_HOT_SPACES)}, "
                f"got {self.two_hot_space!r}"
            )
        if self.replay_value_scale < 0:
            raise ValueError(f"replay_value_scale must be >= 0, got {self.replay_value_scale}")


class Behavior(nn.Module):
    def __init__(self, feat_dim: int, action_dim: int, config: BehaviorConfig | None = None):
        super().__init__()
        self.config = c = config or BehaviorConfig()
        self.actor = mlp(feat_dim, 2 * action_dim, c.layers, c.units)
        self.critic = mlp(feat_dim, c.bins, c.layers, c.units)
        nn.init.zeros_(self.critic[-1].weight)
        nn.init.zeros_(self.critic[-1].bias)
        self.slow_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.two_hot = make_two_hot(c.two_hot_space, c.bins)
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

    def loss(
        self,
        world_model,
        posts: dict[str, torch.Tensor],
        replay: dict[str, torch.Tensor] | None = None,
    ):
        """posts: posterior states [T, B, ...] from the world model (detached here). replay:
        optional {reward, is_terminal, is_first, is_last} [T, B] of the same steps, the reward
        in the reward head's units (reward_offset included); needed by the replay value loss,
        and used for the calibration metrics. Returns (actor loss, critic loss, metrics)."""
        c = self.config
        self.two_hot.to(posts["deter"].device)
        metrics = {}
        if replay is not None:
            metrics.update(self.calibration(world_model, posts, replay))
        batch = posts["deter"].shape[1]
        if c.imagine_starts > 0:
            posts = {k: v[-c.imagine_starts :] for k, v in posts.items()}
            if replay is not None:
                replay = {k: v[-c.imagine_starts :] for k, v in replay.items()}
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
        critic_loss = critic_loss.mean()
        if c.replay_value_scale > 0:
            if replay is None:
                raise ValueError("replay_value_scale > 0 needs the replayed sequences")
            # the imagination return from each start, [K, B] as the starts were [K * B]
            bootstrap = returns[0].view(-1, batch)
            replay_loss, replay_return = self.replay_value_loss(
                world_model.rssm.feat(posts).detach(), replay, bootstrap
            )
            critic_loss = critic_loss + c.replay_value_scale * replay_loss
            metrics["ac/replay_value_loss"] = replay_loss.detach()
            metrics["ac/replay_return"] = replay_return
        metrics.update(
            {
                "ac/return": returns.mean().detach(),
                "ac/value": values.mean().detach(),
                "ac/return_scale": scale.detach().float(),
                "ac/entropy": dist.entropy().mean().detach(),
                "ac/imagined_reward": rewards.mean().detach(),
            }
        )
        std = dist.std.detach().reshape(-1, dist.std.shape[-1]).mean(0)
        metrics.update({f"ac/std/{i}": std[i] for i in range(std.shape[0])})
        return actor_loss, critic_loss, metrics

    def replay_value_loss(
        self, feat: torch.Tensor, replay: dict[str, torch.Tensor], bootstrap: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The reference's replay value loss on replayed states feat [K, B, F] (detached) with
        their replay entries [K, B] and bootstrap values [K, B] (the imagination return from
        each state): mean over the K - 1 states with a target of
        (1 - boundary) [CE(v, R) + slow_critic_reg CE(v, slow critic's value)], R the
        lambda-return of the real rewards (see `replay_lambda_returns`, which also defines the
        boundary mask). Returns (loss, mean R)."""
        c = self.config
        with torch.no_grad():
            target, weight = replay_lambda_returns(
                replay["reward"].float(),
                replay["is_terminal"],
                replay["is_first"],
                replay["is_last"],
                bootstrap.detach().float(),
                c.lam,
                c.gamma,
            )
            slow_target = self.value(feat[:-1], slow=True)
        logits = self.critic(feat[:-1])
        loss = weight * (
            self.two_hot.loss(logits, target)
            + c.slow_critic_reg * self.two_hot.loss(logits, slow_target)
        )
        return loss.mean(), (target * weight).sum() / weight.sum().clamp_min(1.0)

    @torch.no_grad()
    def calibration(
        self, world_model, posts: dict[str, torch.Tensor], replay: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """The critic against real rewards on every replayed posterior state [T, B]:
        G_t = the discounted sum of the real rewards (reward head's units) from t to the end of
        the window or the episode, plus gamma^n times the critic's value where it is cut (0 after
        a termination): `replay_lambda_returns` with lam = 1 and the critic as bootstrap.
        diag/critic_bias = mean of V(s_t) - G_t over the states t < T - 1 whose next step is in
        the same episode. A critic off by a constant e shows as e (1 - gamma^n), n <= T - 1 real
        steps (at most 17 % of e for T = 64, gamma 0.997); an error that depends on the state
        (under-valued completions) shows in full."""
        values = self.value(world_model.rssm.feat(posts))
        mc_return, weight = replay_lambda_returns(
            replay["reward"].float(),
            replay["is_terminal"],
            replay["is_first"],
            replay["is_last"],
            values.float(),
            1.0,
            self.config.gamma,
        )
        count = weight.sum().clamp_min(1.0)
        value = (values[:-1] * weight).sum() / count
        target = (mc_return * weight).sum() / count
        return {
            "diag/critic_value": value,
            "diag/real_return": target,
            "diag/critic_bias": value - target,
        }

    @torch.no_grad()
    def update_slow_critic(self) -> None:
        d = self.config.slow_critic_decay
        for slow, fast in zip(self.slow_critic.parameters(), self.critic.parameters(), strict=True):
            slow.mul_(d).add_(fast, alpha=1 - d)
