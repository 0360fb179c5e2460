"""The paper's evaluation protocol (docs/spec.md section 9): goals completed per 100 s episode, per task and friction.

All frictions of a task run in one batched env (N = envs x frictions) in evaluation mode; each env
plays exactly one episode (a terminated env's count stops at its termination). Env k of friction
mu draws its random goals and its policy's samples from its own streams, keyed by (seed, task, mu,
k) (aerialpush.random_streams): its episode is the same in one batch with every friction as in a
chunk of envs run elsewhere (`first_env`), which is what lets a sweep be split over processes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from aerialpush.config import (
    EVAL_ENVS,
    EVAL_FRICTIONS,
    EVAL_SECONDS,
    EVAL_SEED,
    FRICTION_MAX,
    FRICTION_MIN,
    TASKS,
    EnvConfig,
    RandomizationConfig,
    SimConfig,
)
from aerialpush.evaluation.policies import Policy
from aerialpush.evaluation.rollout import rollout
from aerialpush.task.env import PushEnv


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate: tasks, friction values, envs per friction, episode length, seed."""

    policy: str = "scripted"
    tasks: tuple[str, ...] = TASKS
    frictions: tuple[float, ...] = EVAL_FRICTIONS
    envs: int = EVAL_ENVS  # per friction
    seconds: float = EVAL_SECONDS  # s, episode length
    seed: int = EVAL_SEED
    sim: SimConfig = field(default_factory=SimConfig)
    first_env: int = 0  # index of the first env of each friction (a chunk of a larger evaluation)
    # domain randomisation of the evaluation envs (`randomization_profile(name)`); the paper's
    # protocol has none
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def __post_init__(self):
        if self.envs < 1:
            raise ValueError(f"envs must be >= 1, got {self.envs}")
        if self.first_env < 0:
            raise ValueError(f"first_env must be >= 0, got {self.first_env}")
        if not self.tasks:
            raise ValueError("at least one task is needed")
        for task in self.tasks:
            if task not in TASKS:
                raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
        if not self.frictions:
            raise ValueError("at least one friction value is needed")
        for mu in self.frictions:
            if not (isinstance(mu, (int, float)) and FRICTION_MIN <= mu <= FRICTION_MAX):
                raise ValueError(f"friction {mu!r} is outside [{FRICTION_MIN:g}, {FRICTION_MAX:g}]")
        if not (math.isfinite(self.seconds) and self.seconds >= 0.1):
            raise ValueError(f"seconds must be at least one step (0.1 s), got {self.seconds}")


def evaluate_task(
    task: str,
    config: EvalConfig,
    make_policy: Callable[[PushEnv], Policy],
    progress: Progress | None = None,
    envs: dict | None = None,
    depth_size: int = 0,
) -> list[dict]:
    """Run one task at every friction; returns one result row per friction.

    envs: an optional cache of evaluation envs, filled on first use and reused by later calls
    with the same config (training's periodic evaluation: the kernels compile and the Taichi
    fields are allocated once, not at every evaluation). A reused env draws new random goals.
    depth_size: px of the depth images the policy needs (0: none; see PolicySource).
    """
    env = _eval_env(task, config, depth_size, envs)
    policy = make_policy(env)
    steps = env.config.episode_steps
    bar = progress.add_task(f"{task}", total=steps) if progress is not None else None

    def advance(k: int, obs: dict) -> None:
        if progress is not None:
            progress.advance(bar)

    result = rollout(env, policy, steps, advance)
    frictions = config.frictions
    goals = result.goals.view(len(frictions), config.envs)
    returns = result.returns.view(len(frictions), config.envs)
    return [
        completion_row(task, m, goals[k].tolist(), returns[k].tolist())
        for k, m in enumerate(frictions)
    ]


def completion_row(
    task: str, friction: float, completions: list[int], returns: list[float]
) -> dict:
    """The result row of one (task, friction) from its envs' goal counts and episode returns
    (the task's reward summed over the episode), both in env order."""
    if len(returns) != len(completions):
        raise ValueError(f"{len(completions)} goal counts but {len(returns)} returns")
    values = torch.tensor(completions, dtype=torch.float64)
    gains = torch.tensor(returns, dtype=torch.float64)
    return {
        "task": task,
        "friction": float(friction),
        "envs": len(completions),
        "completions_mean": values.mean().item(),
        "completions_std": values.std(unbiased=False).item(),
        "return_mean": gains.mean().item(),
        "return_std": gains.std(unbiased=False).item(),
        "completions": list(completions),
        "returns": list(returns),
    }


def _eval_env(task: str, config: EvalConfig, depth_size: int, cache: dict | None) -> PushEnv:
    """The batched evaluation env of a task (N = envs x frictions), depth images when
    depth_size > 0, from the cache when it holds one."""
    key = (task, depth_size)
    if cache is not None and key in cache:
        return cache[key]
    mu = tuple(float(m) for m in config.frictions for _ in range(config.envs))
    ids = tuple(config.first_env + k for _ in config.frictions for k in range(config.envs))
    env = PushEnv(
        EnvConfig(
            num_envs=len(mu),
            task=task,
            friction=mu,
            depth=depth_size > 0,
            depth_size=depth_size or EnvConfig().depth_size,
            eval_mode=True,
            seed=config.seed,
            env_ids=ids,
            episode_seconds=config.seconds,
            sim=config.sim,
            randomization=config.randomization,
        )
    )
    if cache is not None:
        cache[key] = env
    return env


def evaluate(
    config: EvalConfig,
    make_policy: Callable[[PushEnv], Policy],
    show_progress: bool = True,
    depth_size: int = 0,
) -> dict:
    """All tasks of `config`: {"results": [...], "config": {...}} (the `aerialpush eval` JSON)."""
    rows: list[dict] = []
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, transient=True, disable=not show_progress) as progress:
        for task in config.tasks:
            rows += evaluate_task(task, config, make_policy, progress, depth_size=depth_size)
    return {"results": rows, "config": asdict(config)}


def parse_frictions(text: str) -> tuple[float, ...]:
    """'0.2,0.3' -> (0.2, 0.3); raises ValueError naming a bad item."""
    values = []
    for item in text.split(","):
        item = item.strip()
        try:
            value = float(item)
        except ValueError:
            raise ValueError(f"friction {item!r} is not a number") from None
        if not (FRICTION_MIN <= value <= FRICTION_MAX):
            raise ValueError(f"friction {value} is outside [{FRICTION_MIN:g}, {FRICTION_MAX:g}]")
        values.append(value)
    return tuple(values)


def results_table_rows(results: Sequence[dict]) -> list[tuple[str, str, str, str]]:
    return [
        (
            r["task"],
            f"{r['friction']:.2f}",
            f"{r['completions_mean']:.2f}",
            f"{r['completions_std']:.2f}",
        )
        for r in results
    ]
