"""`build_run(config)`: everything a training run is made of (env, agent, replay, loop), built
in one place for `aerialpush train`, the speed benchmark and the tests, and saved or resumed as
one: `run.save(path)` writes a checkpoint (and, for DreamerV3, the replay beside it),
`run.resume(logdir)` loads them back. With `config.algo == "ppo"` the agent is a `PPO` learner
and the loop a `PPOTrainer` (no replay; the checkpoint's agent holds the networks, the optimiser
and the normaliser statistics).
"""

from __future__ import annotations

import io
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from aerialpush.agent.dreamer import Dreamer
from aerialpush.agent.replay import SequenceReplay
from aerialpush.atomic_io import write_atomic
from aerialpush.config_io import to_dict
from aerialpush.ppo.learner import PPO
from aerialpush.runs.checkpoint import LATEST, load_checkpoint, save_checkpoint, space_to_json
from aerialpush.runs.train_config import TrainConfig
from aerialpush.task.env import PushEnv
from aerialpush.training.loop import Counters, Trainer, TrainingLoop
from aerialpush.training.ppo_loop import PPOTrainer

REPLAY = "replay.pt"


def replay_spec(obs_space: dict) -> dict:
    """What replay stores per step: images as float16 (half the memory, 1e-3 resolution)."""
    return {
        k: (shape, torch.float16 if len(shape) == 3 else dtype)
        for k, (shape, dtype) in obs_space.items()
    }


@dataclass
class TrainingRun:
    """The parts of one training run; `trainer` owns the counters and the replay."""

    config: TrainConfig
    env: PushEnv
    agent: Dreamer | PPO
    trainer: TrainingLoop  # Trainer (DreamerV3) or PPOTrainer
    generator: torch.Generator  # replay sampling and the prefill's random actions

    @property
    def replay(self) -> SequenceReplay | None:
        return self.trainer.replay

    @property
    def counters(self) -> Counters:
        return self.trainer.counters

    def save(self, path: Path, full: bool = True) -> None:
        """A checkpoint at `path` (config, networks, counters; written atomically). `full` adds
        the optimisers and writes the replay beside it (`replay.pt`), for --resume; otherwise
        it is a weights-only policy snapshot."""
        state = self.agent.state_dict()
        if full and self.replay is not None:
            buffer = io.BytesIO()
            torch.save(self.replay.state_dict(), buffer)
            write_atomic(Path(path).parent / REPLAY, buffer.getvalue())
        elif not full:
            state = {k: v for k, v in state.items() if not k.endswith("_opt")}
        save_checkpoint(
            Path(path),
            config=to_dict(self.config),
            agent=state,
            counters=asdict(self.counters),
            obs_space=space_to_json(self.env.obs_space),
            action_dim=self.agent.action_dim,
            **({"loop": self.trainer.state_dict()} if full else {}),
        )

    def resume(self, logdir: Path) -> bool:
        """Load the agent, optimisers and counters of `logdir/latest.pt` and its replay, and
        the loop's state (env, episodes, random streams) where the checkpoint has it: then the
        run continues exactly as it would have without the stop. Returns whether it did (an
        older checkpoint without the loop's state starts fresh episodes)."""
        payload = load_checkpoint(Path(logdir) / LATEST)
        self.agent.load_state_dict(payload["agent"])
        counters = dict(payload["counters"])
        # a checkpoint from before `evaluated_steps`: its evaluations taken as done up to it
        counters.setdefault("evaluated_steps", counters["env_steps"])
        self.trainer.counters = Counters(**counters)
        replay_file = Path(logdir) / REPLAY
        if self.replay is not None and replay_file.is_file():
            self.replay.load_state_dict(
                torch.load(replay_file, map_location="cpu", weights_only=True)
            )
        if "loop" not in payload:
            return False
        self.trainer.load_state_dict(payload["loop"])
        return True


def build_run(config: TrainConfig) -> TrainingRun:
    """Seed torch (and set its threads), then build the env, agent, replay and loop of `config`
    (`config.resolved()`: an `agent.compile="auto"` decided; `run.config` holds the result)."""
    config = config.resolved()
    torch.manual_seed(config.seed)
    if config.torch_threads > 0:
        torch.set_num_threads(config.torch_threads)
    env = PushEnv(config.env.replace(seed=config.seed))
    generator = torch.Generator().manual_seed(config.seed)
    if config.algo == "ppo":
        learner = PPO(
            env.obs_space, env.action_dim, env.num_envs, config.ppo, config.device, config.seed
        )
        return TrainingRun(config, env, learner, PPOTrainer(env, learner), generator)
    agent = Dreamer(env.obs_space, env.action_dim, env.num_envs, config.agent, config.device)
    replay = SequenceReplay(
        replay_spec(env.obs_space),
        env.action_dim,
        env.num_envs,
        capacity=config.replay_capacity // env.num_envs,
        device=config.device if config.replay_on_device else "cpu",
    )
    trainer = Trainer(
        env, agent, replay, config.batch, config.seq_len, config.train_every, generator
    )
    return TrainingRun(config, env, agent, trainer, generator)
