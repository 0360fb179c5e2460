"""The `aerialpush` command line (Typer)."""

from __future__ import annotations

import typer

app = typer.Typer(
    help="Aerial non-prehensile pushing: simulate, train, evaluate, render.", no_args_is_help=True
)


@app.command()
def demo(
    envs: int = typer.Option(4, help="number of parallel worlds"),
    seconds: float = typer.Option(20.0, help="simulated seconds"),
) -> None:
    """Fly the vehicle into the cube with a fixed velocity command and print what happens."""
    from aerialpush.demo import run_demo

    run_demo(envs, seconds)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
