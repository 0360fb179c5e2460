"""Which checkpoint of a run directory to evaluate (docs/spec.md section 9).

A run directory keeps the policy of every periodic evaluation as `snapshots/step_<env steps>.pt`.
Two selections screen them on a small evaluation (`SCREEN`: both tasks, mu 0.2..0.6, 10 envs per
friction, 100 s episodes, seed 2027, distinct from the reporting seed 12345, so a selection never
looks at the numbers it reports); the full protocol then runs on the chosen one:
- `first-goal`, the paper's: the earliest snapshot that completes a goal in any env (screening
  stops there);
- `best`: the snapshot that completes the most goals on the screen, the later one on a tie (every
  snapshot is screened). At a plateau a policy can move a lot between nearby checkpoints, and
  the final one need not be the best.
`latest` takes the checkpoint as given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from aerialpush.config import EVAL_FRICTIONS
from aerialpush.evaluation.evaluate import EvalConfig, evaluate

SNAPSHOTS = "snapshots"
SCREEN = EvalConfig(policy="screen", frictions=EVAL_FRICTIONS, envs=10, seconds=100.0, seed=2027)
SELECTIONS = ("latest", "first-goal", "best")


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


def screen_snapshot(path: Path, screen: EvalConfig | None = None) -> Screened:
    """Run the screen (default `SCREEN`) on one snapshot file: the goals it completes, summed
    over tasks, frictions and envs."""
    from aerialpush.evaluation.policies import policy_source

    source = policy_source(None, path)
    result = evaluate(
        screen or SCREEN, source.make, show_progress=False, depth_size=source.depth_size
    )
    goals = sum(sum(row["completions"]) for row in result["results"])
    return Screened(path, int(path.stem.split("_")[1]), goals)


def screened_snapshots(
    run_dir: Path, screen: EvalConfig | None, echo: Callable[[str], None]
) -> Iterator[Screened]:
    """Each snapshot of `run_dir` screened, in training order, lazily (a selection may stop
    early); each result echoed."""
    for path in run_snapshots(run_dir):
        screened = screen_snapshot(path, screen)
        echo(f"screen {path.name}: {screened.goals} goals")
        yield screened


def first_goal_snapshot(
    run_dir: Path,
    screen: EvalConfig | None = None,
    echo: Callable[[str], None] = lambda message: None,
) -> tuple[Path | None, list[Screened]]:
    """(the earliest snapshot whose screen completes at least one goal, or None; every screened
    snapshot up to it). Screening stops at the first success. screen: default `SCREEN`."""
    screened: list[Screened] = []
    for snapshot in screened_snapshots(run_dir, screen, echo):
        screened.append(snapshot)
        if snapshot.goals > 0:
            return snapshot.path, screened
    return None, screened


def best_snapshot(
    run_dir: Path,
    screen: EvalConfig | None = None,
    echo: Callable[[str], None] = lambda message: None,
) -> tuple[Path | None, list[Screened]]:
    """(the snapshot whose screen completes the most goals, the later one on a tie, or None if
    none completes any; every snapshot, screened in training order). screen: default `SCREEN`."""
    screened = list(screened_snapshots(run_dir, screen, echo))
    best = max(screened, key=lambda s: (s.goals, s.env_steps))
    return (best.path if best.goals > 0 else None), screened


SELECTORS = {"first-goal": first_goal_snapshot, "best": best_snapshot}


def resolve_checkpoint(
    checkpoint: Path, select: str, echo: Callable[[str], None] = lambda message: None
) -> Path:
    """The checkpoint to evaluate: `checkpoint` itself for "latest"; for "first-goal" or "best"
    the snapshot of the run directory `checkpoint` that the selection picks (ValueError if
    `checkpoint` is not a run directory or no snapshot completes a goal on the screen)."""
    if select not in SELECTIONS:
        raise ValueError(f"unknown selection {select!r}; choose one of {', '.join(SELECTIONS)}")
    if select == "latest":
        return checkpoint
    if not Path(checkpoint).is_dir():
        raise ValueError(f"--select {select} needs a run directory, got {str(checkpoint)!r}")
    run_snapshots(checkpoint)  # a clear error before any screening
    chosen, screened = SELECTORS[select](checkpoint, echo=echo)
    if chosen is None:
        raise ValueError(
            f"no snapshot of {str(checkpoint)!r} completes a goal on the screen "
            f"({len(screened)} screened)"
        )
    echo(f"selected ({select}): {chosen.name}")
    return chosen
