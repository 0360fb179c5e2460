"""A run stopped and resumed continues exactly as the uninterrupted run: the same parameters,
optimiser moments, replay, counters and env state after the same number of env steps, bit for
bit, for DreamerV3 and PPO (the debug presets)."""

import json
import shutil

import pytest
import torch

from aerialpush.config_io import apply_overrides
from aerialpush.runs.checkpoint import load_checkpoint
from aerialpush.runs.run_log import read_metrics
from aerialpush.runs.train_config import preset
from aerialpush.training.build import REPLAY
from aerialpush.training.train import train


def _leaves(tree, prefix=""):
    """(path, value) for every tensor and number of a nested checkpoint entry."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, f"{prefix}/{key}")
    elif isinstance(tree, (list, tuple)):
        for index, value in enumerate(tree):
            yield from _leaves(value, f"{prefix}/{index}")
    else:
        yield prefix, tree


def assert_identical(a, b, what: str) -> None:
    left, right = dict(_leaves(a)), dict(_leaves(b))
    assert left.keys() == right.keys(), what
    for path, value in left.items():
        other = right[path]
        if isinstance(value, torch.Tensor):
            assert value.dtype == other.dtype and torch.equal(value, other), f"{what}{path}"
        else:
            assert value == other, f"{what}{path}: {value} != {other}"


ARMS = {
    # env steps of the whole run, where it is stopped, overrides: DreamerV3 with an evaluation
    # in each part (it must not disturb the training's random state); PPO without (each
    # evaluation builds envs whose kernels Taichi compiles anew), stopped inside a rollout
    "dreamer": ("dreamer", 320, 160, ("eval_every=128",)),
    "ppo": ("ppo", 320, 136, ()),
    # the compiled update (its random draws from inductor, seeded from torch's state): ~5 min
    "dreamer-compiled": ("dreamer", 320, 160, ("agent.compile=true",)),
}


@pytest.mark.parametrize(
    "arm", [pytest.param(a, marks=pytest.mark.slow) if "compiled" in a else a for a in ARMS]
)
def test_a_resumed_run_continues_bit_for_bit(arm, tmp_path):
    algo, total, stop_at, overrides = ARMS[arm]
    config = apply_overrides(preset("debug", algo), [*overrides, f"steps={total}"])
    quiet = dict(show_progress=False, echo=lambda _: None)

    whole = tmp_path / "whole"
    train(config, whole, **quiet)

    parts = tmp_path / "parts"
    train(config.replace(steps=stop_at), parts, **quiet)
    stopped = load_checkpoint(parts)
    assert stopped["counters"]["env_steps"] == stop_at and "loop" in stopped
    shutil.copytree(parts, tmp_path / "moved")  # a resume from another directory, as a fresh clone
    with (tmp_path / "moved" / "metrics.jsonl").open("a") as log:  # as if the stopped process
        log.write(json.dumps({"env_steps": stop_at + 16, "lost": 1.0}) + "\n")  # went on
    train(config, tmp_path / "moved", resume=True, **quiet)
    records = read_metrics(tmp_path / "moved" / "metrics.jsonl")
    assert not any("lost" in r for r in records)  # the steps after the checkpoint: logged once
    assert [r["env_steps"] for r in records] == sorted(r["env_steps"] for r in records)

    one, two = load_checkpoint(whole), load_checkpoint(tmp_path / "moved")
    for key in ("agent", "loop"):
        assert_identical(one[key], two[key], key)
    counters = {k: v for k, v in one["counters"].items() if k != "seconds"}
    assert counters == {k: v for k, v in two["counters"].items() if k != "seconds"}
    assert counters["updates"] > 3
    if algo == "dreamer":
        replay = [torch.load(d / REPLAY, weights_only=True) for d in (whole, tmp_path / "moved")]
        assert_identical(replay[0], replay[1], "replay")
        # a replay file that does not belong to the checkpoint is one clear error
        shutil.copy(whole / REPLAY, parts / REPLAY)
        with pytest.raises(ValueError, match="replay"):
            train(config, parts, resume=True, **quiet)


def test_an_evaluation_cut_short_by_a_stop_comes_after_the_resume(tmp_path, monkeypatch):
    """A run that fails inside its first evaluation (at 128 env steps) saves its checkpoint on
    the way out; the resumed run evaluates first, not only at the next multiple (256)."""
    import aerialpush.training.train as train_module

    config = apply_overrides(preset("debug", "dreamer"), ["eval_every=128", "steps=320"])
    quiet = dict(show_progress=False, echo=lambda _: None)

    def broken(*args, **kwargs):
        raise RuntimeError("the evaluation env failed")

    evaluate = train_module.evaluate_agent
    monkeypatch.setattr(train_module, "evaluate_agent", broken)
    with pytest.raises(RuntimeError, match="evaluation env"):
        train(config, tmp_path, **quiet)
    stopped = load_checkpoint(tmp_path)["counters"]
    assert stopped["env_steps"] >= 128 and stopped["evaluated_steps"] == 0

    monkeypatch.setattr(train_module, "evaluate_agent", evaluate)
    train(config, tmp_path, resume=True, **quiet)
    steps = sorted(int(p.stem.split("_")[1]) for p in (tmp_path / "snapshots").glob("*.pt"))
    assert steps[0] == stopped["env_steps"] + config.env.num_envs < 256, steps
    assert steps[1:] == [256, 320]
    # the final evaluation (320) comes after the last checkpoint
    assert load_checkpoint(tmp_path)["counters"]["evaluated_steps"] == 256
