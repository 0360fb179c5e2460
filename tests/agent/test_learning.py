"""The agent learns: on the point mass (reach the origin, reward -|p| per step), the greedy policy
beats the zero-action and random policies by a wide margin after a few hundred updates.

Reference returns over 50-step episodes from starts uniform in [-1, 1]^2: random actions about
-77, zero action about -38, a good policy about -15.
"""

import pytest
import torch

from aerialpush.agent.behavior import BehaviorConfig
from aerialpush.agent.dreamer import Dreamer, DreamerConfig
from aerialpush.agent.replay import SequenceReplay
from aerialpush.agent.rssm import RSSMConfig
from aerialpush.agent.world_model import WorldModelConfig
from aerialpush.training.loop import Trainer
from tests.point_mass import PointMass

THRESHOLD = -25.0  # mean greedy return per episode


def greedy_return(agent: Dreamer, episodes: int = 32, seed: int = 99) -> float:
    env = PointMass(episodes, seed=seed)
    actor = agent.recurrent_actor(episodes)
    obs = env.reset()
    total = torch.zeros(episodes)
    for _ in range(env.episode_steps):
        obs = env.step(actor.act(obs, explore=False))
        total += obs["reward"]
    return float(total.mean())


def zero_return(episodes: int = 32, seed: int = 99) -> float:
    env = PointMass(episodes, seed=seed)
    env.reset()
    total = torch.zeros(episodes)
    for _ in range(env.episode_steps):
        total += env.step(torch.zeros(episodes, 2))["reward"]
    return float(total.mean())


@pytest.mark.parametrize(
    "precision, compile",
    [
        ("fp32", False),
        pytest.param("bf16", False, marks=pytest.mark.slow),
        pytest.param("fp32", True, marks=pytest.mark.slow, id="fp32-compiled"),
        pytest.param("bf16", True, marks=pytest.mark.slow, id="bf16-compiled"),
    ],
)
def test_dreamer_learns_point_mass(precision, compile):
    torch.manual_seed(0)
    env = PointMass(8, seed=0)
    config = DreamerConfig(
        world_model=WorldModelConfig(
            rssm=RSSMConfig(deter=64, hidden=64, groups=8, classes=8), units=64
        ),
        behavior=BehaviorConfig(units=64, horizon=15, actor_grad="dynamics"),  # the faster here
        model_lr=3e-4,
        actor_lr=1e-4,
        critic_lr=3e-4,
        precision=precision,
        compile=compile,
    )
    agent = Dreamer(env.obs_space, env.action_dim, env.num_envs, config)
    replay = SequenceReplay(env.obs_space, env.action_dim, env.num_envs, capacity=5000)
    # sequences of 16 steps: half the cost of 32 per update; seeds 0-3 passed after 800-1,000
    trainer = Trainer(env, agent, replay, batch=16, seq_len=16, train_every=8)
    generator = torch.Generator().manual_seed(0)
    trainer.prefill(800, lambda obs: torch.rand(8, 2, generator=generator) * 2 - 1)
    assert zero_return() < -30.0
    history = []
    for rounds in range(1, 8):  # up to 1,400 updates
        trainer.run(800 + rounds * 1600)
        history.append(round(greedy_return(agent), 1))
        if history[-1] > THRESHOLD:
            break
    assert history[-1] > THRESHOLD, f"greedy returns per 200 updates: {history}"
