"""Policies for evaluation and rendering: the built-ins `scripted`, `random`, `zero`, and a
trained agent from a checkpoint.

A policy maps the env's observation (and, for the privileged scripted controller, the env itself)
to actions [N, 4] in [-1, 1]; `reset(mask)` is called with `is_first` every step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import torch

from aerialpush.env import PushEnv
from aerialpush.scripted import ScriptedPusher

BUILTIN_POLICIES = ("scripted", "random", "zero")


class Policy(Protocol):
    needs_depth: bool

    def reset(self, mask: torch.Tensor) -> None: ...

    def act(self, obs: dict[str, torch.Tensor], env: PushEnv) -> torch.Tensor: ...


class ScriptedPolicy:
    """The privileged scripted pusher (aerialpush.scripted)."""

    needs_depth = False

    def __init__(self, env: PushEnv):
        self.pusher = ScriptedPusher.for_env(env)

    def reset(self, mask: torch.Tensor) -> None:
        self.pusher.reset(mask)

    def act(self, obs, env: PushEnv) -> torch.Tensor:
        return self.pusher.act(env.sim.raw_state(), env.goal_xy)


class AgentPolicy:
    """A trained agent acting greedily (the policy's mode) with its own recurrent state.

    trained_env: the EnvConfig the agent was trained with (decides whether it sees depth)."""

    def __init__(self, agent, env: PushEnv, trained_env, explore: bool = False):
        self.needs_depth = bool(trained_env.depth)
        self.depth_size = trained_env.depth_size
        self.actor = agent.recurrent_actor(env.num_envs)
        self.explore = explore

    def reset(self, mask: torch.Tensor) -> None:
        pass  # the recurrent state resets on is_first

    def act(self, obs, env: PushEnv) -> torch.Tensor:
        return self.actor.act(obs, explore=self.explore)


class RandomPolicy:
    """Uniform actions in [-1, 1]^4 from a seeded generator."""

    needs_depth = False

    def __init__(self, env: PushEnv, seed: int = 0):
        self.num_envs = env.num_envs
        self.generator = torch.Generator().manual_seed(seed)

    def reset(self, mask: torch.Tensor) -> None:
        pass

    def act(self, obs, env: PushEnv) -> torch.Tensor:
        return torch.rand(self.num_envs, 4, generator=self.generator) * 2 - 1


class ZeroPolicy:
    """Action 0: half speed straight ahead (the paper's mapping), no climb, no yaw."""

    needs_depth = False

    def __init__(self, env: PushEnv):
        self.num_envs = env.num_envs

    def reset(self, mask: torch.Tensor) -> None:
        pass

    def act(self, obs, env: PushEnv) -> torch.Tensor:
        return torch.zeros(self.num_envs, 4)


def check_policy(name: str) -> None:
    """Raise ValueError naming an unknown built-in policy."""
    if name not in BUILTIN_POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(BUILTIN_POLICIES)}")


def builtin_policy(name: str, env: PushEnv, seed: int = 0) -> Policy:
    check_policy(name)
    if name == "scripted":
        return ScriptedPolicy(env)
    if name == "random":
        return RandomPolicy(env, seed)
    return ZeroPolicy(env)


@dataclass(frozen=True)
class PolicySource:
    """A resolved policy: a label for tables and plots, a factory for a given env, and the depth
    image size it needs (a checkpoint's agent sees the images it was trained on)."""

    label: str
    make: Callable[[PushEnv], Policy]
    depth_size: int = 64


def policy_source(
    policy: str | None, checkpoint: Path | None, seed: int = 0, device: str = "cpu"
) -> PolicySource:
    """A built-in policy by name or a trained agent from a checkpoint file (or run directory);
    ValueError (CheckpointError for a bad file) naming the problem."""
    if checkpoint is not None:
        from aerialpush.checkpoint import load_agent

        agent, config = load_agent(checkpoint, device)
        return PolicySource(
            label=str(checkpoint),
            make=lambda env: AgentPolicy(agent, env, config.env),
            depth_size=config.env.depth_size,
        )
    name = policy or "scripted"
    check_policy(name)
    return PolicySource(label=name, make=lambda env: builtin_policy(name, env, seed))
