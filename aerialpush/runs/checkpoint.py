"""Training checkpoints: one torch file holding the resolved config, the agent (networks,
optimisers, normaliser) and the counters, written atomically and loaded without unpickling
arbitrary objects (`torch.load(weights_only=True)`)."""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import torch

from aerialpush.atomic_io import write_atomic

FORMAT = "aerialpush-checkpoint"
VERSION = 1
LATEST = "latest.pt"


def space_to_json(space: dict) -> dict:
    """{name: (shape, torch dtype)} -> {name: [shape list, dtype name]} (checkpoint-safe)."""
    return {
        k: [list(shape), str(dtype).removeprefix("torch.")] for k, (shape, dtype) in space.items()
    }


def space_from_json(data: dict) -> dict:
    return {k: (tuple(shape), getattr(torch, dtype)) for k, (shape, dtype) in data.items()}


class CheckpointError(ValueError):
    """A path that does not hold a readable aerialpush checkpoint."""


def save_checkpoint(path: Path, config: dict, agent: dict, counters: dict, **extra) -> None:
    """Write atomically: a kill mid-write leaves the previous file intact. `extra` entries must
    be tensors or plain containers (they are loaded with weights_only)."""
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": config,
        "agent": agent,
        "counters": counters,
        **extra,
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    write_atomic(Path(path), buffer.getvalue())


def load_checkpoint(path: Path, map_location: str = "cpu") -> dict:
    """The checkpoint's payload dict; CheckpointError naming the problem otherwise."""
    path = Path(path)
    if path.is_dir():
        path = path / LATEST
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; say so, not torch's page
        raise CheckpointError(f"{str(path)!r} is not a readable checkpoint (not a torch archive)")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, OSError) as e:
        first_line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(
            f"{str(path)!r} is not a readable checkpoint ({first_line})"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not an aerialpush checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"{str(path)!r} has checkpoint version {payload.get('version')!r}; expected {VERSION}"
        )
    return payload


def load_agent(path: Path, device: str = "cpu"):
    """(the agent with the checkpoint's weights, its TrainConfig) from a checkpoint file or run
    directory: a Dreamer, or a PPO learner for `config.algo == "ppo"`; either has
    `recurrent_actor(num_envs).act(obs, explore)`."""
    from aerialpush.agent.dreamer import Dreamer
    from aerialpush.config_io import from_dict
    from aerialpush.ppo.learner import PPO
    from aerialpush.runs.train_config import TrainConfig

    payload = load_checkpoint(path, map_location=device)
    try:
        config = from_dict(TrainConfig, payload["config"])
        obs_space = space_from_json(payload["obs_space"])
        action_dim = int(payload["action_dim"])
        if config.algo == "ppo":
            agent = PPO(obs_space, action_dim, 1, config.resolved().ppo, device)
        else:
            agent = Dreamer(obs_space, action_dim, 1, config.resolved().agent, device)
        agent.load_state_dict(payload["agent"], optimizers=False)
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise CheckpointError(f"{str(path)!r} is a damaged checkpoint ({e})") from None
    return agent, config
