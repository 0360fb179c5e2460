"""The scripted pusher: privileged-state baseline through the agent's action space."""

import torch

import aerialpush as ap
from aerialpush.evaluation.policies import ScriptedPolicy
from aerialpush.evaluation.rollout import rollout
from aerialpush.task.scripted import PUSH


def _run(task: str, friction: float, seconds: float, num_envs: int = 2):
    env = ap.PushEnv(
        ap.EnvConfig(
            num_envs=num_envs, task=task, friction=friction, depth=False, eval_mode=True, seed=7
        )
    )
    policy = ScriptedPolicy(env)
    goals = torch.zeros(num_envs)
    pushed = torch.zeros(num_envs, dtype=torch.bool)

    def check(k, obs):
        nonlocal goals, pushed
        assert obs["state"].shape == (num_envs, 16)
        goals += (obs["log/reward_completion"] > 0).float()
        pushed |= policy.pusher.phase == PUSH

    result = rollout(env, policy, round(seconds / env.config.control_dt), check)
    assert torch.equal(result.goals.float(), goals)  # one episode: the env's own count agrees
    return goals, pushed


def test_scripted_pusher_completes_alternating_goals():
    goals, pushed = _run("alternating", 0.2, 40.0)
    assert pushed.all()
    assert (goals >= 3).all(), goals  # measured: 10 per 100 s at mu 0.2 (docs/agent.md)


def test_scripted_pusher_reaches_a_random_goal():
    goals, _ = _run("random", 0.4, 30.0)
    assert goals.sum() >= 1, goals
