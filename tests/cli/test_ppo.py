"""`aerialpush train --algo ppo` end to end at the debug preset (8 envs, rollouts of 8 steps),
and its checkpoints in resume, eval, render, sweep and curves like DreamerV3's."""

import json
import shutil

import cv2
import pytest
import torch
from typer.testing import CliRunner

from aerialpush.cli import app
from aerialpush.ppo.learner import PPO
from aerialpush.runs.checkpoint import load_agent, load_checkpoint

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A debug PPO run of 256 env steps (3 updates) with one evaluation during training; its
    metrics interval longer than the run (the update metrics are written once, at the end)."""
    logdir = tmp_path_factory.mktemp("run") / "ppo"
    args = ["train", "--preset", "debug", "--algo", "ppo", "--logdir", str(logdir)]
    args += ["--set", "log_every=100000"]
    result = runner.invoke(app, [*args, "--set", "eval_every=128", "--seed", "3"])
    assert result.exit_code == 0, result.output
    return logdir


def test_train_writes_config_metrics_and_checkpoint(run_dir):
    config = json.loads((run_dir / "config.json").read_text())
    assert config["algo"] == "ppo" and config["env"]["num_envs"] == 8 and config["seed"] == 3
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert not any("prefill/episodes" in r for r in records)
    assert any("ppo/value" in r and "ppo/approx_kl" in r for r in records)
    evals = [r for r in records if "eval/alternating/goals" in r]
    assert [r["env_steps"] for r in evals] == [128, 256]
    snapshots = sorted(p.name for p in (run_dir / "snapshots").iterdir())
    assert snapshots == ["step_000000128.pt", "step_000000256.pt"]
    assert not (run_dir / "replay.pt").exists()
    payload = load_checkpoint(run_dir / "latest.pt")  # weights_only=True
    assert payload["counters"]["env_steps"] == 256 and payload["counters"]["updates"] == 3
    assert {"model", "model_opt", "obs_norm", "reward_scaler"} <= set(payload["agent"])
    assert payload["agent"]["obs_norm"]["count"] == 256
    snapshot = load_checkpoint(run_dir / "snapshots" / "step_000000128.pt")
    assert "model_opt" not in snapshot["agent"]


def test_a_checkpoint_loads_as_a_ppo_policy(run_dir):
    agent, config = load_agent(run_dir)
    assert isinstance(agent, PPO) and config.algo == "ppo"
    payload = load_checkpoint(run_dir)
    assert torch.equal(agent.obs_norm.mean, payload["agent"]["obs_norm"]["mean"])


def test_resume_continues_the_counters(run_dir, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    result = runner.invoke(app, ["train", "--logdir", str(copy), "--resume", "--steps", "400"])
    assert result.exit_code == 0, result.output
    assert "resumed at 256 env steps" in result.output
    after = load_checkpoint(copy)
    # 18 more steps per env; the rollout continues where it stopped: 3 more updates, as the
    # uninterrupted run's 50 steps per env make 6 (tests/training/test_resume.py)
    assert after["counters"]["env_steps"] == 400 and after["counters"]["updates"] == 6
    assert after["agent"]["updates"] == 6 and after["agent"]["obs_norm"]["count"] == 400
    wrong = runner.invoke(app, ["train", "--logdir", str(copy), "--resume", "--algo", "dreamer"])
    assert wrong.exit_code == 2 and "trains ppo" in wrong.output


def test_eval_render_sweep_and_curves_take_its_checkpoints(run_dir, tmp_path):
    out = tmp_path / "eval.json"
    args = ["eval", "--checkpoint", str(run_dir), "--friction", "0.3", "--envs", "2"]
    result = runner.invoke(app, [*args, "--seconds", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    rows = json.loads(out.read_text())["results"]
    assert [(r["task"], r["envs"]) for r in rows] == [("alternating", 2), ("random", 2)]
    sampled = tmp_path / "sampled.json"
    result = runner.invoke(app, [*args, "--seconds", "2", "--sample", "--out", str(sampled)])
    assert result.exit_code == 0, result.output
    assert json.loads(sampled.read_text())["config"]["policy"].endswith("(sampled)")
    video = tmp_path / "agent.mp4"
    snapshot = run_dir / "snapshots" / "step_000000128.pt"
    args = ["render", "--checkpoint", str(snapshot), "--seconds", "1", "--out", str(video)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT) == 10
    args = ["sweep", "--checkpoint", str(run_dir), "--friction", "0.2", "--envs", "1"]
    result = runner.invoke(app, [*args, "--seconds", "1", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    cells = json.loads((tmp_path / "sweep.json").read_text())["results"]
    assert {c["policy"] for c in cells} == {str(run_dir)}
    curve = tmp_path / "curve.png"
    result = runner.invoke(app, ["curves", str(run_dir), "--out", str(curve)])
    assert result.exit_code == 0, result.output
    assert cv2.imread(str(curve)).shape[1] > 800


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--algo", "a2c"], "unknown algo"),
        (["--algo", "ppo", "--depth"], "state only"),
        (["--algo", "ppo", "--prefill", "scripted:64"], "PPO has none"),
    ],
)
def test_train_rejects_bad_ppo_input(args, message, tmp_path):
    base = ["train", "--preset", "debug", "--logdir", str(tmp_path / "r")]
    result = runner.invoke(app, [*base, *args])
    assert result.exit_code == 2 and message in result.output
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("name", "envs"), [("debug", 8), ("cpu", 1024), ("paper", 4096)])
def test_ppo_presets_survive_a_json_round_trip(name, envs):
    from aerialpush.config_io import from_dict, to_dict
    from aerialpush.runs.train_config import TrainConfig, preset

    config = preset(name, "ppo")
    assert config.algo == "ppo" and config.env.num_envs == envs and not config.env.depth
    assert from_dict(TrainConfig, json.loads(json.dumps(to_dict(config)))) == config
    assert preset(name).algo == "dreamer"  # DreamerV3 stays the default
