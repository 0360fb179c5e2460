"""`aerialpush export`: the exported file, run step by step in a 200-step rollout of the env, acts
as the checkpoint's own greedy policy (the one `aerialpush eval` runs), for PPO and DreamerV3,
in ONNX (onnxruntime) and TorchScript; a checkpoint that is not one is one clear error."""

import dataclasses
import sys

import pytest
import torch
from typer.testing import CliRunner

from aerialpush.agent.dreamer import Dreamer
from aerialpush.cli import app
from aerialpush.config_io import apply_overrides, to_dict
from aerialpush.evaluation.policies import AgentPolicy
from aerialpush.export.onnx_file import onnx_metadata, onnx_session, run_onnx
from aerialpush.export.torchscript_file import load_torchscript, run_torchscript
from aerialpush.runs.checkpoint import load_agent, load_checkpoint, save_checkpoint, space_to_json
from aerialpush.runs.train_config import preset
from aerialpush.task.env import PushEnv

runner = CliRunner()
STEPS = 200
ENVS = 4
TOLERANCE = 1e-5
SUFFIX = {"onnx": "onnx", "torchscript": "pt"}


def export(checkpoint, out, fmt="onnx", *args: str):
    return runner.invoke(
        app, ["export", "--checkpoint", str(checkpoint), "--out", str(out), "--format", fmt, *args]
    )


class RecordedUniforms:
    """The policy's per-env streams, remembering the last uniforms drawn (the latent's sample)."""

    def __init__(self, streams):
        self.streams, self.last = streams, None

    def uniform(self, shape):
        self.last = self.streams.uniform(shape)
        return self.last

    def normal(self, shape):
        return self.streams.normal(shape)


def exported_step(path, fmt):
    """(inputs -> outputs, the file's metadata) for an exported file."""
    if fmt == "onnx":
        session = onnx_session(str(path))
        return (lambda inputs: run_onnx(session, inputs)), onnx_metadata(session)
    module, metadata = load_torchscript(str(path))
    return (lambda inputs: run_torchscript(module, inputs)), metadata


@pytest.mark.parametrize("algo", ["ppo", "dreamer"])
@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_the_file_acts_as_the_checkpoint(algo, fmt, request, tmp_path):
    run_dir = request.getfixturevalue(f"{algo}_run")
    out = tmp_path / f"policy.{SUFFIX[fmt]}"
    result = export(run_dir, out, fmt)
    assert result.exit_code == 0, result.output
    assert f"{algo} policy of" in result.output and out.is_file()
    step, metadata = exported_step(out, fmt)
    assert metadata["algo"] == algo and metadata["control_dt"] == pytest.approx(0.1)

    agent, config = load_agent(run_dir)
    env = PushEnv(dataclasses.replace(config.env, num_envs=ENVS, seed=11))
    policy = AgentPolicy(agent, env, explore=False, seed=7)  # what `aerialpush eval` runs
    if algo == "dreamer":
        policy.actor.noise = noise = RecordedUniforms(policy.actor.noise)
        assert metadata["inputs"] == [
            "state", "is_first", "prev_action", "deter", "stoch", "uniform"
        ]  # fmt: skip
        rssm = agent.world_model.rssm.config
        # the documented initial state: zeros (with is_first true on the first step)
        prev_action = torch.zeros(ENVS, 4)
        deter = torch.zeros(ENVS, rssm.deter)
        stoch = torch.zeros(ENVS, rssm.groups, rssm.classes)
    obs = env.reset()
    firsts = 0
    for k in range(STEPS):
        if k == STEPS // 2:  # a new episode in one env mid-rollout: its state must restart
            obs = env.reset(torch.tensor([False, True, False, False]))
        firsts += int(obs["is_first"].sum())
        want = policy.act(obs)
        if algo == "ppo":
            (action,) = step((obs["state"],))
        else:
            inputs = (obs["state"], obs["is_first"], prev_action, deter, stoch, noise.last)
            action, deter, stoch = step(inputs)
            prev_action = action
            # the state carried by the file is the agent's own
            assert (deter - policy.actor.state["deter"]).abs().max() <= 1e-4, k
            assert torch.equal(stoch, policy.actor.state["stoch"]), k
        assert action.shape == (ENVS, 4)
        assert (action - want).abs().max() <= TOLERANCE, (k, action, want)
        obs = env.step(want)
    assert firsts >= ENVS + 1


def test_a_depth_agent_exports_with_its_encoder(tmp_path):
    """A depth run's graph holds the CNN: the file takes the raw image beside the state (the
    export itself checks the file against the agent on sample inputs)."""
    config = apply_overrides(preset("debug"), ["env.depth=true", "env.depth_size=16"])
    obs_space = {
        "state": ((16,), torch.float32),
        "depth": ((1, 16, 16), torch.float32),
        **{flag: ((), torch.bool) for flag in ("is_first", "is_last", "is_terminal")},
        "reward": ((), torch.float32),
    }
    agent = Dreamer(obs_space, 4, 1, config.agent)
    checkpoint = tmp_path / "depth.pt"
    save_checkpoint(
        checkpoint,
        to_dict(config),
        agent.state_dict(),
        {"env_steps": 0},
        obs_space=space_to_json(obs_space),
        action_dim=4,
    )
    out = tmp_path / "depth.onnx"
    result = export(checkpoint, out)
    assert result.exit_code == 0, result.output
    metadata = onnx_metadata(onnx_session(str(out)))
    assert metadata["inputs"][:2] == ["state", "depth"]
    assert metadata["input_shapes"]["depth"] == ["N", 1, 16, 16]


def _foreign_checkpoints(tmp_path, ppo_run):
    random_bytes = tmp_path / "random.pt"
    random_bytes.write_bytes(torch.randint(0, 256, (4096,), dtype=torch.uint8).numpy().tobytes())
    not_a_run = tmp_path / "weights.pt"
    torch.save({"weights": torch.zeros(3)}, not_a_run)
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    payload = load_checkpoint(ppo_run)
    unknown_algo = tmp_path / "sac.pt"
    save_checkpoint(
        unknown_algo,
        {**payload["config"], "algo": "sac"},
        payload["agent"],
        payload["counters"],
        obs_space=payload["obs_space"],
        action_dim=payload["action_dim"],
    )
    return {
        random_bytes: "not a readable checkpoint",
        not_a_run: "not an aerialpush checkpoint",
        empty_dir: "does not exist",
        unknown_algo: "algo must be one of",
    }


def test_a_foreign_or_broken_checkpoint_is_one_clear_error(tmp_path, ppo_run):
    for path, message in _foreign_checkpoints(tmp_path, ppo_run).items():
        out = tmp_path / "policy.onnx"
        result = export(path, out)
        assert result.exit_code == 2, (path, result.output)
        assert isinstance(result.exception, SystemExit), result.exception
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines
        assert not out.exists()


def test_bad_options_are_one_clear_error(tmp_path, ppo_run, monkeypatch):
    out = tmp_path / "policy.onnx"
    cases = {
        ("--format", "tflite"): "unknown format 'tflite'",
        ("--select", "median"): "unknown selection 'median'",
        ("--select", "first-goal"): "has no training snapshots",
        ("--select", "best"): "has no training snapshots",
    }
    for args, message in cases.items():
        result = runner.invoke(
            app, ["export", "--checkpoint", str(ppo_run), "--out", str(out), *args]
        )
        assert result.exit_code == 2 and message in result.output, result.output
    result = export(ppo_run, tmp_path / "no" / "such" / "dir" / "policy.onnx")
    assert result.exit_code == 2 and "does not exist" in result.output, result.output
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if not installed
    result = export(ppo_run, out)
    assert result.exit_code == 2, result.output
    assert "needs onnxruntime" in result.output and "aerialpush[export]" in result.output
    result = export(ppo_run, tmp_path / "policy.pt", "torchscript")  # needs neither
    assert result.exit_code == 0, result.output
