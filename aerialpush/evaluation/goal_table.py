"""Tables of saved evaluations: each `aerialpush eval --out` (or sweep) JSON becomes one cell,
placed by a row label and a column label (e.g. the trained policy and the environment it was
evaluated in: the robustness table of docs/experiments.md), holding each task's goals per
episode averaged over the file's frictions. Written as Markdown, CSV and a grouped bar chart."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from aerialpush.atomic_io import figure_png, write_atomic  # noqa: E402
from aerialpush.evaluation.sweep import result_cells  # noqa: E402


@dataclass(frozen=True)
class TableCell:
    """One evaluation: `goals[task]` = goals per episode, the mean over the file's frictions
    of each friction's mean over its envs; `spread[task]` = the mean over frictions of the
    per-friction standard deviations over envs."""

    row: str
    column: str
    goals: dict[str, float]
    spread: dict[str, float]
    frictions: tuple[float, ...]


def parse_entry(text: str) -> tuple[Path, str, str]:
    """`PATH=ROW|COLUMN` (or `PATH=ROW`: one column named after nothing) -> (path, row, column);
    ValueError naming the problem."""
    path, sep, label = text.partition("=")
    if not sep or not label.strip():
        raise ValueError(f"{text!r}: give each file as PATH=ROW|COLUMN")
    row, _, column = label.partition("|")
    if not row.strip():
        raise ValueError(f"{text!r}: the row label is empty")
    return Path(path), row.strip(), column.strip()


def load_cell(path: Path, row: str, column: str) -> TableCell:
    """The cell of one saved evaluation (every policy in a sweep file is averaged together: give
    one policy per file)."""
    rows, _seconds = result_cells(path)
    policies = {r["policy"] for r in rows}
    if len(policies) > 1:
        raise ValueError(f"{path}: holds {len(policies)} policies; a table cell takes one")
    goals, spread = {}, {}
    for task in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == task]
        goals[task] = sum(r["completions_mean"] for r in mine) / len(mine)
        spread[task] = sum(r["completions_std"] for r in mine) / len(mine)
    frictions = tuple(sorted({r["friction"] for r in rows}))
    return TableCell(row, column, goals, spread, frictions)


def _layout(cells: list[TableCell]) -> tuple[list[str], list[str], list[str]]:
    rows = list(dict.fromkeys(c.row for c in cells))
    columns = list(dict.fromkeys(c.column for c in cells))
    tasks = list(dict.fromkeys(t for c in cells for t in c.goals))
    return rows, columns, tasks


def markdown(cells: list[TableCell]) -> str:
    """One Markdown table: a line per (row, task), a column per column label; `-` where no file
    was given; values as `mean (+- spread)`."""
    rows, columns, tasks = _layout(cells)
    index = {(c.row, c.column): c for c in cells}
    lines = [
        "| policy | task | " + " | ".join(columns) + " |",
        "|---|---|" + "---:|" * len(columns),
    ]
    for row in rows:
        for task in tasks:
            values = []
            for column in columns:
                cell = index.get((row, column))
                if cell is None or task not in cell.goals:
                    values.append("-")
                else:
                    values.append(f"{cell.goals[task]:.2f} (+- {cell.spread[task]:.2f})")
            lines.append(f"| {row} | {task} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def write_table(out_stem: Path, cells: list[TableCell]) -> dict[str, Path]:
    """`<stem>.md`, `<stem>.csv` (row, column, task, goals, spread, frictions) and `<stem>.png`
    (one panel per task, a bar group per column, a bar per row)."""
    paths = {ext: out_stem.with_suffix(f".{ext}") for ext in ("md", "csv", "png")}
    write_atomic(paths["md"], markdown(cells).encode())
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["row", "column", "task", "goals", "spread", "frictions"])
    for c in cells:
        for task in c.goals:
            frictions = " ".join(f"{f:g}" for f in c.frictions)
            writer.writerow([c.row, c.column, task, c.goals[task], c.spread[task], frictions])
    write_atomic(paths["csv"], buffer.getvalue().encode())
    write_atomic(paths["png"], _bars_png(cells))
    return paths


def _bars_png(cells: list[TableCell]) -> bytes:
    rows, columns, tasks = _layout(cells)
    index = {(c.row, c.column): c for c in cells}
    fig, axes = plt.subplots(
        1, len(tasks), figsize=(max(5.0, 1.2 * len(columns)) * len(tasks), 4.0)
    )
    axes = [axes] if len(tasks) == 1 else list(axes)
    width = 0.8 / max(len(rows), 1)
    for ax, task in zip(axes, tasks, strict=True):
        for k, row in enumerate(rows):
            xs, heights = [], []
            for j, column in enumerate(columns):
                cell = index.get((row, column))
                if cell is not None and task in cell.goals:
                    xs.append(j + (k - (len(rows) - 1) / 2) * width)
                    heights.append(cell.goals[task])
            ax.bar(xs, heights, width=width, label=row)
        ax.set_xticks(range(len(columns)), columns, rotation=30, ha="right")
        ax.set_title(f"{task}: goals per episode (mean over frictions)")
        ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return figure_png(fig, dpi=100)
