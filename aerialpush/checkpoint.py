"""Training checkpoints: one torch file holding the resolved config, the agent (networks,
optimisers, normaliser) and the counters, written atomically and loaded without unpickling
arbitrary objects (`torch.load(weights_only=True)`)."""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import torch

from aerialpush.evaluate import write_atomic

FORMAT = "aerialpush-checkpoint"
VERSION = 1
LATEST = "latest.pt"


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
