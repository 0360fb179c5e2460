"""The scripted pusher: privileged-state baseline through the agent's action space."""

import torch

import aerialpush as ap
from aerialpush.scripted import PUSH, ScriptedPusher


def _run(task: str, friction: float, seconds: float, num_envs: int = 2):
    env = ap.PushEnv(
        ap.EnvConfig(
            num_envs=num_envs, task=task, friction=friction, depth=False, eval_mode=True, seed=7
        )
    )
    policy = ScriptedPusher.for_env(env)
    obs = env.reset()
    goals = torch.zeros(num_envs)
    pushed = torch.zeros(num_envs, dtype=torch.bool)
    for _ in range(round(seconds / env.config.control_dt)):
        policy.reset(obs["is_first"])
        action = policy.act(env.sim.raw_state(), env.goal_xy)
        assert action.shape == (num_envs, 4) and action.abs().max() <= 1.0
        obs = env.step(action)
        goals += (obs["log/reward_completion"] > 0).float()
        pushed |= policy.phase == PUSH
    return goals, pushed


def test_scripted_pusher_completes_alternating_goals():
    goals, pushed = _run("alternating", 0.2, 40.0)
    assert pushed.all()
    assert (goals >= 3).all(), goals  # measured: 10 per 100 s at mu 0.2 (README)


def test_scripted_pusher_reaches_a_random_goal():
    goals, _ = _run("random", 0.4, 30.0)
    assert goals.sum() >= 1, goals
