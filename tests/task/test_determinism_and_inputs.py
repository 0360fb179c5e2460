"""Determinism, long random rollouts, bad input, and the Gymnasium adapter."""

import math

import numpy as np
import pytest
import torch

import aerialpush as ap
from aerialpush.task.gym_vector import PushVectorEnv


def _rollout(env, steps, seed):
    g = torch.Generator().manual_seed(seed)
    obs = env.reset()
    trace = [obs["state"].clone()]
    raw = []
    for _ in range(steps):
        obs = env.step(torch.rand(env.num_envs, 4, generator=g) * 2 - 1)
        trace.append(obs["state"].clone())
        raw.append(env.sim.raw_state().clone())
    return torch.stack(trace), torch.stack(raw), env.goal_xy.clone()


def test_same_seed_same_actions_bit_identical():
    cfg = ap.EnvConfig(num_envs=8, task="random", depth=False, seed=3)
    a = _rollout(ap.PushEnv(cfg), 150, seed=1)
    b = _rollout(ap.PushEnv(cfg), 150, seed=1)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])


def test_different_seeds_give_different_random_goals():
    goals = []
    for seed in (0, 1):
        env = ap.PushEnv(ap.EnvConfig(num_envs=8, task="random", depth=False, seed=seed))
        env.reset()
        goals.append(env.goal_xy.clone())
    assert not torch.equal(goals[0], goals[1])
    for g in goals:  # drawn inside the table top margins, >= 0.15 m from the cube's start
        assert (g[:, 0].abs() <= 0.325 + 1e-6).all() and (g[:, 1].abs() <= 0.175 + 1e-6).all()
        assert ((g - torch.tensor([-0.25, 0.0])).norm(dim=-1) >= 0.15).all()


def test_random_goal_sequence_keeps_separation():
    env = ap.PushEnv(ap.EnvConfig(num_envs=64, task="random", depth=False, seed=5))
    env.reset()
    prev = env.goal_xy.clone()
    obj = torch.zeros(64, 2)
    for _ in range(20):
        new = env._goals.next(prev, obj)
        assert ((new - prev).norm(dim=-1) >= 0.15).all()
        assert ((new - obj).norm(dim=-1) >= 0.15).all()
        prev = new


def test_no_nan_or_explosion_over_100k_random_env_steps():
    env = ap.PushEnv(ap.EnvConfig(num_envs=128, task="random", depth=False, seed=0))
    g = torch.Generator().manual_seed(0)
    env.reset()
    steps = math.ceil(100_000 / env.num_envs)
    worst_speed = 0.0
    episodes_ended = 0
    for _ in range(steps):
        obs = env.step(torch.rand(env.num_envs, 4, generator=g) * 2 - 1)
        assert torch.isfinite(obs["state"]).all() and torch.isfinite(obs["reward"]).all()
        raw = env.sim.raw_state()
        worst_speed = max(worst_speed, raw[:, :, 7:10].norm(dim=-1).max().item())
        assert (raw[:, :, 0:2].abs() <= 2.5 + 0.05).all()  # nothing leaves the room
        assert (raw[:, :, 2] >= -0.02).all() and (raw[:, :, 2] <= 3.02).all()
        episodes_ended += int(obs["is_last"].sum())
    assert worst_speed < 10.0
    assert episodes_ended > 0  # random flight crashes: terminations are exercised


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(task="circle"), "unknown task"),
        (dict(friction=2.5), "outside"),
        (dict(friction=-0.1), "outside"),
        (dict(friction=float("nan")), "outside"),
        (dict(friction=[0.2, 0.3]), "2 values for 4 envs"),
    ],
)
def test_bad_config_raises_clear_error(changes, message):
    with pytest.raises(ValueError, match=message):
        ap.EnvConfig(num_envs=4, **{k: v for k, v in changes.items() if k != "num_envs"}).replace(
            **{k: v for k, v in changes.items() if k == "num_envs"}
        )


def test_bad_actions_raise_and_leave_state_untouched():
    env = ap.PushEnv(ap.EnvConfig(num_envs=4, depth=False))
    env.reset()
    env.step(torch.zeros(4, 4))
    before = env.sim.raw_state().clone()
    bad = [torch.zeros(3, 4), torch.zeros(4, 3), torch.zeros(4, 4, dtype=torch.int64)]
    nan = torch.zeros(4, 4)
    nan[2, 1] = float("nan")
    inf = torch.zeros(4, 4)
    inf[0, 0] = float("inf")
    for action, message in zip(
        [*bad, nan, inf], ["shape", "shape", "float", r"envs \[2\]", r"envs \[0\]"], strict=True
    ):
        with pytest.raises(ValueError, match=message):
            env.step(action)
    assert torch.equal(env.sim.raw_state(), before)


def test_simulator_rejects_bad_values(sim):
    before = sim.raw_state().clone()
    with pytest.raises(ValueError, match="friction"):
        sim.set_friction(3.0)
    with pytest.raises(ValueError, match="friction"):
        sim.set_friction(torch.tensor([0.1, 0.2]))
    with pytest.raises(ValueError, match="non-finite"):
        sim.set_state(object_pos=torch.tensor([float("nan"), 0.0, 1.0]))
    with pytest.raises(ValueError, match="unknown state field"):
        sim.set_state(object_size=torch.ones(3))
    with pytest.raises(ValueError, match="velocity"):
        sim.command_velocity(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="num_envs"):
        ap.Simulator(0)
    assert torch.equal(sim.raw_state(), before)
    assert sim.friction.tolist() == [0.5] * 4


def test_gymnasium_vector_adapter():
    venv = PushVectorEnv(ap.EnvConfig(num_envs=3, depth=True, depth_size=16))
    obs, info = venv.reset(seed=1)
    assert obs["state"].shape == (3, 16) and obs["depth"].shape == (3, 1, 16, 16)
    assert venv.action_space.shape == (3, 4)
    obs, reward, terminated, truncated, info = venv.step(np.zeros((3, 4), np.float32))
    assert reward.shape == (3,) and terminated.dtype == bool and truncated.dtype == bool
    assert "log/goals_completed" in info
    assert venv.observation_space.contains(obs)
