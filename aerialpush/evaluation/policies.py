"""Policies for evaluation, rendering and prefill: the built-ins `scripted`, `random`, `zero`,
and a trained agent from a checkpoint.

A policy maps an observation dict to actions [N, 4] in [-1, 1] (`act(obs)`), resetting whatever
per-env state it keeps where `obs["is_first"]`. The privileged scripted controller reads the
observation's `priv/...` entries (the true state), which no learner sees. Whether a policy needs
depth images, and of which size, is declared before any env is built (`PolicySource.depth_size`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import torch

from aerialpush.task.env import PushEnv, privileged_bodies
from aerialpush.task.scripted import ScriptedPusher

BUILTIN_POLICIES = ("scripted", "random", "zero")


class Policy(Protocol):
    def act(self, obs: dict[str, torch.Tensor]) -> torch.Tensor: ...


class ScriptedPolicy:
    """The privileged scripted pusher (aerialpush.task.scripted), from the `priv/...` entries."""

    def __init__(self, env: PushEnv):
        self.pusher = ScriptedPusher.for_env(env)

    def act(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        self.pusher.reset(obs["is_first"])
        return self.pusher.act(privileged_bodies(obs), obs["priv/goal_xy"])


class AgentPolicy:
    """A trained agent acting greedily (the policy's mode, or sampled with explore) with its own
    recurrent state, which resets on is_first. Its sampling (the world model's latents, explore
    noise) draws from one stream per env (`env.random_streams("policy", seed)`; seed None: the
    env's), so an env's episode does not depend on the batch it runs in."""

    def __init__(self, agent, env: PushEnv, explore: bool = False, seed: int | None = None):
        noise = env.random_streams("policy", seed, device="cpu")
        self.actor = agent.recurrent_actor(env.num_envs, noise=noise)
        self.explore = explore

    def act(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.actor.act(obs, explore=self.explore)


class RandomPolicy:
    """Uniform actions in [-1, 1]^4, one stream per env (`env.random_streams("policy", seed)`;
    seed None: the env's)."""

    def __init__(self, env: PushEnv, seed: int | None = 0):
        self.action_dim = env.action_dim
        self.streams = env.random_streams("policy", seed, device="cpu")

    def act(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.streams.uniform((self.action_dim,)) * 2 - 1


class ZeroPolicy:
    """Action 0: half speed straight ahead (the paper's mapping), no climb, no yaw."""

    def __init__(self, env: PushEnv):
        self.num_envs = env.num_envs
        self.action_dim = env.action_dim

    def act(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.zeros(self.num_envs, self.action_dim)


def check_policy(name: str) -> None:
    """Raise ValueError naming an unknown built-in policy."""
    if name not in BUILTIN_POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(BUILTIN_POLICIES)}")


def builtin_policy(name: str, env: PushEnv, seed: int | None = 0) -> Policy:
    check_policy(name)
    if name == "scripted":
        return ScriptedPolicy(env)
    if name == "random":
        return RandomPolicy(env, seed)
    return ZeroPolicy(env)


@dataclass(frozen=True)
class PolicySource:
    """A resolved policy: a label for tables and plots, a factory for a given env, and the depth
    image size it needs, 0 for none (a checkpoint's agent sees the images it was trained on)."""

    label: str
    make: Callable[[PushEnv], Policy]
    depth_size: int = 0

    @property
    def needs_depth(self) -> bool:
        return self.depth_size > 0


def policy_source(
    policy: str | None,
    checkpoint: Path | None,
    seed: int | None = None,
    device: str = "cpu",
    sample: bool = False,
) -> PolicySource:
    """A built-in policy by name or a trained agent from a checkpoint file (or run directory);
    ValueError (CheckpointError for a bad file) naming the problem. `seed` keys the policy's
    per-env random streams (None: the env's seed). `sample`: the agent samples its actions
    (from those streams) instead of acting greedily; only for a checkpoint."""
    if checkpoint is not None:
        from aerialpush.runs.checkpoint import load_agent

        agent, config = load_agent(checkpoint, device)
        return PolicySource(
            label=f"{checkpoint} (sampled)" if sample else str(checkpoint),
            make=lambda env: AgentPolicy(agent, env, explore=sample, seed=seed),
            depth_size=config.env.depth_size if config.env.depth else 0,
        )
    if sample:
        raise ValueError(
            "--sample applies to a trained agent (--checkpoint), not a built-in policy"
        )
    name = policy or "scripted"
    check_policy(name)
    return PolicySource(label=name, make=lambda env: builtin_policy(name, env, seed))
