"""DreamerV3 components against hand-computed values."""

import math

import pytest
import torch

from aerialpush.agent.distributions import (
    BoundedNormal,
    TwoHot,
    categorical_kl,
    straight_through_sample,
    symexp,
    symlog,
    unimix_probs,
)
from aerialpush.agent.returns import ReturnNormalizer, lambda_returns
from aerialpush.agent.rssm import RSSM, RSSMConfig, kl_loss


def test_symlog_values_and_inverse():
    x = torch.tensor([-1000.0, -1.0, 0.0, 0.5, 1e4])
    assert symlog(torch.tensor([math.e - 1]))[0].item() == pytest.approx(1.0)
    assert symlog(torch.tensor([-(math.e - 1)]))[0].item() == pytest.approx(-1.0)
    assert torch.allclose(symexp(symlog(x)), x, rtol=1e-5)


def test_two_hot_encoding_and_round_trip():
    two_hot = TwoHot(bins=5, low=-2.0, high=2.0)  # bins at -2, -1, 0, 1, 2 (symlog space)
    y = symexp(torch.tensor([0.25, 1.0, -1.5]))
    enc = two_hot.encode(y)
    assert torch.allclose(enc[0], torch.tensor([0.0, 0.0, 0.75, 0.25, 0.0]), atol=1e-6)
    assert torch.allclose(enc[1], torch.tensor([0.0, 0.0, 0.0, 1.0, 0.0]), atol=1e-6)
    assert torch.allclose(enc[2], torch.tensor([0.5, 0.5, 0.0, 0.0, 0.0]), atol=1e-6)
    big = TwoHot()  # 255 bins on [-20, 20]
    values = torch.tensor([-1489.0, -3.25, 0.0, 0.7, 116.0, 1500.0])
    logits = torch.log(big.encode(values) + 1e-12)
    assert torch.allclose(big.mean(logits), values, rtol=1e-4, atol=1e-4)
    assert (big.loss(logits, values) >= 0).all()


def test_lambda_returns_by_hand():
    rewards = torch.tensor([1.0, 2.0])
    values = torch.tensor([0.5, 1.0, 3.0])
    continues = torch.tensor([1.0, 1.0])
    got = lambda_returns(rewards, values, continues, lam=0.5, gamma=0.9)
    # R1 = 2 + 0.9 (0.5 * 3 + 0.5 * 3) = 4.7; R0 = 1 + 0.9 (0.5 * 1 + 0.5 * 4.7) = 3.565
    assert got.tolist() == pytest.approx([3.565, 4.7])
    ended = lambda_returns(rewards, values, torch.tensor([1.0, 0.0]), lam=0.5, gamma=0.9)
    assert ended[1].item() == pytest.approx(2.0)  # no bootstrap past a terminal


def test_return_normalizer_percentiles_ema_and_floor():
    norm = ReturnNormalizer()
    norm.update(torch.linspace(0, 100, 10001))
    assert norm.scale().item() == pytest.approx(90.0, rel=1e-3)
    norm.update(torch.linspace(0, 10, 10001))
    assert norm.scale().item() == pytest.approx(0.99 * 90.0 + 0.01 * 9.0, rel=1e-3)
    small = ReturnNormalizer()
    small.update(torch.linspace(0, 0.1, 101))
    assert small.scale().item() == 1.0  # max(1, S): small returns are not amplified


def test_kl_with_free_nats():
    torch.manual_seed(0)
    post = torch.randn(3, 32, 4, requires_grad=True)
    loss, dyn, rep = kl_loss(post, post.detach().clone(), free_nats=1.0)
    assert torch.allclose(dyn, torch.zeros(3), atol=1e-6)
    assert torch.allclose(loss, torch.full((3,), 0.5 + 0.1))  # both terms clipped to the free nats
    loss.sum().backward()
    assert post.grad.abs().max().item() == 0.0  # below the free nats: no gradient
    far = torch.zeros(1, 32, 4)
    far[..., 0] = 10.0
    loss, dyn, rep = kl_loss(far, torch.zeros(1, 32, 4), free_nats=1.0)
    expected = categorical_kl(far, torch.zeros(1, 32, 4))
    assert dyn.item() == pytest.approx(expected.item()) and expected.item() > 1.0
    assert loss.item() == pytest.approx(0.6 * expected.item())


def test_unimix_and_straight_through():
    logits = torch.tensor([[100.0, 0.0, 0.0, 0.0]])
    probs = unimix_probs(logits, 0.01)
    assert probs[0, 1:].tolist() == pytest.approx([0.0025] * 3)
    assert probs.sum().item() == pytest.approx(1.0)
    p = torch.tensor([[0.2, 0.3, 0.5]], requires_grad=True)
    sample = straight_through_sample(p, torch.Generator().manual_seed(0))
    assert sample.sum().item() == pytest.approx(1.0) and set(
        sample.detach().flatten().tolist()
    ) <= {0.0, 1.0}
    (sample * torch.tensor([1.0, 2.0, 3.0])).sum().backward()
    assert p.grad.tolist() == [[1.0, 2.0, 3.0]]
    many = straight_through_sample(
        torch.tensor([0.2, 0.3, 0.5]).expand(40_000, 3), torch.Generator().manual_seed(1)
    )
    assert many.mean(0).tolist() == pytest.approx([0.2, 0.3, 0.5], abs=0.01)


def test_bounded_normal_action():
    dist = BoundedNormal(torch.full((2, 4), 5.0), torch.full((2, 4), -10.0))
    assert torch.allclose(dist.mode(), torch.tanh(torch.tensor(5.0)).expand(2, 4))
    assert dist.std.min().item() == pytest.approx(0.1, abs=1e-3)  # std bounded below
    a = dist.sample()
    assert a.shape == (2, 4) and a.abs().max() <= 1.0


def test_rssm_shapes_and_reset_on_is_first():
    torch.manual_seed(0)
    rssm = RSSM(RSSMConfig(deter=32, hidden=16, groups=4, classes=3), embed_dim=8, action_dim=4)
    T, B = 5, 2
    embed = torch.randn(T, B, 8)
    embed[3] = embed[0]
    actions = torch.randn(T, B, 4)
    is_first = torch.zeros(T, B, dtype=torch.bool)
    is_first[0] = True
    is_first[3, 0] = True  # env 0 starts a new episode at t = 3
    posts, priors = rssm.observe(embed, actions, is_first)
    assert posts["deter"].shape == (T, B, 32) and posts["stoch"].shape == (T, B, 4, 3)
    assert rssm.feat({k: v[0] for k, v in posts.items()}).shape == (B, rssm.feat_dim)
    # after the reset, env 0's recurrent state and posterior logits equal those at t = 0
    assert torch.allclose(posts["deter"][3, 0], posts["deter"][0, 0], atol=1e-6)
    assert torch.allclose(posts["logits"][3, 0], posts["logits"][0, 0], atol=1e-6)
    assert not torch.allclose(posts["deter"][3, 1], posts["deter"][0, 1])


def test_rssm_observe_matches_stepping_obs_step():
    """observe (prior head after the loop, split first layer) = obs_step fed the same samples."""
    torch.manual_seed(0)
    rssm = RSSM(RSSMConfig(deter=32, hidden=16, groups=4, classes=3), embed_dim=8, action_dim=4)
    T, B = 6, 3
    embed, actions = torch.randn(T, B, 8), torch.randn(T, B, 4)
    is_first = torch.zeros(T, B, dtype=torch.bool)
    is_first[0] = True
    is_first[4, 1] = True
    posts, priors = rssm.observe(embed, actions, is_first)
    state = rssm.initial(B)
    for t in range(T):
        post, prior = rssm.obs_step(state, actions[t], embed[t], is_first[t])
        assert torch.allclose(post["deter"], posts["deter"][t], atol=1e-5)
        assert torch.allclose(post["logits"], posts["logits"][t], atol=1e-5)
        assert torch.allclose(prior["logits"], priors["logits"][t], atol=1e-5)
        state = {**post, "stoch": posts["stoch"][t]}  # continue from observe's sample
