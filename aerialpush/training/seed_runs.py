"""Several training seeds as one command: `aerialpush train --seeds 0,1` runs one training per seed
in `<logdir>/seed<k>`, each with `TrainConfig.seed = k`; here in turn, or as Ray tasks
(aerialpush.cluster.train).

`--seeds` replaces `--seed` (giving both is an error). `--resume` continues every seed's run from
its `<logdir>/seed<k>/latest.pt`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from aerialpush.runs.checkpoint import LATEST
from aerialpush.runs.train_config import TrainConfig


@dataclass(frozen=True)
class SeedRun:
    """One training run of a multi-seed command: its seed, config and run directory."""

    seed: int
    config: TrainConfig
    logdir: Path


def parse_seeds(text: str) -> list[int]:
    """'0,1,2' -> [0, 1, 2]; ValueError naming an empty, malformed, negative or repeated seed."""
    items = [item.strip() for item in text.split(",")]
    if not text.strip() or any(not item for item in items):
        raise ValueError(f"--seeds expects comma-separated whole numbers like 0,1, got {text!r}")
    seeds = []
    for item in items:
        if not item.isdigit():
            raise ValueError(f"--seeds: {item!r} is not a whole number >= 0")
        seeds.append(int(item))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds repeats a seed: {text!r}")
    return seeds


def seed_logdir(logdir: Path, seed: int) -> Path:
    return Path(logdir) / f"seed{seed}"


def plan_seed_runs(
    seeds: list[int],
    logdir: Path,
    resume: bool,
    make_config: Callable[[Path | None, int], TrainConfig],
) -> list[SeedRun]:
    """The runs of `seeds` under `logdir`; make_config(resume_dir or None, seed) builds each one's
    config (from its checkpoint when resuming). ValueError for a run directory that already
    holds a run (without resume) or holds none (with resume)."""
    runs = []
    for seed in seeds:
        directory = seed_logdir(logdir, seed)
        has_run = (directory / LATEST).is_file()
        if resume and not has_run:
            raise ValueError(f"--resume: no checkpoint {directory / LATEST}")
        if not resume and (directory / LATEST).exists():
            raise ValueError(f"{directory} already holds a run; pass --resume or another --logdir")
        config = make_config(directory if resume else None, seed)
        runs.append(SeedRun(seed, config.replace(seed=seed), directory))
    return runs


def train_in_turn(runs: list[SeedRun], resume: bool, show_progress: bool, echo) -> list[dict]:
    """Train the runs one after another in this process; returns their summaries."""
    from aerialpush.training.train import train

    summaries = []
    for run in runs:
        echo(f"seed {run.seed}: training in {run.logdir}")
        summaries.append(
            train(run.config, run.logdir, resume=resume, show_progress=show_progress, echo=echo)
        )
    return summaries
