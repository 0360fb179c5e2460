"""The Dreamer agent end to end on a tiny env with the PushEnv contract (mechanics, not learning)."""

import math

import pytest
import torch

from aerialpush.agent.behavior import BehaviorConfig
from aerialpush.agent.dreamer import Dreamer, DreamerConfig
from aerialpush.agent.replay import SequenceReplay
from aerialpush.agent.rssm import RSSMConfig
from aerialpush.agent.world_model import COMPLETION_METRICS, WorldModelConfig
from tests.point_mass import PointMass


def _small_agent(env, precision="fp32", compile=False, **options):
    cfg = DreamerConfig(
        world_model=WorldModelConfig(
            rssm=RSSMConfig(deter=32, hidden=32, groups=4, classes=4), units=32
        ),
        behavior=BehaviorConfig(units=32, horizon=5),
        precision=precision,
        compile=compile,
        **options,
    )
    return Dreamer(env.obs_space, env.action_dim, env.num_envs, cfg)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_collect_train_and_act(precision):
    torch.manual_seed(0)
    env = PointMass(4)
    agent = _small_agent(env, precision)
    replay = SequenceReplay(env.obs_space, env.action_dim, env.num_envs, capacity=200)
    obs, prev = env.reset(), torch.zeros(4, 2)
    for _ in range(60):
        action = agent.act(obs)
        assert action.shape == (4, 2) and action.abs().max() <= 1.0
        replay.add({**{k: obs[k] for k in env.obs_space}, "action": prev})
        obs = env.step(action)
        prev = torch.where(obs["is_first"][:, None], 0.0, action)
    before = [p.clone() for p in agent.behavior.actor.parameters()]
    metrics = agent.train_step(replay.sample(8, 16))
    assert all(math.isfinite(v) for k, v in metrics.items() if k not in COMPLETION_METRICS)
    assert {"wm/loss", "wm/reward", "ac/return", "ac/actor_loss", "ac/critic_loss"} <= set(metrics)
    assert any(
        not torch.equal(a, b)
        for a, b in zip(before, agent.behavior.actor.parameters(), strict=True)
    )
    # parameters, optimiser state and the losses stay float32 under bfloat16 autocast
    assert all(p.dtype == torch.float32 for p in agent.world_model.parameters())


def test_compile_must_be_a_bool():
    with pytest.raises(ValueError, match="compile"):
        DreamerConfig(compile="yes")


def test_unknown_precision_is_rejected():
    with pytest.raises(ValueError, match="precision"):
        DreamerConfig(precision="fp8")


def test_recurrent_state_resets_on_is_first():
    torch.manual_seed(0)
    env = PointMass(2)
    agent = _small_agent(env)
    obs = env.reset()
    agent.act(obs)
    first_deter = agent.state["deter"].clone()
    for _ in range(3):
        agent.act({**obs, "is_first": torch.zeros(2, dtype=torch.bool)})
    assert not torch.allclose(agent.state["deter"], first_deter)
    agent.act({**obs, "is_first": torch.tensor([True, False])})
    assert torch.allclose(agent.state["deter"][0], first_deter[0], atol=1e-6)
    assert not torch.allclose(agent.state["deter"][1], first_deter[1])
