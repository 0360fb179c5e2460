"""Checkpoints to export: tiny debug runs of both algorithms, trained through the command line
(a few updates: the weights and the normalisers are a trained run's, not an initialisation)."""

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

runner = CliRunner()


def _train(logdir, *args: str):
    command = ["train", "--preset", "debug", "--logdir", str(logdir), "--seed", "5"]
    command += ["--set", "torch_threads=1", "--set", "log_every=100000", *args]
    result = runner.invoke(app, command)
    assert result.exit_code == 0, result.output
    return logdir


@pytest.fixture(scope="session")
def ppo_run(tmp_path_factory):
    """PPO, 8 envs x 9 steps: one rollout update (the observation normaliser has 72 samples)."""
    return _train(tmp_path_factory.mktemp("export") / "ppo", "--algo", "ppo", "--steps", "72")


@pytest.fixture(scope="session")
def dreamer_run(tmp_path_factory):
    """DreamerV3, 4 envs: 64 prefill steps, then 4 updates."""
    return _train(tmp_path_factory.mktemp("export") / "dreamer", "--steps", "128")
