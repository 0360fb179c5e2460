"""The task kernels (kernels/task_logic.py) against the torch reference
(tests/task/reference_task.py): over rollouts that complete goals and end episodes by time limit, table
contact, room contact and the cube falling off, every flag, counter and end cause is identical
and every observation and reward agrees to float32 rounding."""

import collections

import pytest
import torch

import aerialpush as ap
from aerialpush.task.logic import END_CAUSES
from tests.task.reference_task import TorchTaskLogic

ENVS, STEPS = 32, 300


def _rollout(task: str, reference: bool, eval_mode: bool = False) -> list[dict]:
    config = ap.EnvConfig(
        num_envs=ENVS,
        depth=False,
        seed=3,
        task=task,
        eval_mode=eval_mode,
        episode_seconds=8.0,  # time limits within the rollout
        completion_radius=0.2,  # m: completions (and goal switches) within it
    )
    env = ap.PushEnv(config)
    if reference:
        env.task_logic = TorchTaskLogic.of(env)
    generator = torch.Generator().manual_seed(0)
    bias = torch.zeros(ENVS, 4)
    bias[0:8, 2] = -0.8  # descend onto the table
    bias[8:16, 0] = 1.0  # full speed ahead: into the cube, off the table, into the walls
    bias[16:24, 1] = 0.7  # turning
    steps = [env.reset()]
    for _ in range(STEPS):
        action = (torch.rand(ENVS, 4, generator=generator) * 2 - 1) * 0.5 + bias
        steps.append({k: v.clone() for k, v in env.step(action.clamp(-1, 1)).items()})
    return steps


# training mode on the alternating task, evaluation mode (table contact ends nothing) on random goals
@pytest.mark.parametrize("task, eval_mode", [("alternating", False), ("random", True)])
def test_task_kernels_agree_with_the_torch_reference(task, eval_mode):
    reference, kernel = _rollout(task, True, eval_mode), _rollout(task, False, eval_mode)
    exact = ["is_first", "is_last", "is_terminal", "log/end_cause", "log/goals_completed"]
    exact += ["log/episode_step", "priv/goal_xy"]
    for t, (a, b) in enumerate(zip(reference, kernel, strict=True)):
        assert a.keys() == b.keys()
        for name in exact:
            assert torch.equal(a[name], b[name]), f"{name} differs at step {t}"
        assert (a["state"] - b["state"]).abs().max() < 1e-5, f"state at step {t}"
        for name in ["reward", *(k for k in a if k.startswith("log/reward_"))]:
            # progress = 1000 per m of distance: float32 rounding of ~0.3 m distances is ~1e-4
            tolerance = 5e-4 + 1e-6 * a[name].abs().max()
            assert (a[name] - b[name]).abs().max() < tolerance, f"{name} at step {t}"
    # the rollout exercises what it checks
    causes = collections.Counter(
        END_CAUSES[int(c)]
        for step in reference
        for c, last in zip(step["log/end_cause"], step["is_last"], strict=True)
        if last
    )
    expected = {"time_limit", "vehicle_room_contact", "object_off_table"}
    assert expected <= set(causes), causes
    assert ("vehicle_table_contact" in causes) == (not eval_mode), causes
    assert max(int(s["log/goals_completed"].max()) for s in reference) >= 1
