"""`aerialpush train` end to end at the debug preset, and trained checkpoints in eval/render."""

import json
import shutil
import signal

import cv2
import pytest
import torch
from typer.testing import CliRunner

from aerialpush.cli import app
from aerialpush.runs.checkpoint import load_checkpoint
from aerialpush.training.loop import Trainer

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A debug run with a scripted prefill and one evaluation during training; its metrics
    interval longer than the run (the update metrics are written once, at the end)."""
    logdir = tmp_path_factory.mktemp("run") / "debug"
    args = ["train", "--preset", "debug", "--logdir", str(logdir), "--prefill", "scripted:64"]
    args += ["--set", "log_every=100000"]
    result = runner.invoke(app, [*args, "--set", "eval_every=200", "--seed", "3"])
    assert result.exit_code == 0, result.output
    return logdir


def test_train_writes_config_metrics_and_checkpoint(run_dir):
    config = json.loads((run_dir / "config.json").read_text())
    assert config["preset"] == "debug" and config["seed"] == 3
    assert config["prefill_policy"] == "scripted" and config["prefill_steps"] == 64
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert any("prefill/episodes" in r for r in records)
    assert any("wm/loss" in r and "ac/actor_loss" in r for r in records)
    evals = [r for r in records if "eval/alternating/goals" in r]
    assert [r["env_steps"] for r in evals] == [200, 400]  # during training and at the end
    assert "eval/random/goals_mu0.4" in evals[0]
    assert list(run_dir.glob("events.out.tfevents.*"))  # TensorBoard
    snapshots = sorted(p.name for p in (run_dir / "snapshots").iterdir())
    assert snapshots == ["step_000000200.pt", "step_000000400.pt"]  # one per evaluation
    payload = load_checkpoint(run_dir / "latest.pt")
    assert payload["counters"]["env_steps"] == 400 and payload["counters"]["updates"] > 10
    assert payload["config"] == config
    assert not list(run_dir.glob(".*tmp"))


def test_resume_continues_the_counters(run_dir, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    before = load_checkpoint(copy)["counters"]
    result = runner.invoke(app, ["train", "--logdir", str(copy), "--resume", "--steps", "480"])
    assert result.exit_code == 0, result.output
    assert "resumed at 400 env steps" in result.output
    after = load_checkpoint(copy)["counters"]
    assert after["env_steps"] == 480 and after["updates"] == before["updates"] + 5
    assert json.loads((copy / "config.json").read_text())["steps"] == 480


def test_eval_and_render_a_checkpoint(run_dir, tmp_path):
    out = tmp_path / "eval.json"
    args = ["eval", "--checkpoint", str(run_dir), "--friction", "0.3", "--envs", "2"]
    result = runner.invoke(app, [*args, "--seconds", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    rows = json.loads(out.read_text())["results"]
    assert [(r["task"], r["envs"]) for r in rows] == [("alternating", 2), ("random", 2)]
    video = tmp_path / "agent.mp4"
    snapshot = run_dir / "snapshots" / "step_000000200.pt"  # weights only, no optimisers
    args = ["render", "--checkpoint", str(snapshot), "--seconds", "1"]
    result = runner.invoke(app, [*args, "--out", str(video)])
    assert result.exit_code == 0, result.output
    assert cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT) == 10


def test_sweep_takes_checkpoints_and_policies(run_dir, tmp_path):
    args = ["sweep", "--checkpoint", str(run_dir), "--policy", "zero", "--friction", "0.2,0.4"]
    result = runner.invoke(app, [*args, "--envs", "1", "--seconds", "1", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    cells = json.loads((tmp_path / "sweep.json").read_text())["results"]
    assert {c["policy"] for c in cells} == {str(run_dir), "zero"} and len(cells) == 8


def test_ctrl_c_saves_a_checkpoint_and_exits_cleanly(tmp_path, monkeypatch):
    update = Trainer.update

    def interrupted_update(self):
        if self.counters.updates == 3:
            signal.raise_signal(signal.SIGINT)  # what Ctrl-C delivers
        return update(self)

    monkeypatch.setattr(Trainer, "update", interrupted_update)
    logdir = tmp_path / "run"
    result = runner.invoke(app, ["train", "--preset", "debug", "--logdir", str(logdir)])
    assert result.exit_code == 0, result.output
    assert "interrupted" in result.output
    counters = load_checkpoint(logdir)["counters"]
    assert 4 <= counters["updates"] < 10 and counters["env_steps"] < 400


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--preset", "huge"], "unknown preset 'huge'"),
        (["--task", "circle"], "unknown task 'circle'"),
        (["--envs", "0"], "num_envs must be an integer >= 1"),
        (["--set", "agent.nope=1"], "unknown config key 'agent.nope'"),
        (["--prefill", "scripted"], "POLICY:STEPS"),
        (["--prefill", "magic:10"], "prefill policy must be one of"),
        (["--resume"], "no checkpoint"),
        (["--randomize", "bogus"], "unknown randomization profile 'bogus'"),
    ],
)
def test_train_rejects_bad_input(args, message, tmp_path):
    result = runner.invoke(app, ["train", "--logdir", str(tmp_path / "r"), *args])
    assert result.exit_code == 2 and message in result.output, result.output


def test_existing_run_needs_resume(run_dir):
    result = runner.invoke(app, ["train", "--preset", "debug", "--logdir", str(run_dir)])
    assert result.exit_code == 2 and "--resume" in result.output


@pytest.mark.parametrize("content", [b"garbage", None])
def test_eval_rejects_a_bad_checkpoint(tmp_path, content):
    path = tmp_path / "c.pt"
    if content is None:
        torch.save({"format": "something else"}, path)
    else:
        path.write_bytes(content)
    result = runner.invoke(app, ["eval", "--checkpoint", str(path), "--envs", "1"])
    assert result.exit_code == 2 and "checkpoint" in result.output, result.output
    assert "Traceback" not in result.output
    missing = runner.invoke(app, ["render", "--checkpoint", str(tmp_path / "none.pt")])
    assert missing.exit_code == 2 and "does not exist" in missing.output
    both = runner.invoke(app, ["eval", "--checkpoint", str(path), "--policy", "zero"])
    assert both.exit_code == 2 and "not both" in both.output


def test_curves_plot_a_run(run_dir, tmp_path):
    out = tmp_path / "curve.png"
    result = runner.invoke(app, ["curves", str(run_dir), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert cv2.imread(str(out)).shape[1] > 800
    bad = runner.invoke(app, ["curves", str(tmp_path)])
    assert bad.exit_code == 2 and "metrics.jsonl" in bad.output


def test_train_with_depth_images(tmp_path):
    logdir = tmp_path / "depth"
    args = ["train", "--preset", "debug", "--depth", "--steps", "160", "--logdir", str(logdir)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    payload = load_checkpoint(logdir)
    assert payload["obs_space"]["depth"] == [[1, 16, 16], "float32"]
    assert payload["counters"]["updates"] > 0


def test_train_under_the_wide_profile_records_it_and_resumes_with_it(tmp_path):
    logdir = tmp_path / "wide"
    args = ["train", "--preset", "debug", "--randomize", "wide", "--steps", "160"]
    result = runner.invoke(app, [*args, "--logdir", str(logdir)])
    assert result.exit_code == 0, result.output
    randomization = load_checkpoint(logdir)["config"]["env"]["randomization"]
    assert randomization["object_mass"] == [0.2, 1.0] and randomization["action_latency"] == [0, 2]
    more = ["train", "--resume", "--steps", "320", "--logdir", str(logdir)]
    result = runner.invoke(app, more)
    assert result.exit_code == 0, result.output
    assert load_checkpoint(logdir)["config"]["env"]["randomization"] == randomization


def test_first_goal_selection_screens_snapshots_in_order(run_dir, tmp_path, monkeypatch):
    """The paper's selection: the earliest snapshot that completes a goal on the screen."""
    import aerialpush.evaluation.selection as selection

    folder = tmp_path / "run" / "snapshots"
    folder.mkdir(parents=True)
    source = run_dir / "snapshots" / "step_000000200.pt"
    for steps in (300, 100, 200):  # listed out of order on purpose
        shutil.copy(source, folder / f"step_{steps:09d}.pt")
    goals_by_call = iter([0, 3, 5])

    def fake_evaluate(config, make_policy, show_progress, depth_size):
        return {"results": [{"completions": [next(goals_by_call), 0]}]}

    monkeypatch.setattr(selection, "evaluate", fake_evaluate)
    chosen, screened = selection.first_goal_snapshot(tmp_path / "run")
    assert chosen == folder / "step_000000200.pt"
    assert [(s.env_steps, s.goals) for s in screened] == [(100, 0), (200, 3)]


def test_best_selection_screens_every_snapshot_and_keeps_the_most_goals(
    run_dir, tmp_path, monkeypatch
):
    """`best`: every snapshot screened; the most goals wins, the later one on a tie."""
    import aerialpush.evaluation.selection as selection

    folder = tmp_path / "run" / "snapshots"
    folder.mkdir(parents=True)
    source = run_dir / "snapshots" / "step_000000200.pt"
    for steps in (100, 200, 300, 400):
        shutil.copy(source, folder / f"step_{steps:09d}.pt")
    goals = {100: 0, 200: 7, 300: 2, 400: 7}
    calls = iter(sorted(goals))

    def fake_evaluate(config, make_policy, show_progress, depth_size):
        return {"results": [{"completions": [goals[next(calls)], 0]}]}

    monkeypatch.setattr(selection, "evaluate", fake_evaluate)
    chosen, screened = selection.best_snapshot(tmp_path / "run")
    assert chosen == folder / "step_000000400.pt"  # 7 goals at 200 and 400: the later one
    assert [(s.env_steps, s.goals) for s in screened] == sorted(goals.items())
    goals.update({200: 0, 400: 0, 300: 0})
    calls = iter(sorted(goals))
    assert selection.best_snapshot(tmp_path / "run")[0] is None  # no goal anywhere: no choice
    goals[300] = 1
    calls = iter(sorted(goals))
    assert selection.resolve_checkpoint(tmp_path / "run", "best") == folder / "step_000000300.pt"


def test_eval_select_first_goal_from_the_cli(run_dir, tmp_path, monkeypatch):
    import aerialpush.evaluation.selection as selection

    tiny = selection.SCREEN.__class__(policy="screen", frictions=(0.4,), envs=1, seconds=1.0)
    monkeypatch.setattr(selection, "SCREEN", tiny)
    args = ["eval", "--checkpoint", str(run_dir), "--select", "first-goal", "--envs", "1"]
    result = runner.invoke(app, [*args, "--seconds", "1"])
    assert result.exit_code == 2  # the debug agent completes nothing in 1 s
    assert "no snapshot" in result.output and "completes a goal" in result.output
    snapshot = run_dir / "snapshots" / "step_000000200.pt"
    for select in ("first-goal", "best"):
        result = runner.invoke(app, ["eval", "--checkpoint", str(snapshot), "--select", select])
        assert result.exit_code == 2 and f"--select {select} needs a run directory" in result.output
