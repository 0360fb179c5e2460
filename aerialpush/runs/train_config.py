"""`TrainConfig`: everything a training run needs (env, agent, loop, logging, evaluation), and
the named presets `debug`, `cpu` (the default) and `paper`, for DreamerV3 (the default
algorithm) or PPO (`preset(name, algo="ppo")`: the preset's block, then its PPO block).

Step counts are env steps summed over the batched envs (16 envs x 1 step = 16 env steps).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from aerialpush.agent.dreamer import DreamerConfig
from aerialpush.config import EnvConfig
from aerialpush.config_io import apply_overrides
from aerialpush.ppo.config import PPOConfig
from aerialpush.runs.hardware import native_bf16

PREFILL_POLICIES = ("random", "scripted")
ALGOS = ("dreamer", "ppo")


@dataclass(frozen=True)
class TrainConfig:
    preset: str = "cpu"
    env: EnvConfig = field(default_factory=lambda: EnvConfig(num_envs=16, depth=False))
    algo: str = "dreamer"  # "dreamer" (DreamerV3, `agent`) | "ppo" (state only, `ppo`)
    agent: DreamerConfig = field(default_factory=DreamerConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    seed: int = 0  # torch, replay sampling and env seed
    steps: int = 1_000_000  # env steps to train for (prefill included)
    hours: float = 0.0  # wall-clock budget in hours; 0 = no limit
    device: str = "cpu"  # "cpu" | "cuda" (the agent's device; the env follows env.sim.arch)
    torch_threads: int = 0  # 0: torch's default
    batch: int = 16  # sequences per update
    seq_len: int = 64  # steps per sequence
    train_every: int = 16  # env steps collected per update (replay ratio = batch seq_len / this)
    replay_capacity: int = 1_000_000  # env steps kept (oldest dropped)
    replay_on_device: bool = False  # keep replay on `device` (a GPU's memory), not the CPU's
    prefill_policy: str = (
        "random"  # "random" | "scripted" (privileged controller, docs/spec.md section 9 baseline)
    )
    prefill_steps: int = 2_048  # env steps collected with the prefill policy before any update
    prefill_action_noise: float = 0.3  # std of Gaussian noise on scripted prefill actions
    prefill_noisy_fraction: float = 0.25  # of the envs, that get that noise (the rest: none)
    log_every: float = 30.0  # s between metric records
    eval_every: int = 100_000  # env steps between evaluations; 0 = never
    eval_envs: int = 2  # per friction and task
    eval_seconds: float = 100.0  # s, evaluation episode length
    eval_frictions: tuple[float, ...] = (0.2, 0.4, 0.6)
    checkpoint_every: float = 600.0  # s between checkpoints (one is also written at the end)

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        if self.algo == "ppo" and self.env.depth:
            raise ValueError("PPO is state only: set env.depth=false")
        if self.prefill_policy not in PREFILL_POLICIES:
            raise ValueError(
                f"prefill policy must be one of {', '.join(PREFILL_POLICIES)}, "
                f"got {self.prefill_policy!r}"
            )
        if self.device not in ("cpu", "cuda"):
            raise ValueError(f"device must be 'cpu' or 'cuda', got {self.device!r}")
        for name in ("steps", "batch", "seq_len", "train_every", "replay_capacity"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.prefill_steps < 0 or self.hours < 0 or self.eval_every < 0 or self.eval_envs < 1:
            raise ValueError("prefill_steps, hours and eval_every must be >= 0, eval_envs >= 1")
        if self.replay_capacity // self.env.num_envs < self.seq_len:
            raise ValueError(
                f"replay_capacity {self.replay_capacity} holds fewer than seq_len {self.seq_len} "
                f"steps per env for {self.env.num_envs} envs"
            )

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def planned_updates(self) -> float:
        """DreamerV3 updates the run is planned for: its env steps after the prefill, one update
        per `train_every`, capped by its hours at 2 updates/s (the eager rate on one CPU core)."""
        updates = max(self.steps - self.prefill_steps, 0) / self.train_every
        return min(updates, self.hours * 3600.0 * 2.0) if self.hours else updates

    def resolved(self) -> TrainConfig:
        """This config with its "auto" settings decided. `agent.compile`: compiled when the run is
        planned for at least AUTO_COMPILE_UPDATES updates (compilation costs ~1 min from
        inductor's disk cache, ~6 min without it; the compiled update is 1.5-1.8x faster on the
        CPU), so a short run such as the quick start's stays eager. `ppo.precision`: bfloat16
        where the device multiplies it natively (2.4x PPO's update on an AVX-512 BF16 CPU)."""
        config = self
        if config.agent.compile == "auto":
            compile_ = config.planned_updates() >= AUTO_COMPILE_UPDATES
            config = config.replace(agent=dataclasses.replace(config.agent, compile=compile_))
        if config.ppo.precision == "auto":
            precision = "bf16" if native_bf16(config.device) else "fp32"
            config = config.replace(ppo=config.ppo.replace(precision=precision))
        return config


AUTO_COMPILE_UPDATES = 3000


def model_size_block(deter: int, hidden: int, groups: int, classes: int, units: int, cnn: int):
    """The override block of a model size: RSSM (deter, hidden, latents groups x classes), MLP
    units of every head and of the actor-critic, and the CNN's first-layer channels."""
    return (
        f"agent.world_model.rssm.deter={deter}",
        f"agent.world_model.rssm.hidden={hidden}",
        f"agent.world_model.rssm.groups={groups}",
        f"agent.world_model.rssm.classes={classes}",
        f"agent.world_model.units={units}",
        f"agent.world_model.cnn_depth={cnn}",
        f"agent.behavior.units={units}",
    )


# Learning rates: the reference's (model 1e-4, actor/critic 3e-5) are tuned for replay ratios
# of 512 and long runs; at the CPU default's budget of ~10^4 updates they barely move a
# zero-initialised two-hot critic, so the small presets use 3x-10x larger rates (measured on
# the point-mass test env; see docs/agent.md).
FAST_LR = ("agent.model_lr=3e-4", "agent.actor_lr=1e-4", "agent.critic_lr=3e-4")

# the CPU default: state only, a size-1m-class model, imagination from the last 16
# states of each sequence (4x cheaper than from all 64), terminations treated like time
# limits (with them, the first 15 minutes of training converged on crashing at once)
PRESET_CPU: tuple[str, ...] = (
    "env.num_envs=16",
    "env.depth=false",
    *model_size_block(256, 128, 32, 4, 128, 16),
    "agent.behavior.horizon=15",
    "agent.behavior.imagine_starts=16",
    "agent.world_model.learn_terminations=false",
    *FAST_LR,
    "hours=2.0",
    # the whole update compiled for runs long enough to repay it: it learned as well per update
    # as eager in the 2.5-hour runs of docs/experiments.md (2026-12-20) and makes 1.5-1.8x the
    # updates per hour
    "agent.compile=auto",
    # from scratch (2,048 random steps): in the 2-hour comparison of docs/experiments.md
    # it completed goals, the same run seeded with 64,000 scripted steps did not
    "eval_every=50000",
)

# Presets are named blocks of `--set` overrides on the TrainConfig defaults, applied in order
# (a preset reads as its list; `aerialpush train --set ...` appends to it).
PRESET_BLOCKS: dict[str, tuple[str, ...]] = {
    # seconds: every test and smoke run
    "debug": (
        "env.num_envs=4",
        "env.depth=false",
        "env.depth_size=16",
        *model_size_block(32, 32, 4, 4, 32, 8),
        "agent.behavior.horizon=5",
        *FAST_LR,
        "steps=400",
        "batch=4",
        "seq_len=8",
        "train_every=16",
        "replay_capacity=4000",
        "prefill_steps=64",
        "log_every=1.0",
        "eval_every=0",
        "eval_envs=1",
        "eval_seconds=2.0",
        "eval_frictions=[0.4]",
        "checkpoint_every=60.0",
    ),
    "cpu": PRESET_CPU,
    # the paper's inputs on a CPU: the `cpu` preset with 64x64 depth images beside the state;
    # replay of 500,000 env steps (~8.2 kB each with the depth image in float16: ~4.1 GB in
    # memory and as much in the saved copy, within the 2-core machine's 24 GiB; a 4-hour run
    # collects fewer)
    "cpu-depth": (
        *PRESET_CPU,
        "env.depth=true",
        "env.depth_size=64",
        "replay_capacity=500000",
    ),
    # the paper's scale for a GPU: 32 envs with 64x64 depth, a size-12m-class model, bfloat16
    # compute as the reference
    "paper": (
        "env.num_envs=32",
        "env.depth=true",
        "env.depth_size=64",
        *model_size_block(2048, 256, 32, 16, 256, 32),
        "agent.behavior.horizon=15",
        "agent.precision=bf16",
        "agent.compile=auto",  # CUDA graphs of the whole update on a GPU
        "device=cuda",
        "train_every=32",
        "replay_capacity=2000000",
        "prefill_steps=32000",
        "eval_every=200000",
        "eval_envs=10",
        "eval_frictions=[0.2, 0.3, 0.4, 0.5, 0.6]",
    ),
}

# PPO on top of each preset: many envs, state only, no replay prefill; evaluation by env steps
# is spaced for the larger batch (1,024 envs x 1 step = 1,024 env steps)
PPO_BLOCKS: dict[str, tuple[str, ...]] = {
    "debug": (
        "algo=ppo",
        "env.num_envs=8",
        "ppo.rollout_steps=8",
        "ppo.hidden=[32, 32]",
        "prefill_steps=0",
        "steps=256",
    ),
    "cpu": (
        "env.num_envs=1024",
        "env.depth=false",
        "algo=ppo",  # after env.depth=false: a PPO config with depth is rejected
        "ppo.bootstrap_terminations=true",  # as the DreamerV3 block's terminations
        # the update compiled, bfloat16 where native: 8.0-8.6k env steps/s in two runs side by
        # side against 4.2k eager (the 2-core AMD EPYC; docs/experiments.md, 2026-12-21)
        "ppo.compile=true",
        "ppo.precision=auto",
        "prefill_steps=0",
        "steps=1000000000",  # bounded by the preset's hours
        "eval_every=2000000",
    ),
    "paper": (
        "env.num_envs=4096",
        "env.depth=false",
        "algo=ppo",
        "ppo.bootstrap_terminations=true",
        "ppo.compile=true",
        "ppo.precision=auto",
        "prefill_steps=0",
        "steps=1000000000",
        "hours=2.0",
        "eval_every=10000000",
    ),
}

PRESETS: dict[str, TrainConfig] = {
    name: apply_overrides(TrainConfig(preset=name), block) for name, block in PRESET_BLOCKS.items()
}


def preset(name: str, algo: str = "dreamer") -> TrainConfig:
    """The named preset for `algo` ("dreamer" or "ppo")."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; choose one of {', '.join(ALGOS)}")
    if algo == "ppo":
        if name not in PPO_BLOCKS:
            raise ValueError(
                f"preset {name!r} has no PPO variant (PPO is state only); choose one of "
                f"{', '.join(PPO_BLOCKS)}"
            )
        return apply_overrides(PRESETS[name], PPO_BLOCKS[name])
    return PRESETS[name]
