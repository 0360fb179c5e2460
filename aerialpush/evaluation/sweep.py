"""Friction sweeps: every (policy, task, friction) cell as CSV and JSON, and the paper's figure as a
PNG (mean goals per episode vs friction with +-1 std error bars, one series per policy, one panel
per task)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from aerialpush.atomic_io import figure_png, write_atomic  # noqa: E402
from aerialpush.evaluation.evaluate import parse_frictions  # noqa: E402


def parse_friction_spec(text: str) -> tuple[float, ...]:
    """'lo:hi:step' (inclusive of hi) or a comma list; raises ValueError naming the problem."""
    if ":" not in text:
        return parse_frictions(text)
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError(f"friction range {text!r} must be lo:hi:step")
    try:
        lo, hi, step = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"friction range {text!r} has a part that is not a number") from None
    if not step > 0:
        raise ValueError(f"friction range {text!r} needs a positive step")
    if hi < lo:
        raise ValueError(f"friction range {text!r} is reversed (hi < lo)")
    count = math.floor((hi - lo) / step + 1e-6) + 1
    values = tuple(round(lo + k * step, 10) for k in range(count))
    return parse_frictions(",".join(str(v) for v in values))


def write_sweep(out_dir: Path, cells: list[dict], config: dict) -> dict[str, Path]:
    """cells: rows of `evaluate` with a "policy" key. Writes sweep.csv, sweep.json, sweep.png."""
    paths = {
        "csv": out_dir / "sweep.csv",
        "json": out_dir / "sweep.json",
        "png": out_dir / "sweep.png",
    }
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    columns = ["policy", "task", "friction", "envs", "completions_mean", "completions_std"]
    columns += ["return_mean", "return_std"]
    writer.writerow(columns)
    for c in cells:
        writer.writerow([c[name] for name in columns])
    write_atomic(paths["csv"], buffer.getvalue().encode())
    write_atomic(paths["json"], json.dumps({"results": cells, "config": config}, indent=2).encode())
    write_atomic(paths["png"], _figure_png(cells, config.get("seconds", 100.0)))
    return paths


FIGURE_KEYS = ("task", "friction", "completions_mean", "completions_std")


def result_cells(path: Path, label: str | None = None) -> tuple[list[dict], float]:
    """The rows of a saved `aerialpush eval --out` or `sweep` JSON as figure cells, and their
    episode length (s). A sweep's rows keep their policy names (prefixed by `label` when given);
    an evaluation's rows are named `label`, else the evaluated policy. ValueError naming what is
    wrong with the file."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable JSON file ({e})") from None
    rows = data.get("results") if isinstance(data, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ValueError(f"{path}: no 'results' rows (not an eval or sweep JSON)")
    config = data.get("config") if isinstance(data.get("config"), dict) else {}
    cells = []
    for k, row in enumerate(rows):
        missing = [key for key in FIGURE_KEYS if not isinstance(row, dict) or key not in row]
        if missing:
            raise ValueError(f"{path}: row {k} lacks {', '.join(missing)}")
        values = [row[key] for key in FIGURE_KEYS[1:]]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise ValueError(f"{path}: row {k} has a non-numeric or non-finite value")
        if "policy" in row:
            name = f"{label}: {row['policy']}" if label else str(row["policy"])
        else:
            name = label or str(config.get("policy", Path(path).stem))
        cells.append({key: row[key] for key in FIGURE_KEYS} | {"policy": name})
    return cells, float(config.get("seconds", 100.0))


def write_figure(out: Path, cells: list[dict], seconds: float) -> Path:
    """The paper's figure (sweep.png's layout) of `cells` (rows with policy, task, friction,
    completions_mean and completions_std) as a PNG at `out`."""
    write_atomic(out, _figure_png(cells, seconds))
    return out


def _figure_png(cells: list[dict], seconds: float) -> bytes:
    tasks = list(dict.fromkeys(c["task"] for c in cells))
    policies = list(dict.fromkeys(c["policy"] for c in cells))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5.0 * len(tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        for k, policy in enumerate(policies):
            rows = sorted(
                (c for c in cells if c["task"] == task and c["policy"] == policy),
                key=lambda c: c["friction"],
            )
            x = [c["friction"] + 0.004 * (k - (len(policies) - 1) / 2) for c in rows]
            ax.errorbar(
                x,
                [c["completions_mean"] for c in rows],
                yerr=[c["completions_std"] for c in rows],
                marker="o",
                capsize=3,
                label=policy,
            )
        ax.set_title(f"{task} goals")
        ax.set_xlabel("object-table friction mu")
        ax.set_ylabel(f"goals completed per {seconds:g} s episode")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    return figure_png(fig, dpi=100)
