"""`aerialpush train`: a DreamerV3 agent (or, with `config.algo == "ppo"`, a PPO learner) on
the push task, with replay prefill (DreamerV3), periodic evaluation, metrics (JSONL +
TensorBoard), atomic checkpoints, resume and a clean Ctrl-C.

A run directory holds `config.json` (the resolved TrainConfig), `metrics.jsonl`, TensorBoard
events, `latest.pt` (agent + optimisers + normaliser statistics + counters), `replay.pt`
(DreamerV3's replay, for --resume) and `snapshots/step_<env steps>.pt` (the policy at each
evaluation, weights only).
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import asdict
from pathlib import Path

import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from aerialpush.agent.dreamer import Dreamer
from aerialpush.atomic_io import write_json_atomic
from aerialpush.config_io import from_dict, to_dict
from aerialpush.evaluation.evaluate import EvalConfig, evaluate_task
from aerialpush.evaluation.policies import AgentPolicy, ScriptedPolicy
from aerialpush.evaluation.selection import SNAPSHOTS
from aerialpush.ppo.learner import PPO
from aerialpush.runs.checkpoint import LATEST, load_checkpoint
from aerialpush.runs.run_log import RunLog
from aerialpush.runs.train_config import TrainConfig
from aerialpush.task.env import PushEnv
from aerialpush.task.logic import END_CAUSES
from aerialpush.training.build import TrainingRun, build_run
from aerialpush.training.loop import TrainingLoop
from aerialpush.training.schedule import Clock, Every


class ScriptedPrefill:
    """The privileged scripted pusher: shows the world model pushes and completions from the
    first update on. A fraction of the envs (spread over the batch, so over the friction spread)
    adds Gaussian action noise for variety; noise on every env would ruin the pushes (0.1 on all
    envs: ~1.5 goals per episode instead of ~6 in training mode)."""

    def __init__(
        self, env: PushEnv, noise: float, noisy_fraction: float, generator: torch.Generator
    ):
        self.env, self.generator = env, generator
        self.policy = ScriptedPolicy(env)
        n = env.num_envs
        noisy = torch.zeros(n)
        count = round(noisy_fraction * n)
        if count:
            noisy[torch.linspace(n - 1, 0, count).round().long()] = 1.0
        self.noise_std = (noise * noisy)[:, None]  # [N, 1]

    def __call__(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        action = self.policy.act(obs)
        noise = torch.randn(action.shape, generator=self.generator) * self.noise_std
        return (action + noise).clamp(-1.0, 1.0)


def evaluate_agent(
    agent: Dreamer | PPO, config: TrainConfig, envs: dict | None = None
) -> dict[str, float]:
    """Greedy policy on both tasks at config.eval_frictions: mean goals per episode. envs: a
    cache of evaluation envs reused across calls (see evaluate_task)."""
    eval_config = EvalConfig(
        policy="checkpoint",
        frictions=config.eval_frictions,
        envs=config.eval_envs,
        seconds=config.eval_seconds,
        sim=config.env.sim,
    )
    metrics = {}
    for task in eval_config.tasks:
        rows = evaluate_task(
            task,
            eval_config,
            lambda env: AgentPolicy(agent, env),
            envs=envs,
            depth_size=config.env.depth_size if config.env.depth else 0,
        )
        for row in rows:
            metrics[f"eval/{task}/goals_mu{row['friction']:g}"] = row["completions_mean"]
        metrics[f"eval/{task}/goals"] = sum(r["completions_mean"] for r in rows) / len(rows)
    return metrics


def load_run_config(logdir: Path) -> TrainConfig:
    """The TrainConfig saved in a run directory's latest checkpoint."""
    return from_dict(TrainConfig, load_checkpoint(Path(logdir) / LATEST)["config"])


class StopRequest:
    """Ctrl-C (SIGINT) while installed sets `requested`; the loop finishes its update and stops."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self) -> StopRequest:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGINT, self._previous)

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __call__(self) -> bool:
        return self.requested


class Monitor:
    """What happens between env steps of a run: the progress bar, metric records every
    `log_every` seconds, evaluations (and policy snapshots) every `eval_every` env steps, and
    checkpoints every `checkpoint_every` seconds."""

    COLUMNS = (
        TextColumn("[bold]train"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} env steps"),
        TimeElapsedColumn(),
        TextColumn("{task.fields[info]}"),
    )

    def __init__(self, run: TrainingRun, logdir: Path, log: RunLog, progress: Progress):
        config = run.config
        self.run, self.logdir, self.log, self.progress = run, logdir, log, progress
        self.bar = progress.add_task(
            "train", total=config.steps, info="", completed=run.counters.env_steps
        )
        self.should_log = Clock(config.log_every)
        self.should_save = Clock(config.checkpoint_every)
        # due at the next multiple after the last evaluation: one missed by a stop (an error
        # inside it, a kill after the checkpoint) comes at the first tick after a resume
        self.should_eval = Every(config.eval_every, start=run.counters.evaluated_steps)
        self.updates_at_log, self.time_at_log = run.counters.updates, time.monotonic()
        self.episodes: list[dict[str, float]] = []
        self.eval_envs: dict = {}  # built at the first evaluation, reused by the later ones
        self.last_eval: dict[str, float] = {}

    def __call__(self, trainer: TrainingLoop) -> None:
        counters = trainer.counters
        self.episodes.extend(trainer.stats.pop())
        self.progress.update(self.bar, completed=counters.env_steps)
        if self.should_log():
            self.write_metrics(trainer)
        if self.should_eval(counters.env_steps):
            self.evaluate()
        if self.should_save():
            self.run.save(self.logdir / LATEST)

    def write_metrics(self, trainer: TrainingLoop) -> None:
        now, counters = time.monotonic(), trainer.counters
        rate = (counters.updates - self.updates_at_log) / max(now - self.time_at_log, 1e-9)
        metrics = {**trainer.pop_metrics(), **_episode_metrics(self.episodes, "train")}
        metrics.update(
            {"updates": counters.updates, "updates_per_s": rate, "hours": counters.seconds / 3600}
        )
        self.log.write(counters.env_steps, metrics)
        info = f"{rate:.1f} upd/s"
        if "train/return" in metrics:
            info += f" | return {metrics['train/return']:.0f}"
            if "train/goals" in metrics:
                info += f" | goals {metrics['train/goals']:.2f}"
        if "wm/loss" in metrics:
            info += f" | wm {metrics['wm/loss']:.2f}"
        self.progress.update(self.bar, info=info)
        self.episodes.clear()
        self.updates_at_log, self.time_at_log = counters.updates, now

    def evaluate(self) -> None:
        """Evaluate, log, and keep the policy as `snapshots/step_<env steps>.pt` (weights
        only), for the checkpoint selection of docs/spec.md section 9."""
        run = self.run
        self.last_eval = evaluate_agent(run.agent, run.config, self.eval_envs)
        steps = run.counters.env_steps
        self.log.write(steps, {**self.last_eval, "hours": run.counters.seconds / 3600})
        (self.logdir / SNAPSHOTS).mkdir(exist_ok=True)
        run.counters.evaluated_steps = steps
        run.save(self.logdir / SNAPSHOTS / f"step_{steps:09d}.pt", full=False)


def prefill(run: TrainingRun, log: RunLog, echo) -> None:
    """Seed the replay with `config.prefill_steps` env steps of the prefill policy."""
    config, env, generator = run.config, run.env, run.generator
    if config.prefill_policy == "scripted":
        source = ScriptedPrefill(
            env, config.prefill_action_noise, config.prefill_noisy_fraction, generator
        )
    else:

        def source(obs: dict[str, torch.Tensor]) -> torch.Tensor:
            return torch.rand(env.num_envs, env.action_dim, generator=generator) * 2 - 1

    echo(f"prefill: {config.prefill_steps} env steps with the {config.prefill_policy} policy")
    run.trainer.prefill(config.prefill_steps, source)
    log.write(run.counters.env_steps, _episode_metrics(run.trainer.stats.pop(), "prefill"))


def train(
    config: TrainConfig,
    logdir: Path,
    resume: bool = False,
    show_progress: bool = True,
    echo=print,
) -> dict:
    """Train until config.steps env steps or config.hours; returns the final counters and the last
    evaluation. With resume, continues from logdir's latest checkpoint (and replay)."""
    logdir = Path(logdir)
    logdir.mkdir(parents=True, exist_ok=True)
    run = build_run(config)
    if resume:
        exact = run.resume(logdir)
        where = "" if exact else " (a checkpoint without the loop's state: fresh episodes)"
        echo(
            f"resumed at {run.counters.env_steps} env steps, {run.counters.updates} updates{where}"
        )
    config = run.config  # resolved (agent.compile="auto" decided)
    write_json_atomic(logdir / "config.json", to_dict(config))
    log = RunLog(logdir, resumed_at=run.counters.env_steps if resume else None)
    if config.algo == "dreamer" and run.counters.env_steps < config.prefill_steps:
        prefill(run, log, echo)

    budget = config.hours * 3600.0 - run.counters.seconds if config.hours else math.inf
    deadline = time.monotonic() + budget
    with StopRequest() as stop, Progress(*Monitor.COLUMNS, disable=not show_progress) as progress:
        monitor = Monitor(run, logdir, log, progress)
        try:
            run.trainer.run(config.steps, deadline, monitor, stop)
        finally:
            run.save(logdir / LATEST)
        if run.counters.updates != monitor.updates_at_log:  # a run shorter than log_every
            monitor.write_metrics(run.trainer)
    counters = run.counters
    if not stop.requested and config.eval_every and counters.evaluated_steps != counters.env_steps:
        monitor.evaluate()  # after the checkpoint, which it must not change (torch's draws)
    log.close()
    summary = {
        "counters": asdict(run.counters),
        "eval": monitor.last_eval,
        "interrupted": stop.requested,
    }
    write_json_atomic(logdir / "summary.json", summary)
    return summary


def _episode_metrics(episodes: list[dict[str, float]], prefix: str) -> dict[str, float]:
    if not episodes:
        return {f"{prefix}/episodes": 0}
    out = {f"{prefix}/return": sum(e["return"] for e in episodes) / len(episodes)}
    goals = [e["goals"] for e in episodes if "goals" in e]
    if goals:
        out[f"{prefix}/goals"] = sum(goals) / len(goals)
    out[f"{prefix}/episodes"] = len(episodes)
    lengths = sorted(e["length"] for e in episodes)
    out[f"{prefix}/length"] = sum(lengths) / len(lengths)
    out[f"{prefix}/length_median"] = float(lengths[len(lengths) // 2])
    causes = [e["end_cause"] for e in episodes if "end_cause" in e]
    for index, name in enumerate(END_CAUSES[1:], start=1):  # fraction of episodes per ending
        if causes:
            out[f"{prefix}/end/{name}"] = sum(c == index for c in causes) / len(causes)
    return out
