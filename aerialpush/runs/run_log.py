"""Metrics of a run: one JSON object per line in `metrics.jsonl` and the same scalars as
TensorBoard events (when the tensorboard package is installed)."""

from __future__ import annotations

import json
import math
from pathlib import Path


class RunLog:
    def __init__(self, logdir: Path):
        self.path = Path(logdir) / "metrics.jsonl"
        self.file = self.path.open("a")
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tensorboard = SummaryWriter(str(logdir))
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
