"""`PPOConfig`: the learner's hyperparameters (the number of envs is the env's: EnvConfig.num_envs)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class PPOConfig:
    rollout_steps: int = 32  # env steps per env between updates (a rollout is [T, N])
    epochs: int = 5  # passes over each rollout
    minibatches: int = 4  # per epoch; each holds T N / minibatches samples
    clip: float = 0.2  # policy ratio clip range epsilon: ratio in [1 - clip, 1 + clip]
    value_clip: float = (
        0.0  # clip of the value change per update, in normalised return units; 0 = off
    )
    gamma: float = 0.99  # discount per env step (0.1 s on PushEnv: horizon ~10 s)
    lam: float = 0.95  # GAE lambda
    value_coef: float = 0.5  # weight of the value loss
    entropy_coef: float = 0.0  # weight of the entropy bonus (nats)
    lr: float = 3e-4  # Adam learning rate, actor and critic
    max_grad_norm: float = 1.0  # global gradient norm clip; 0 = off
    hidden: tuple[int, ...] = (256, 256)  # units of the actor's and the critic's hidden layers
    init_log_std: float = -0.5  # initial log standard deviation of the policy (per action dim)
    normalise_advantages: bool = True  # per minibatch, zero mean and unit std
    normalise_obs: bool = True  # running mean/std of the state, clipped to +-obs_clip
    obs_clip: float = 10.0  # in standard deviations
    scale_rewards: bool = True  # divide rewards by the running std of the discounted return
    target_kl: float = 0.0  # stop an update's epochs once the approximate KL exceeds it; 0 = off
    # treat the env's terminations as time limits (bootstrap from the last observation's value):
    # with every navigation reward negative, a true terminal makes crashing the best return
    bootstrap_terminations: bool = False
    # the minibatch loss and its gradient compiled by torch.compile (inductor on the CPU), Adam
    # fused, metrics kept as tensors and read once per update
    compile: bool = False
    # "bf16": the networks' forward passes under bfloat16 autocast (matrix products in bfloat16,
    # accumulated in float32; the means, values, log-probabilities and losses in float32), when
    # acting and in the update alike, so that a rollout's log-probabilities are the update's own;
    # "auto" (a training config's value, resolved before a learner is built): bf16 where the
    # device multiplies bfloat16 natively (aerialpush.runs.hardware.native_bf16), else fp32
    precision: str = "fp32"

    def __post_init__(self):
        for name in ("rollout_steps", "epochs", "minibatches"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not 0.0 < self.clip < 1.0:
            raise ValueError(f"clip must be in (0, 1), got {self.clip!r}")
        if not (0.0 <= self.gamma <= 1.0 and 0.0 <= self.lam <= 1.0):
            raise ValueError("gamma and lam must be in [0, 1]")
        if self.value_clip < 0 or self.max_grad_norm < 0 or self.target_kl < 0 or self.lr <= 0:
            raise ValueError("value_clip, max_grad_norm and target_kl must be >= 0, lr > 0")
        if self.precision not in ("fp32", "bf16", "auto"):
            raise ValueError(f"precision must be 'fp32', 'bf16' or 'auto', got {self.precision!r}")
        if not isinstance(self.compile, bool):
            raise ValueError(f"compile must be true or false, got {self.compile!r}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(
                f"hidden must be a non-empty tuple of positive sizes, got {self.hidden!r}"
            )

    def replace(self, **changes) -> PPOConfig:
        return dataclasses.replace(self, **changes)
