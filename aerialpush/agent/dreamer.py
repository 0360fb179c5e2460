"""`Dreamer`: the agent that acts with a per-env recurrent state and trains its world model and
actor-critic on replayed sequences. It knows only the observation/action specs of its env.

Optimiser: Adam with gradient-norm clipping (the default, learning rates as in DreamerV3's 2023
release: model 1e-4, actor and critic 3e-5, no warm-up), or the reference's LaProp with adaptive
gradient clipping (`optimizer="laprop"`, aerialpush.agent.optim); either with an optional linear
warm-up of the learning rates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from aerialpush.agent.behavior import Behavior, BehaviorConfig
from aerialpush.agent.optim import LaProp, warmup_factor
from aerialpush.agent.world_model import WorldModel, WorldModelConfig


@dataclass(frozen=True)
class DreamerConfig:
    world_model: WorldModelConfig = field(default_factory=WorldModelConfig)
    behavior: BehaviorConfig = field(default_factory=BehaviorConfig)
    model_lr: float = 1e-4
    actor_lr: float = 3e-5
    critic_lr: float = 3e-5
    grad_clip: float = 100.0  # Adam: the gradients' global norm per network is clipped to this
    adam_eps: float = 1e-8
    # "adam" (norm clipping at grad_clip) | "laprop" (the reference's: RMS-normalised gradients
    # with momentum, each tensor's gradient clipped adaptively to `agc` times its norm)
    optimizer: str = "adam"
    agc: float = 0.3  # LaProp's adaptive clipping ratio (0: none)
    warmup: int = 0  # updates of linear learning-rate warm-up (reference: 1,000); 0: none
    # "bf16": forward passes under bfloat16 autocast (matmuls and convolutions in bfloat16,
    # parameters, optimiser and losses in float32), as the reference's bfloat16 compute;
    # "fp32": everything in float32
    precision: str = "fp32"
    # torch.compile the update: the world model's loss and the actor's and critic's losses in
    # imagination, each one graph forward and one backward (inductor on the CPU), fused Adam
    # steps, metrics kept as tensors (no host synchronisation inside an update). Compilation is
    # paid once per machine (inductor's disk cache). Its random draws (latent samples, actions)
    # come from inductor's generator, not torch's global one, so a run differs from the same
    # seed without it; with the draws made eager (tests), the losses and gradients agree.
    # "auto" (a training config's value, resolved before an agent is built): compile when the
    # planned run is long enough to repay the compilation (`TrainConfig.resolved`)
    compile: bool | str = False

    BOOL_OR_WORD = {"compile": ("auto",)}  # `--set agent.compile=auto` (config_io)

    def __post_init__(self):
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if not isinstance(self.compile, bool) and self.compile != "auto":
            raise ValueError(f"compile must be true, false or 'auto', got {self.compile!r}")
        if self.optimizer not in ("adam", "laprop"):
            raise ValueError(f"optimizer must be 'adam' or 'laprop', got {self.optimizer!r}")
        if self.warmup < 0 or self.agc < 0:
            raise ValueError(f"warmup and agc must be >= 0, got {self.warmup}, {self.agc}")


class Dreamer:
    def __init__(
        self,
        obs_space: dict,
        action_dim: int,
        num_envs: int,
        config: DreamerConfig | None = None,
        device: str = "cpu",
    ):
        self.config = c = config or DreamerConfig()
        if not isinstance(c.compile, bool):
            raise ValueError("agent.compile='auto' is resolved by the training config first")
        self.device = torch.device(device)
        self.action_dim = action_dim
        self.world_model = WorldModel(obs_space, action_dim, c.world_model).to(self.device)
        self.behavior = Behavior(self.world_model.rssm.feat_dim, action_dim, c.behavior).to(
            self.device
        )
        # the losses, as called by the update: compiled graphs or the modules' own methods
        self.world_model_loss = self.world_model.loss
        self.behavior_loss = self.behavior.loss
        if c.compile:
            # on a GPU the graphs are also captured as CUDA graphs (launch overhead, not FLOPs,
            # bounds an update of these small networks there)
            mode = "reduce-overhead" if self.device.type == "cuda" else None
            self.world_model_loss = torch.compile(self.world_model.loss, dynamic=False, mode=mode)
            self.behavior_loss = torch.compile(self.behavior.loss, dynamic=False, mode=mode)
        if c.optimizer == "laprop":
            optimizer = lambda params, lr: LaProp(params, lr=lr, agc=c.agc)  # noqa: E731
        else:
            adam = {"eps": c.adam_eps, "fused": True} if c.compile else {"eps": c.adam_eps}
            optimizer = lambda params, lr: torch.optim.Adam(params, lr=lr, **adam)  # noqa: E731
        self.model_opt = optimizer(self.world_model.parameters(), c.model_lr)
        self.actor_opt = optimizer(self.behavior.actor.parameters(), c.actor_lr)
        self.critic_opt = optimizer(self.behavior.critic.parameters(), c.critic_lr)
        self.optimizers = (self.model_opt, self.actor_opt, self.critic_opt)
        for group in (g for opt in self.optimizers for g in opt.param_groups):
            group["initial_lr"] = group["lr"]  # the warm-up's target (saved with the optimiser)
        self.updates = 0  # completed train_step calls (the warm-up's clock)
        self.num_envs = num_envs
        self.actor = self.recurrent_actor(num_envs)

    def recurrent_actor(self, num_envs: int, noise=None) -> RecurrentActor:
        """A policy with its own per-env recurrent state (training, evaluation, rendering);
        `noise` as in RecurrentActor."""
        return RecurrentActor(self, num_envs, noise)

    def act(self, obs: dict[str, torch.Tensor], explore: bool = True) -> torch.Tensor:
        """obs: {name: [N, ...]} with `is_first`; returns actions [N, A] in [-1, 1]. The recurrent
        state is kept per env and reset where is_first."""
        return self.actor.act(obs, explore)

    @property
    def state(self) -> dict[str, torch.Tensor]:
        return self.actor.state

    def state_dict(self) -> dict:
        """Networks, optimisers and the return normaliser: tensors and plain containers only."""
        return {
            "world_model": self.world_model.state_dict(),
            "behavior": self.behavior.state_dict(),
            "model_opt": self.model_opt.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "normalizer": self.behavior.normalizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict, optimizers: bool = True) -> None:
        self.world_model.load_state_dict(state["world_model"])
        self.behavior.load_state_dict(state["behavior"])
        self.behavior.normalizer.load_state_dict(state["normalizer"])
        self.updates = int(state.get("updates", 0))
        if optimizers:
            self.model_opt.load_state_dict(state["model_opt"])
            self.actor_opt.load_state_dict(state["actor_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])

    def autocast(self):
        """The mixed-precision context of the forward passes (see DreamerConfig.precision)."""
        return torch.autocast(
            self.device.type, dtype=torch.bfloat16, enabled=self.config.precision == "bf16"
        )

    def train_step(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One update of the world model, critic and actor on batch {name: [T, B, ...]}.
        Returns the metrics as 0-dim tensors on the agent's device (read them when logging: no
        host synchronisation happens inside the update); NaN marks a metric this batch does
        not report (e.g. the reward head at completions, when the batch has none)."""
        batch = {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}
        if self.config.compile and self.device.type == "cuda":
            torch.compiler.cudagraph_mark_step_begin()  # the previous update's outputs are done
        if self.config.warmup:
            factor = warmup_factor(self.updates, self.config.warmup)
            for group in (g for opt in self.optimizers for g in opt.param_groups):
                group["lr"] = group.setdefault("initial_lr", group["lr"]) * factor
        posts, metrics = self.update_world_model(batch)
        metrics.update(self.update_behavior(*self.behavior_inputs(batch, posts)))
        self.updates += 1
        return metrics

    def _clip(self, params) -> None:
        """Adam's global-norm clipping (LaProp clips each tensor inside its step)."""
        if self.config.optimizer == "adam":
            torch.nn.utils.clip_grad_norm_(params, self.config.grad_clip)

    def behavior_inputs(self, batch: dict[str, torch.Tensor], posts: dict[str, torch.Tensor]):
        """(posterior states, replay) for `update_behavior` from a batch and its posteriors.

        replay: what the critic learns from the real replay, rewards in the reward head's units
        (reward_offset included, as in the imagined rewards) and the episode flags; the
        cold-started first burn_in steps are not imagination starts either."""
        replay = {
            "reward": self.world_model.reward_target(batch),
            **{k: batch[k] for k in ("is_terminal", "is_first", "is_last")},
        }
        burn_in = self.config.world_model.burn_in
        if burn_in:
            posts = {k: v[burn_in:] for k, v in posts.items()}
            replay = {k: v[burn_in:] for k, v in replay.items()}
        return posts, replay

    def update_world_model(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[dict, dict[str, torch.Tensor]]:
        """One world-model step on a batch on the agent's device; returns the posterior states
        [T, B, ...] (the imagination starts) and metrics."""
        with self.autocast():
            model_loss, posts, metrics = self.world_model_loss(batch)
        self.model_opt.zero_grad(set_to_none=True)
        model_loss.backward()
        self._clip(self.world_model.parameters())
        self.model_opt.step()
        metrics["wm/loss"] = model_loss.detach()
        return posts, metrics

    def update_behavior(
        self, posts: dict[str, torch.Tensor], replay: dict[str, torch.Tensor] | None = None
    ) -> dict[str, torch.Tensor]:
        """One actor and critic step in imagination from posterior states [T, B, ...]; replay:
        the same steps' {reward, is_terminal, is_first, is_last} [T, B] (see Behavior.loss),
        required when behavior.replay_value_scale > 0."""
        with self.autocast():
            actor_loss, critic_loss, metrics = self.behavior_loss(self.world_model, posts, replay)
        self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        actor = list(self.behavior.actor.parameters())
        critic = list(self.behavior.critic.parameters())
        if self.config.compile and self.config.behavior.actor_grad == "reinforce":
            # one backward through the compiled graph: with the score-function gradient the
            # actor's loss reaches only the actor and the critic's only the critic
            (actor_loss + critic_loss).backward(inputs=actor + critic)
        else:
            # each loss reaches only its own network (the actor's may flow through the model)
            actor_loss.backward(inputs=actor, retain_graph=self.config.compile)
            critic_loss.backward(inputs=critic)
        self._clip(actor)
        self._clip(critic)
        self.actor_opt.step()
        self.critic_opt.step()
        self.behavior.update_slow_critic()
        metrics["ac/actor_loss"] = actor_loss.detach()
        metrics["ac/critic_loss"] = critic_loss.detach()
        return metrics


class RecurrentActor:
    """Filters observations through the world model's posterior and acts with the policy; one
    recurrent state per env, reset where `is_first`.

    noise: where the latent samples and explore noise come from: None for torch's global
    generator, or per-env streams, an object whose `uniform(shape)` and `normal(shape)` return
    [num_envs, *shape] tensors, each env's row from its own stream (evaluation:
    aerialpush.random_streams.RandomStreams, so an env acts the same in any batch)."""

    def __init__(self, agent: Dreamer, num_envs: int, noise=None):
        self.agent = agent
        self.noise = noise
        self.state = agent.world_model.rssm.initial(num_envs, agent.device)
        self.prev_action = torch.zeros(num_envs, agent.action_dim, device=agent.device)

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor], explore: bool = True) -> torch.Tensor:
        agent = self.agent
        inputs = {k: obs[k].to(agent.device) for k in agent.world_model.input_keys}
        is_first = obs["is_first"].to(agent.device).bool()
        with agent.autocast():
            embed = agent.world_model.encode(inputs)
            self.state, _ = agent.world_model.rssm.obs_step(
                self.state, self.prev_action, embed, is_first, self.noise
            )
            dist = agent.behavior.policy(agent.world_model.rssm.feat(self.state))
            if not explore:
                action = dist.mode()
            elif self.noise is None:
                action = dist.sample()
            else:
                eps = self.noise.normal(dist.mean.shape[1:]).to(dist.mean)
                action = (dist.mean + dist.std * eps).clamp(-1.0, 1.0)
        self.prev_action = action
        return action.cpu()
