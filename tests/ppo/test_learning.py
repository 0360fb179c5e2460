"""PPO learns: on the point mass (reach the origin, reward -|p| per step), the greedy policy
beats the zero-action policy (about -38 per 50-step episode) and reaches the threshold that the
DreamerV3 test uses (a good policy: about -15). Also a seconds-long smoke run of the loop."""

import math

import torch

from aerialpush.ppo.config import PPOConfig
from aerialpush.ppo.learner import PPO
from aerialpush.training.ppo_loop import PPOTrainer
from tests.point_mass import PointMass

THRESHOLD = -25.0  # mean greedy return per episode, as tests/agent/test_learning.py


def greedy_return(learner: PPO, episodes: int = 32, seed: int = 99) -> float:
    env = PointMass(episodes, seed=seed)
    obs = env.reset()
    total = torch.zeros(episodes)
    for _ in range(env.episode_steps):
        obs = env.step(learner.act(obs))
        total += obs["reward"]
    return float(total.mean())


def test_loop_counts_steps_updates_and_episodes():
    torch.manual_seed(0)
    env = PointMass(8, seed=0)
    learner = PPO(env.obs_space, env.action_dim, 8, PPOConfig(rollout_steps=16, hidden=(16,)))
    trainer = PPOTrainer(env, learner)
    trainer.run(8 * 60)  # 60 steps per env: 3 updates (at steps 17, 33, 49), one episode each
    assert trainer.counters.env_steps == 480
    assert trainer.counters.updates == learner.updates == 3
    assert trainer.counters.episodes == 8
    assert len(trainer.stats.pop()) == 8
    metrics = trainer.pop_metrics()
    assert math.isfinite(metrics["ppo/value"]) and metrics["ppo/minibatch_steps"] == 20
    assert trainer.pop_metrics() == {}


def test_ppo_learns_point_mass():
    torch.manual_seed(0)
    env = PointMass(64, seed=0)
    config = PPOConfig(rollout_steps=64, epochs=8, minibatches=4, hidden=(64, 64), lr=1e-3)
    learner = PPO(env.obs_space, env.action_dim, env.num_envs, config)
    trainer = PPOTrainer(env, learner)
    history = []
    for rounds in range(1, 6):  # up to 5 x 20 updates of 64 x 64 steps; passes after 20 (~5 s)
        trainer.run(rounds * 20 * 64 * 64)
        history.append(round(greedy_return(learner), 1))
        if history[-1] > THRESHOLD:
            break
    assert history[-1] > THRESHOLD, f"greedy returns per 20 updates: {history}"
