"""LaProp against the update written out by hand, its adaptive clipping, the warm-up factor, and
the agent's options that select them."""

import pytest
import torch

from aerialpush.agent.dreamer import DreamerConfig
from aerialpush.agent.optim import LaProp, _adaptive_clip, warmup_factor
from aerialpush.agent.replay import SequenceReplay
from tests.agent.test_dreamer import _small_agent
from tests.point_mass import PointMass


def reference_laprop(p, grads, lr, b1, b2, eps):
    """Three LaProp steps of one tensor, in float64, from the formulas of the paper."""
    p, v, m = p.double().clone(), torch.zeros_like(p, dtype=torch.float64), None
    m = torch.zeros_like(v)
    for t, g in enumerate(grads, start=1):
        g = g.double()
        v = b2 * v + (1 - b2) * g**2
        u = g / ((v / (1 - b2**t)).sqrt() + eps)
        m = b1 * m + (1 - b1) * u
        p = p - lr * m / (1 - b1**t)
    return p


def test_laprop_steps_match_the_formulas():
    torch.manual_seed(0)
    start = torch.randn(5, 3)
    grads = [torch.randn(5, 3) for _ in range(3)]
    param = torch.nn.Parameter(start.clone())
    opt = LaProp([param], lr=1e-2, betas=(0.9, 0.99), eps=1e-8, agc=0.0)
    for g in grads:
        param.grad = g.clone()
        opt.step()
    expected = reference_laprop(start, grads, 1e-2, 0.9, 0.99, 1e-8)
    torch.testing.assert_close(param.detach().double(), expected, rtol=1e-5, atol=1e-7)
    # the first step moves every entry by lr (the gradient over its own RMS): sign descent
    param = torch.nn.Parameter(start.clone())
    opt = LaProp([param], lr=1e-2, eps=0.0, agc=0.0)
    param.grad = grads[0].clone()
    opt.step()
    torch.testing.assert_close(start - param.detach(), 1e-2 * grads[0].sign())


def test_adaptive_clipping_bounds_each_tensors_gradient_by_its_norm():
    # a gradient 1,000 times its parameter's norm is cut to agc times that norm; a small one
    # is kept; a zero parameter is clipped against the floor
    big = torch.nn.Parameter(torch.full((4,), 0.5))  # norm 1
    small = torch.nn.Parameter(torch.full((4,), 0.5))
    zero = torch.nn.Parameter(torch.zeros(4))
    grads = [torch.full((4,), 500.0), torch.full((4,), 0.01), torch.ones(4)]  # norms 1e3, 0.02, 2
    clipped = _adaptive_clip([big, small, zero], grads, 0.3, 1e-3)
    assert float(clipped[0].norm()) == pytest.approx(0.3, rel=1e-6)
    torch.testing.assert_close(clipped[1], grads[1])
    assert float(clipped[2].norm()) == pytest.approx(3e-4, rel=1e-6)
    # in a step: with momentum and RMS off (betas 0) it moves by lr along the clipped direction
    opt = LaProp([big], lr=0.1, betas=(0.0, 0.0), eps=0.0, agc=0.3)
    big.grad = grads[0].clone()
    opt.step()
    torch.testing.assert_close(big.detach(), torch.full((4,), 0.4))
    torch.testing.assert_close(big.grad, grads[0])  # the .grad field is left alone


def test_warmup_is_linear_then_one():
    assert [warmup_factor(u, 4) for u in range(6)] == [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]
    assert warmup_factor(0, 0) == 1.0


@pytest.mark.parametrize("bad", [dict(lr=0.0), dict(agc=-1.0), dict(betas=(0.9, 1.0))])
def test_bad_laprop_settings_are_errors(bad):
    with pytest.raises(ValueError, match="LaProp"):
        LaProp([torch.nn.Parameter(torch.zeros(1))], **bad)


def test_the_agent_warms_up_its_learning_rates_with_laprop():
    torch.manual_seed(0)
    env = PointMass(2, seed=0)
    agent = _small_agent(env, optimizer="laprop", warmup=4)
    assert all(isinstance(o, LaProp) for o in (agent.model_opt, agent.actor_opt, agent.critic_opt))
    replay = SequenceReplay(env.obs_space, env.action_dim, env.num_envs, capacity=100)
    obs = env.reset()
    for _ in range(20):
        replay.add({**{k: obs[k] for k in env.obs_space}, "action": torch.zeros(2, 2)})
        obs = env.step(torch.zeros(2, 2))
    rates = []
    for _ in range(5):
        agent.train_step(replay.sample(2, 8))
        rates.append(agent.actor_opt.param_groups[0]["lr"])
    expected = [agent.config.actor_lr * f for f in (0.25, 0.5, 0.75, 1.0, 1.0)]
    assert rates == pytest.approx(expected)
    assert agent.state_dict()["updates"] == 5
    with pytest.raises(ValueError, match="optimizer"):
        DreamerConfig(optimizer="sgd")
