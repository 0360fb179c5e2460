"""`TrainOptions`: what `aerialpush train` is asked for (a preset and the changes to it), and
`plan_runs`, the runs it starts: one in its logdir, or one per seed in `<logdir>/seed<k>`.

Every check of the request happens here, before anything trains: a bad request is a ValueError
(or CheckpointError) with a one-line message.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from aerialpush.config import randomization_profile
from aerialpush.config_io import apply_overrides
from aerialpush.runs.checkpoint import LATEST
from aerialpush.runs.train_config import TrainConfig, preset
from aerialpush.training.seed_runs import SeedRun, parse_seeds, plan_seed_runs
from aerialpush.training.train import load_run_config


@dataclass(frozen=True)
class TrainOptions:
    """A preset and the changes to it; None keeps the preset's (or, resuming, the run's) value."""

    preset: str = "cpu"  # debug | cpu | cpu-depth | paper
    algo: str | None = None  # dreamer | ppo (a new run's default: dreamer)
    task: str | None = None  # alternating | random
    num_envs: int | None = None
    steps: int | None = None  # env steps, summed over envs
    hours: float | None = None  # h of the trainer's clock (0: no limit)
    seed: int | None = None
    device: str | None = None  # cpu | cuda: the agent's and the physics' device
    depth: bool | None = None  # depth images as agent input
    prefill: str | None = None  # POLICY:STEPS, e.g. scripted:64000 (DreamerV3's replay)
    randomize: str | None = None  # a domain-randomisation profile (RANDOMIZATION_PROFILES)
    overrides: tuple[str, ...] = ()  # key=value, any field (`--set`)

    def config(self, resume_dir: Path | None = None, seed: int | None = None) -> TrainConfig:
        """The TrainConfig of a new run (from the preset) or of the run in `resume_dir` (from its
        checkpoint), with these changes; `seed` in place of the options' own."""
        if resume_dir is not None:
            config = load_run_config(resume_dir)
            if self.algo is not None and self.algo != config.algo:
                raise ValueError(
                    f"--resume: the run in {resume_dir} trains {config.algo}, not {self.algo}"
                )
        else:
            config = preset(self.preset, self.algo or "dreamer")
        if self.prefill is not None and config.algo != "dreamer":
            raise ValueError("--prefill seeds DreamerV3's replay; PPO has none")
        env_changes = {}
        if self.task is not None:
            env_changes["task"] = self.task
        if self.num_envs is not None:
            env_changes["num_envs"] = self.num_envs
        if self.depth is not None:
            env_changes["depth"] = self.depth
        if self.randomize is not None:
            env_changes["randomization"] = randomization_profile(self.randomize)
        if self.device is not None:
            env_changes["sim"] = dataclasses.replace(config.env.sim, arch=self.device)
        changes = {}
        if env_changes:
            changes["env"] = config.env.replace(**env_changes)
        for name, value in (
            ("steps", self.steps),
            ("hours", self.hours),
            ("seed", self.seed if seed is None else seed),
            ("device", self.device),
        ):
            if value is not None:
                changes[name] = value
        if self.prefill is not None:
            changes["prefill_policy"], changes["prefill_steps"] = parse_prefill(self.prefill)
        return apply_overrides(config.replace(**changes), list(self.overrides))


def parse_prefill(text: str) -> tuple[str, int]:
    """`scripted:STEPS` or `random:STEPS` -> (policy, env steps)."""
    name, _, steps = text.partition(":")
    if not steps.strip().isdigit():
        raise ValueError(f"--prefill expects POLICY:STEPS (e.g. scripted:64000), got {text!r}")
    return name.strip(), int(steps)


def plan_runs(
    options: TrainOptions, logdir: Path, resume: bool, seeds: str | None = None
) -> list[SeedRun]:
    """The runs of one `aerialpush train`: with `seeds` ('0,1'), one per seed in
    `<logdir>/seed<k>`; else the one run in `logdir`. Resuming, each continues its checkpoint;
    otherwise its directory must not hold a run yet."""
    logdir = Path(logdir)
    if logdir.exists() and not logdir.is_dir():
        raise ValueError(f"--logdir {logdir} exists and is not a directory")
    if seeds is not None:
        if options.seed is not None:
            raise ValueError("give either --seed or --seeds, not both")
        return plan_seed_runs(parse_seeds(seeds), logdir, resume, options.config)
    if resume and not (logdir / LATEST).is_file():
        raise ValueError(f"--resume: no checkpoint {logdir / LATEST}")
    config = options.config(logdir if resume else None)
    if not resume and (logdir / LATEST).exists():
        raise ValueError(f"{logdir} already holds a run; pass --resume or another --logdir")
    return [SeedRun(config.seed, config, logdir)]
