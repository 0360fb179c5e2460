"""`PPO`: the learner. `observe(obs)` is its whole interface to an env loop: it takes each
observation dict of a PushEnv-contract env (`state`, `reward`, `is_first`, `is_last`,
`is_terminal`, batch first), records it, updates the networks whenever a rollout of
`rollout_steps` steps per env is complete, and returns the next actions in [-1, 1].

    obs = env.reset()
    while training:
        obs = env.step(learner.observe(obs))
"""

from __future__ import annotations

import math

import torch

from aerialpush.ppo.actor_critic import ActorCritic
from aerialpush.ppo.config import PPOConfig
from aerialpush.ppo.loss import ppo_loss
from aerialpush.ppo.normalise import ReturnScaler, RunningMeanStd
from aerialpush.ppo.rollout import Rollout

INPUT_KEY = "state"


class PPO:
    """obs_space: {name: (per-env shape, dtype)}; only `state` [D] is used (an image entry is an
    error: this learner is state only). Actions [N, action_dim] in [-1, 1]."""

    def __init__(
        self,
        obs_space: dict,
        action_dim: int,
        num_envs: int,
        config: PPOConfig | None = None,
        device: str = "cpu",
        seed: int = 0,
    ):
        self.config = cfg = config or PPOConfig()
        if cfg.precision == "auto":
            raise ValueError("ppo.precision='auto' is resolved by the training config first")
        images = [k for k, (shape, _) in obs_space.items() if len(shape) > 1]
        if images:
            raise ValueError(f"PPO is state only; the observation has images {images}")
        (obs_dim,) = obs_space[INPUT_KEY][0]
        self.obs_dim, self.action_dim, self.num_envs = obs_dim, action_dim, num_envs
        self.device = torch.device(device)
        self.model = ActorCritic(obs_dim, action_dim, cfg.hidden, cfg.init_log_std).to(self.device)
        # compiled: fused Adam (one kernel over all parameters) and the minibatch loss as one
        # graph forward and backward, its batch size symbolic (the valid rows vary per rollout)
        adam = {"fused": True} if cfg.compile else {}
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.lr, eps=1e-5, **adam)
        self.minibatch_loss = (
            torch.compile(self._minibatch_loss, dynamic=True)
            if cfg.compile
            else self._minibatch_loss
        )
        self.obs_norm = RunningMeanStd((obs_dim,), clip=cfg.obs_clip)
        self.reward_scaler = ReturnScaler(num_envs, cfg.gamma)
        self.rollout = Rollout(cfg.rollout_steps, num_envs, obs_dim, action_dim, self.device)
        self.generator = torch.Generator().manual_seed(seed)  # minibatch shuffles
        self.updates = 0  # completed rollout updates
        self.last_metrics: dict[str, float] = {}

    # ------------------------------------------------------------------ acting
    def autocast(self):
        """The mixed-precision context of the networks' forward passes (PPOConfig.precision)."""
        return torch.autocast(
            self.device.type, dtype=torch.bfloat16, enabled=self.config.precision == "bf16"
        )

    def normalise(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """obs[`state`] [N, D] -> normalised float32 [N, D] on the learner's device."""
        state = obs[INPUT_KEY].to(self.device)
        return self.obs_norm.normalise(state) if self.config.normalise_obs else state.float()

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor], explore: bool = False) -> torch.Tensor:
        """Actions [N, A] in [-1, 1] (CPU): the policy's mean, or a sample with explore. Leaves
        the statistics and the rollout alone (evaluation, rendering)."""
        with self.autocast():
            dist = self.model.policy(self.normalise(obs))
        raw = dist.sample() if explore else dist.mean
        return ActorCritic.env_action(raw).cpu()

    def recurrent_actor(self, num_envs: int, noise=None) -> PPOActor:
        """The policy for `num_envs` envs, as a Dreamer agent's `recurrent_actor` (this policy
        keeps no per-env state). `noise`: None for torch's global generator when sampling, or
        per-env streams whose `normal(shape)` gives [num_envs, *shape] (evaluation)."""
        return PPOActor(self, noise)

    @torch.no_grad()
    def observe(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Record an env observation (the outcome of the previous actions), update when the
        rollout is complete, and return exploring actions [N, A] in [-1, 1] (CPU)."""
        cfg = self.config
        is_first = obs["is_first"].to(self.device).bool()
        is_last = obs["is_last"].to(self.device).bool()
        is_terminal = obs["is_terminal"].to(self.device).bool()
        if cfg.bootstrap_terminations:
            is_terminal = torch.zeros_like(is_terminal)
        if cfg.normalise_obs:
            self.obs_norm.update(obs[INPUT_KEY])
        reward = obs["reward"].to(self.device).float()
        if cfg.scale_rewards:
            self.reward_scaler.update(reward, is_first)
            reward = self.reward_scaler.scale(reward)
        state = self.normalise(obs)
        with self.autocast():
            value = self.model.value(state)
        if self.rollout.position > 0:
            self.rollout.add_outcome(reward, is_last, is_terminal)
        if self.rollout.full:
            with torch.enable_grad():
                self.last_metrics = self.update(value)
            self.rollout.clear()
        with self.autocast():
            dist = self.model.policy(state)
        raw_action = dist.sample()
        self.rollout.add(state, raw_action, dist.log_prob(raw_action).sum(-1), value, is_last)
        return ActorCritic.env_action(raw_action).cpu()

    # ------------------------------------------------------------------ learning
    def update(self, last_value: torch.Tensor) -> dict[str, float]:
        """`epochs` passes of `minibatches` Adam steps over the complete rollout; last_value [N]
        is the value of the observation after its last row. Returns mean metrics."""
        cfg, rollout = self.config, self.rollout
        advantages, returns = rollout.advantages(last_value, cfg.gamma, cfg.lam)
        valid = rollout.valid.flatten()
        index = torch.nonzero(valid).flatten().cpu()  # rows that are transitions of the policy
        flat = {
            "obs": rollout.obs.flatten(0, 1),
            "raw_actions": rollout.raw_actions.flatten(0, 1),
            "log_probs": rollout.log_probs.flatten(),
            "values": rollout.values.flatten(),
            "advantages": advantages.flatten(),
            "returns": returns.flatten(),
        }
        sums: dict[str, torch.Tensor] = {}
        count = 0
        size = max(1, math.ceil(len(index) / cfg.minibatches))
        stop = False
        for _ in range(cfg.epochs):
            order = index[torch.randperm(len(index), generator=self.generator)]
            for start in range(0, len(order), size):
                batch = {k: v[order[start : start + size].to(self.device)] for k, v in flat.items()}
                metrics = self._minibatch_step(batch)
                for key, value in metrics.items():
                    sums[key] = sums[key] + value if key in sums else value
                count += 1
                if cfg.target_kl and float(metrics["ppo/approx_kl"]) > cfg.target_kl:
                    stop = True
                    break
            if stop:
                break
        self.updates += 1
        keys = list(sums)
        means = (torch.stack([sums[k] for k in keys]) / max(count, 1)).tolist()  # one read
        out = dict(zip(keys, means, strict=True))
        explained = 1.0 - (returns - rollout.values)[rollout.valid].var() / returns[
            rollout.valid
        ].var().clamp(min=1e-8)
        out.update(
            {
                "ppo/minibatch_steps": float(count),
                "ppo/explained_variance": float(explained),
                "ppo/action_std": float(self.model.log_std.detach().exp().mean()),
                "ppo/reward_scale": float((self.reward_scaler.stats.var + 1e-8).sqrt()),
            }
        )
        return out

    def _minibatch_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """One minibatch (each entry [B, ...]) -> the loss to minimise and its metrics (0-dim
        tensors, `ppo/` names). Compiled as one graph with `compile`."""
        cfg = self.config
        advantages = batch["advantages"]
        if cfg.normalise_advantages and advantages.numel() > 1:  # one sample has no std
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        with self.autocast():
            dist = self.model.policy(batch["obs"])
            values = self.model.value(batch["obs"])
        loss = ppo_loss(
            log_prob=dist.log_prob(batch["raw_actions"]).sum(-1),
            old_log_prob=batch["log_probs"],
            advantages=advantages,
            values=values,
            old_values=batch["values"],
            returns=batch["returns"],
            entropy=dist.entropy().sum(-1),
            clip=cfg.clip,
            value_clip=cfg.value_clip,
            value_coef=cfg.value_coef,
            entropy_coef=cfg.entropy_coef,
        )
        return loss.total, loss.metrics()

    def _minibatch_step(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One Adam step on a minibatch; its metrics as 0-dim tensors (no host read)."""
        cfg = self.config
        total, metrics = self.minibatch_loss(batch)
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        params = list(self.model.parameters())
        if cfg.max_grad_norm:
            norm = torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm, foreach=True)
        else:
            norm = torch.nn.utils.get_total_norm([p.grad for p in params], foreach=True)
        self.optimizer.step()
        return {**metrics, "ppo/grad_norm": norm.detach()}

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Networks, optimiser and normaliser statistics: tensors and plain containers only
        (loadable with `torch.load(weights_only=True)`)."""
        return {
            "model": self.model.state_dict(),
            "model_opt": self.optimizer.state_dict(),
            "obs_norm": self.obs_norm.state_dict(),
            "reward_scaler": self.reward_scaler.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict, optimizers: bool = True) -> None:
        """Load `state_dict()` output; optimizers=False for a weights-only snapshot."""
        self.model.load_state_dict(state["model"])
        self.obs_norm.load_state_dict(state["obs_norm"])
        self.reward_scaler.load_state_dict(state["reward_scaler"])
        self.updates = int(state.get("updates", 0))
        if optimizers:
            self.optimizer.load_state_dict(state["model_opt"])


class PPOActor:
    """`act(obs, explore)`: the learner's policy mean, or with explore a sample whose noise comes
    from `noise` (per-env streams; None: torch's global generator), clamped to [-1, 1]."""

    def __init__(self, learner: PPO, noise=None):
        self.learner, self.noise = learner, noise

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor], explore: bool = False) -> torch.Tensor:
        if not explore or self.noise is None:
            return self.learner.act(obs, explore)
        with self.learner.autocast():
            dist = self.learner.model.policy(self.learner.normalise(obs))
        eps = self.noise.normal(dist.mean.shape[1:]).to(dist.mean)
        return ActorCritic.env_action(dist.mean + dist.stddev * eps).cpu()
