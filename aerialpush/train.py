"""`aerialpush train`: a DreamerV3 agent on the push task, with replay prefill, periodic
evaluation, metrics (JSONL + TensorBoard), atomic checkpoints, resume and a clean Ctrl-C.

A run directory holds `config.json` (the resolved TrainConfig), `metrics.jsonl`, TensorBoard
events, `latest.pt` (agent + optimisers + counters), `replay.pt` (the replay, for --resume) and
`snapshots/step_<env steps>.pt` (the policy at each evaluation, weights only).
"""

from __future__ import annotations

import io
import json
import math
import signal
import time
from dataclasses import asdict
from pathlib import Path

import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from aerialpush.agent.dreamer import Dreamer
from aerialpush.agent.replay import SequenceReplay
from aerialpush.atomic_io import write_atomic, write_json_atomic
from aerialpush.checkpoint import LATEST, load_checkpoint, save_checkpoint, space_to_json
from aerialpush.config_io import from_dict, to_dict
from aerialpush.env import PushEnv
from aerialpush.evaluate import EvalConfig, evaluate_task
from aerialpush.policies import AgentPolicy, ScriptedPolicy
from aerialpush.run_log import RunLog
from aerialpush.snapshot_selection import SNAPSHOTS
from aerialpush.task import END_CAUSES
from aerialpush.train_config import TrainConfig
from aerialpush.trainer import Counters, Trainer

REPLAY = "replay.pt"


def replay_spec(obs_space: dict) -> dict:
    """What replay stores per step: images as float16 (half the memory, 1e-3 resolution)."""
    return {
        k: (shape, torch.float16 if len(shape) == 3 else dtype)
        for k, (shape, dtype) in obs_space.items()
    }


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
    agent: Dreamer, config: TrainConfig, envs: dict | None = None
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


def _save(
    path: Path, config: TrainConfig, agent: Dreamer, trainer: Trainer, obs_space, full: bool = True
) -> None:
    """A checkpoint at `path`; `full` adds the optimisers and writes the replay beside it."""
    state = agent.state_dict()
    if full:
        replay = trainer.replay
        buffer = io.BytesIO()
        torch.save({"data": replay.data, "cursor": replay.cursor, "count": replay.count}, buffer)
        write_atomic(path.parent / REPLAY, buffer.getvalue())
    else:
        state = {k: v for k, v in state.items() if not k.endswith("_opt")}
    save_checkpoint(
        path,
        config=to_dict(config),
        agent=state,
        counters=asdict(trainer.counters),
        obs_space=space_to_json(obs_space),
        action_dim=agent.action_dim,
    )


def _evaluate(logdir, config, agent, trainer, obs_space, log, envs) -> dict[str, float]:
    """Evaluate, log, and keep the policy as `snapshots/step_<env steps>.pt` (weights only), so
    that the checkpoint selection of docs/spec.md section 9 (the first that completes a goal) can be made later."""
    result = evaluate_agent(agent, config, envs)
    steps = trainer.counters.env_steps
    log.write(steps, {**result, "hours": trainer.counters.seconds / 3600})
    (logdir / SNAPSHOTS).mkdir(exist_ok=True)
    _save(logdir / SNAPSHOTS / f"step_{steps:09d}.pt", config, agent, trainer, obs_space, False)
    return result


def load_run_config(logdir: Path) -> TrainConfig:
    """The TrainConfig saved in a run directory's latest checkpoint."""
    return from_dict(TrainConfig, load_checkpoint(Path(logdir) / LATEST)["config"])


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
    payload = None
    if resume:
        payload = load_checkpoint(logdir / LATEST)
    torch.manual_seed(config.seed)
    if config.torch_threads > 0:
        torch.set_num_threads(config.torch_threads)
    env_config = config.env.replace(seed=config.seed)
    env = PushEnv(env_config)
    agent = Dreamer(env.obs_space, env.action_dim, env.num_envs, config.agent, config.device)
    replay = SequenceReplay(
        replay_spec(env.obs_space),
        env.action_dim,
        env.num_envs,
        capacity=config.replay_capacity // env.num_envs,
    )
    generator = torch.Generator().manual_seed(config.seed)
    trainer = Trainer(
        env, agent, replay, config.batch, config.seq_len, config.train_every, generator
    )
    if payload is not None:
        agent.load_state_dict(payload["agent"])
        trainer.counters = Counters(**payload["counters"])
        if (logdir / REPLAY).is_file():
            saved = torch.load(logdir / REPLAY, weights_only=True)
            replay.data, replay.cursor, replay.count = (
                saved["data"],
                saved["cursor"],
                saved["count"],
            )
        echo(
            f"resumed at {trainer.counters.env_steps} env steps, {trainer.counters.updates} updates"
        )
    write_json_atomic(logdir / "config.json", to_dict(config))
    log = RunLog(logdir)

    if trainer.counters.env_steps < config.prefill_steps:
        if config.prefill_policy == "scripted":
            source = ScriptedPrefill(
                env, config.prefill_action_noise, config.prefill_noisy_fraction, generator
            )
        else:

            def source(obs: dict[str, torch.Tensor]) -> torch.Tensor:
                return torch.rand(env.num_envs, env.action_dim, generator=generator) * 2 - 1

        echo(f"prefill: {config.prefill_steps} env steps with the {config.prefill_policy} policy")
        trainer.prefill(config.prefill_steps, source)
        prefill_episodes = trainer.stats.pop()
        log.write(trainer.counters.env_steps, _episode_metrics(prefill_episodes, "prefill"))

    stop_requested = False

    def request_stop(signum, frame):
        nonlocal stop_requested
        stop_requested = True

    previous_handler = signal.signal(signal.SIGINT, request_stop)
    start = time.monotonic()
    deadline = (
        start + config.hours * 3600.0 - trainer.counters.seconds if config.hours else math.inf
    )
    clock = {"log": start, "checkpoint": start, "updates": trainer.counters.updates}
    next_eval = [
        (trainer.counters.env_steps // config.eval_every + 1) * config.eval_every
        if config.eval_every
        else math.inf
    ]
    last_eval: dict[str, float] = {}
    eval_envs: dict = {}  # built at the first evaluation, reused by the later ones
    episodes: list[dict[str, float]] = []
    columns = (
        TextColumn("[bold]train"),
        BarColumn(),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f} env steps"),
        TimeElapsedColumn(),
        TextColumn("{task.fields[info]}"),
    )
    with Progress(*columns, disable=not show_progress) as progress:
        bar = progress.add_task(
            "train", total=config.steps, info="", completed=trainer.counters.env_steps
        )

        def on_tick(t: Trainer) -> None:
            nonlocal last_eval
            now = time.monotonic()
            episodes.extend(t.stats.pop())
            progress.update(bar, completed=t.counters.env_steps)
            if now - clock["log"] >= config.log_every:
                rate = (t.counters.updates - clock["updates"]) / (now - clock["log"])
                metrics = {**t.pop_metrics(), **_episode_metrics(episodes, "train")}
                metrics.update(
                    {
                        "updates": t.counters.updates,
                        "updates_per_s": rate,
                        "hours": t.counters.seconds / 3600.0,
                    }
                )
                log.write(t.counters.env_steps, metrics)
                info = f"{rate:.1f} upd/s"
                if "train/return" in metrics:
                    info += f" | return {metrics['train/return']:.0f}"
                    if "train/goals" in metrics:
                        info += f" | goals {metrics['train/goals']:.2f}"
                if "wm/loss" in metrics:
                    info += f" | wm {metrics['wm/loss']:.2f}"
                progress.update(bar, info=info)
                episodes.clear()
                clock.update(log=now, updates=t.counters.updates)
            if t.counters.env_steps >= next_eval[0]:
                next_eval[0] += config.eval_every
                last_eval = _evaluate(logdir, config, agent, t, env.obs_space, log, eval_envs)
                clock["eval_at"] = t.counters.env_steps
            if now - clock["checkpoint"] >= config.checkpoint_every:
                _save(logdir / LATEST, config, agent, t, env.obs_space)
                clock["checkpoint"] = now

        try:
            trainer.run(config.steps, deadline, on_tick, lambda: stop_requested)
        finally:
            signal.signal(signal.SIGINT, previous_handler)
            _save(logdir / LATEST, config, agent, trainer, env.obs_space)
    if (
        not stop_requested
        and config.eval_every
        and clock.get("eval_at") != trainer.counters.env_steps
    ):
        last_eval = _evaluate(logdir, config, agent, trainer, env.obs_space, log, eval_envs)
    log.close()
    summary = {
        "counters": asdict(trainer.counters),
        "eval": last_eval,
        "interrupted": stop_requested,
    }
    (logdir / "summary.json").write_text(json.dumps(summary, indent=2))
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
