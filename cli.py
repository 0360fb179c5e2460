"""The `aerialpush` command line (Typer)."""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(
    help="Aerial non-prehensile pushing: simulate, train, evaluate, render.", no_args_is_help=True
)


@app.callback()
def _root() -> None:
    """aerialpush: a caged quadrotor with an arm pushes a cube to goals on a table."""


@app.command()
def demo(
    envs: int = typer.Option(4, help="parallel worlds, frictions spread over 0.2-0.6"),
    seconds: float = typer.Option(20.0, help="simulated seconds"),
    out: Path = typer.Option(Path("demo_depth.mp4"), help="MP4 of the vehicle cameras' depth"),
) -> None:
    """Scripted push toward the first goal; prints progress per friction and writes a depth video."""
    if envs < 1:
        raise typer.BadParameter(f"envs must be >= 1, got {envs}", param_hint="--envs")
    if not seconds > 0:
        raise typer.BadParameter(f"seconds must be > 0, got {seconds}", param_hint="--seconds")
    if not out.parent.exists():
        raise typer.BadParameter(f"directory {out.parent} does not exist", param_hint="--out")
    from aerialpush.demo import run_demo

    run_demo(envs, seconds, out)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
