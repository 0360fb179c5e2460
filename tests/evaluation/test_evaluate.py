"""Evaluation runs: a cache of evaluation envs is built once and reused."""

import pytest

from aerialpush.evaluation.evaluate import EvalConfig, evaluate_task
from aerialpush.evaluation.policies import ScriptedPolicy


def test_evaluation_envs_are_built_once_and_reused():
    config = EvalConfig(tasks=("alternating",), frictions=(0.3, 0.5), envs=2, seconds=1.0)
    cache: dict = {}
    first = evaluate_task("alternating", config, ScriptedPolicy, envs=cache)
    assert list(cache) == [("alternating", 0)]
    env = cache[("alternating", 0)]
    assert env.num_envs == 4 and env.config.eval_mode
    assert env.sim.friction.tolist() == pytest.approx([0.3, 0.3, 0.5, 0.5])
    second = evaluate_task("alternating", config, ScriptedPolicy, envs=cache)
    assert cache[("alternating", 0)] is env  # reused, not rebuilt
    assert [r["friction"] for r in second] == [0.3, 0.5]
    assert all(r["envs"] == 2 and len(r["completions"]) == 2 for r in first + second)
