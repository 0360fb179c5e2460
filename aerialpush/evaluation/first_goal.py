"""The paper's checkpoint selection (docs/spec.md section 9): the earliest training snapshot whose
evaluation completes at least one goal.

A run directory keeps the policy of every periodic evaluation as `snapshots/step_<env steps>.pt`.
`first_goal_snapshot` screens them in training order on a small evaluation (`SCREEN`: both tasks,
mu 0.2..0.6, 10 envs per friction, 100 s episodes, seed 2027, distinct from the reporting seed
12345, so the selection never looks at the numbers it reports) and returns the first one that
completes a goal in any env; the full protocol then runs on that one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from aerialpush.config import EVAL_FRICTIONS
from aerialpush.evaluation.evaluate import EvalConfig, evaluate

SNAPSHOTS = "snapshots"
SCREEN = EvalConfig(policy="screen", frictions=EVAL_FRICTIONS, envs=10, seconds=100.0, seed=2027)
SELECTIONS = ("latest", "first-goal")


@dataclass(frozen=True)
class Screened:
    """One screened snapshot: its file, its env steps and the goals its screen completed."""

    path: Path
    env_steps: int
    goals: int


def run_snapshots(run_dir: Path) -> list[Path]:
    """The snapshot files of a run directory in training order (ValueError if there are none)."""
    folder = Path(run_dir) / SNAPSHOTS
    paths = sorted(folder.glob("step_*.pt"))
    if not paths:
        raise ValueError(f"{str(run_dir)!r} has no training snapshots ({folder}/step_*.pt)")
    return paths


def first_goal_snapshot(
    run_dir: Path,
    screen: EvalConfig | None = None,
    echo: Callable[[str], None] = lambda message: None,
) -> tuple[Path | None, list[Screened]]:
    """(the earliest snapshot whose screen completes at least one goal, or None; every screened
    snapshot up to it). Screening stops at the first success. screen: default `SCREEN`."""
    from aerialpush.evaluation.policies import policy_source

    screen = screen or SCREEN
    screened: list[Screened] = []
    for path in run_snapshots(run_dir):
        source = policy_source(None, path)
        result = evaluate(screen, source.make, show_progress=False, depth_size=source.depth_size)
        goals = sum(sum(row["completions"]) for row in result["results"])
        screened.append(Screened(path, int(path.stem.split("_")[1]), goals))
        echo(f"screen {path.name}: {goals} goals")
        if goals > 0:
            return path, screened
    return None, screened


def resolve_checkpoint(
    checkpoint: Path, select: str, echo: Callable[[str], None] = lambda message: None
) -> Path:
    """The checkpoint to evaluate: `checkpoint` itself for "latest", or for "first-goal" the
    earliest snapshot of the run directory `checkpoint` that completes a goal (ValueError if
    `checkpoint` is not a run directory or no snapshot completes one)."""
    if select not in SELECTIONS:
        raise ValueError(f"unknown selection {select!r}; choose one of {', '.join(SELECTIONS)}")
    if select == "latest":
        return checkpoint
    if not Path(checkpoint).is_dir():
        raise ValueError(f"--select first-goal needs a run directory, got {str(checkpoint)!r}")
    run_snapshots(checkpoint)  # a clear error before any screening
    chosen, screened = first_goal_snapshot(checkpoint, echo=echo)
    if chosen is None:
        raise ValueError(
            f"no snapshot of {str(checkpoint)!r} completes a goal on the screen "
            f"({len(screened)} screened)"
        )
    return chosen
