"""Learning curves of one or more training runs (from their `metrics.jsonl`): training episode
return and goals per episode, and the periodic evaluation's goals per episode per task, against
env steps, updates and hours of training."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from aerialpush.atomic_io import write_figure_png  # noqa: E402
from aerialpush.config import TASKS  # noqa: E402
from aerialpush.runs.run_log import read_metrics  # noqa: E402

PANELS = (
    ("train/return", "training episode return"),
    ("train/goals", "training goals per episode"),
    ("eval/*/goals", "evaluation goals per episode (greedy)"),
)


def _series(records: list[dict], key: str, x_key: str) -> tuple[list[float], list[float]]:
    """(x, y) of every record holding `key`; a record without `x_key` takes the last value seen
    (every record after the prefill carries the run's hours and updates)."""
    xs, ys = [], []
    x = 0.0
    for r in records:
        x = r.get(x_key, x)
        if r.get(key) is not None:
            xs.append(x)
            ys.append(r[key])
    return xs, ys


def _running_mean(values: list[float], window: int) -> list[float]:
    out, total = [], 0.0
    for i, v in enumerate(values):
        total += v
        if i >= window:
            total -= values[i - window]
        out.append(total / min(i + 1, window))
    return out


def plot_runs(logdirs: list[Path], out: Path, labels: list[str] | None = None) -> None:
    """Write a PNG with one row per x axis (env steps, updates, hours) and one column per
    panel."""
    labels = labels or [Path(d).name for d in logdirs]
    runs = [read_metrics(Path(d) / "metrics.jsonl") for d in logdirs]
    axes_x = (("env_steps", "env steps"), ("updates", "updates"), ("hours", "training hours"))
    fig, axes = plt.subplots(
        len(axes_x), len(PANELS), figsize=(5.0 * len(PANELS), 3.5 * len(axes_x)), squeeze=False
    )
    for row, (x_key, x_label) in enumerate(axes_x):
        for col, (key, title) in enumerate(PANELS):
            ax = axes[row][col]
            for label, records in zip(labels, runs, strict=True):
                keys = [key] if "*" not in key else [key.replace("*", task) for task in TASKS]
                for k in keys:
                    xs, ys = _series(records, k, x_key)
                    if not xs:
                        continue
                    suffix = f" {k.split('/')[1]}" if "*" in key else ""
                    if k.startswith("eval"):
                        ax.plot(xs, ys, marker="o", ms=3, label=label + suffix)
                    else:  # per-log-window means are noisy: faint raw values, a running mean
                        (line,) = ax.plot(xs, ys, alpha=0.25)
                        ax.plot(xs, _running_mean(ys, 10), color=line.get_color(), label=label)
            ax.set_title(title)
            ax.set_xlabel(x_label)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
    fig.tight_layout()
    write_figure_png(Path(out), fig)
