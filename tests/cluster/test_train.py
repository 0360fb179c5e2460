"""`aerialpush train --seeds`: one run per seed in <logdir>/seed<k>, in turn locally or as Ray tasks
on a local 2-CPU instance; a training task SIGKILLed after its first checkpoint resumes from it;
bad --seeds are one-line errors with exit code 2; a task that cannot see the driver's logdir fails
with an error naming the shared filesystem."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

pytest.importorskip("ray")
runner = CliRunner()
SHORT = ["train", "--preset", "debug", "--steps", "96"]  # the 64-step prefill and 2 updates


def _seed_of(run_dir: Path) -> int:
    return json.loads((run_dir / "config.json").read_text())["seed"]


def test_seeds_without_ray_train_in_turn(tmp_path):
    result = runner.invoke(app, [*SHORT, "--seeds", "0,1", "--logdir", str(tmp_path / "runs")])
    assert result.exit_code == 0, result.output
    for k in (0, 1):
        run = tmp_path / "runs" / f"seed{k}"
        assert (run / "latest.pt").is_file() and _seed_of(run) == k
        assert f"seed {k}: 96 env steps" in result.output


def test_seeds_on_ray_train_as_tasks(ray_local, tmp_path):
    logdir = tmp_path / "runs"
    result = runner.invoke(
        app, [*SHORT, "--seeds", "2,3", "--logdir", str(logdir), "--ray", "auto"]
    )
    assert result.exit_code == 0, result.output
    assert "seed 2: submitted (1 CPU, 0 GPU)" in result.output
    for k in (2, 3):
        run = logdir / f"seed{k}"
        assert (run / "latest.pt").is_file() and _seed_of(run) == k
        config = json.loads((run / "config.json").read_text())
        assert config["torch_threads"] == 1 and config["env"]["sim"]["cpu_threads"] == 1
    again = runner.invoke(app, [*SHORT, "--seeds", "2", "--logdir", str(logdir), "--ray", "auto"])
    assert again.exit_code == 2 and "already holds a run" in again.output


def test_a_training_task_killed_after_its_first_checkpoint_resumes_from_it(ray_local, tmp_path):
    from aerialpush.cluster.train import train_on_ray
    from aerialpush.config_io import apply_overrides
    from aerialpush.runs.checkpoint import load_checkpoint
    from aerialpush.runs.train_config import preset
    from aerialpush.training.seed_runs import plan_seed_runs
    from tests.cluster.faults import seed_killed_after_first_checkpoint

    def make(resume_dir, seed):
        return apply_overrides(preset("debug"), ["steps=320", "checkpoint_every=0.5"])

    runs = plan_seed_runs([0], tmp_path / "runs", False, make)
    marker = tmp_path / "killed"
    task = seed_killed_after_first_checkpoint(marker)
    [result] = train_on_ray(runs, resume=False, echo=lambda _: None, task=task)
    assert marker.exists()  # the first attempt killed itself
    assert int(marker.read_text()) != result["pid"]
    assert result["resumed_at"] is not None and result["resumed_at"] >= 64  # after the prefill
    assert result["summary"]["counters"]["env_steps"] == 320
    assert load_checkpoint(runs[0].logdir)["counters"]["env_steps"] == 320


def test_a_task_that_cannot_see_the_logdir_fails_naming_the_shared_filesystem(ray_local, tmp_path):
    from aerialpush.cluster.train import SharedFilesystemMissing, train_seed
    from aerialpush.config_io import to_dict
    from aerialpush.runs.train_config import preset

    with pytest.raises(SharedFilesystemMissing, match="needs a shared filesystem"):
        train_seed(to_dict(preset("debug")), str(tmp_path / "seed0"), False, 1, "token")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seeds", ""], "--seeds expects comma-separated whole numbers"),
        (["--seeds", "0,,1"], "--seeds expects comma-separated whole numbers"),
        (["--seeds", "0,x"], "'x' is not a whole number"),
        (["--seeds", "-1"], "'-1' is not a whole number"),
        (["--seeds", "1,1"], "repeats a seed"),
        (["--seeds", "0,1", "--seed", "3"], "either --seed or --seeds"),
        (["--ray", "auto"], "give --seeds"),
        (["--seeds", "0", "--ray", "127.0.0.1:1"], "no Ray head node answers"),
    ],
)
def test_bad_seeds_are_one_line_errors(args, message, tmp_path):
    result = runner.invoke(app, [*SHORT, "--logdir", str(tmp_path / "r"), *args])
    assert result.exit_code == 2
    assert message in result.output and result.output.strip().count("\n") == 0
