"""Metrics of a run: one JSON object per line in `metrics.jsonl` and the same scalars as
TensorBoard events (when the tensorboard package is installed)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from aerialpush.atomic_io import write_atomic


class RunLog:
    """Appends to a run directory's log. `resumed_at`: the env steps of the checkpoint a resumed
    run continues from; the records written after it (the stopped process went on past its
    last checkpoint, and the resumed run repeats those steps) are dropped, so each env step
    is logged once."""

    def __init__(self, logdir: Path, resumed_at: int | None = None):
        self.path = Path(logdir) / "metrics.jsonl"
        if resumed_at is not None and self.path.is_file():
            kept = [r for r in read_metrics(self.path) if r["env_steps"] <= resumed_at]
            write_atomic(self.path, "".join(json.dumps(r) + "\n" for r in kept).encode())
        self.file = self.path.open("a")
        try:
            from torch.utils.tensorboard import SummaryWriter

            purge = None if resumed_at is None else resumed_at + 1
            self.tensorboard = SummaryWriter(str(logdir), purge_step=purge)
        except ImportError:  # optional: JSONL alone is complete
            self.tensorboard = None

    def write(self, env_steps: int, metrics: dict[str, float]) -> None:
        """One record at `env_steps`; non-finite values are written as null."""
        record = {"env_steps": env_steps}
        for key, value in metrics.items():
            value = float(value)
            record[key] = value if math.isfinite(value) else None
            if self.tensorboard is not None and math.isfinite(value):
                self.tensorboard.add_scalar(key, value, env_steps)
        self.file.write(json.dumps(record) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()
        if self.tensorboard is not None:
            self.tensorboard.close()


def read_metrics(path: Path) -> list[dict]:
    """All records of a metrics.jsonl file."""
    with Path(path).open() as f:
        return [json.loads(line) for line in f if line.strip()]
