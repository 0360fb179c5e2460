"""The agent's optional training targets against hand-computed values: raw-space two-hot,
replay lambda-returns, the reward offset, continue targets, the running vector scale and the
burn-in; and one train step of the agent with all of them on."""

import math

import pytest
import torch

from aerialpush.agent.behavior import Behavior, BehaviorConfig
from aerialpush.agent.distributions import SymexpTwoHot, TwoHot, make_two_hot
from aerialpush.agent.dreamer import Dreamer, DreamerConfig
from aerialpush.agent.obs_scale import RunningScale
from aerialpush.agent.replay import SequenceReplay
from aerialpush.agent.returns import lambda_returns, replay_lambda_returns
from aerialpush.agent.rssm import RSSMConfig
from aerialpush.agent.world_model import COMPLETION_METRICS, WorldModel, WorldModelConfig
from tests.point_mass import PointMass

SMALL_RSSM = RSSMConfig(deter=16, hidden=16, groups=2, classes=4)
OBS_SPACE = {
    "state": ((3,), torch.float32),
    "reward": ((), torch.float32),
    "is_first": ((), torch.bool),
    "is_last": ((), torch.bool),
    "is_terminal": ((), torch.bool),
}


def _mixture_logits(two_hot: TwoHot, values: list[float], probs: list[float]) -> torch.Tensor:
    """The CE-optimal logits for a target that is values[i] with probability probs[i]: the log
    of the mixture of the values' two-hot encodings."""
    mix = sum(p * two_hot.encode(torch.tensor(v)) for v, p in zip(values, probs, strict=True))
    return torch.log(mix)


@pytest.mark.parametrize(
    ("values", "probs", "symlog_decode"),
    [
        ([1000.0, -1500.0], [0.3, 0.7], -20.05),  # return: true mean -750
        ([1500.0, -5.0], [0.02, 0.98], -4.03),  # reward: true mean 25.1
    ],
)
def test_raw_two_hot_decodes_a_mixture_to_its_mean(values, probs, symlog_decode):
    mean = sum(v * p for v, p in zip(values, probs, strict=True))
    raw = SymexpTwoHot()
    assert raw.mean(_mixture_logits(raw, values, probs)).item() == pytest.approx(mean, rel=1e-5)
    # the contrast: the symlog-space head decodes symexp(E[symlog y]), far from the mean
    # (the bias documented in TwoHot and in docs/agent.md)
    symlog_head = TwoHot()
    got = symlog_head.mean(_mixture_logits(symlog_head, values, probs)).item()
    assert got == pytest.approx(symlog_decode, abs=0.05)
    assert abs(got - mean) > 25.0


def test_raw_two_hot_bins_and_deterministic_round_trips():
    raw = make_two_hot("raw", 255)
    assert isinstance(raw, SymexpTwoHot) and len(raw.bins) == 255
    assert torch.equal(raw.bins, -raw.bins.flip(0))  # symmetric about exactly 0
    assert raw.bins[127].item() == 0.0
    assert raw.bins[-1].item() == pytest.approx(math.expm1(20.0), rel=1e-6)
    assert (raw.bins[1:] > raw.bins[:-1]).all()
    values = torch.tensor([0.0, 1e-3, -3.0, 1500.0, -1500.0])
    enc = raw.encode(values)
    assert torch.allclose(enc.sum(-1), torch.ones(5))
    assert torch.allclose((enc * raw.bins).sum(-1), values, rtol=1e-6, atol=0.0)  # raw space
    decoded = raw.mean(torch.log(enc))
    assert decoded[0].item() == 0.0
    assert torch.allclose(decoded[1:], values[1:], rtol=1e-4, atol=0.0)
    # beyond the outermost bins, targets clamp (as the symlog head's do)
    assert raw.mean(torch.log(raw.encode(torch.tensor(1e10)))).item() == raw.bins[-1].item()
    assert (raw.loss(torch.log(enc + 1e-12), values) >= 0).all()
    with pytest.raises(ValueError, match="odd"):
        SymexpTwoHot(254)
    with pytest.raises(ValueError, match="two-hot space"):
        make_two_hot("linear", 255)


def test_raw_two_hot_uniform_logits_decode_to_exactly_zero():
    raw = SymexpTwoHot()
    assert (raw.mean(torch.zeros(7, 3, 255)) == 0.0).all()
    assert (raw.mean(torch.full((4, 255), -3.7)) == 0.0).all()
    # zero-initialised heads with the raw two-hot predict 0
    wm = WorldModel(OBS_SPACE, 1, WorldModelConfig(rssm=SMALL_RSSM, units=8, two_hot_space="raw"))
    behavior = Behavior(wm.rssm.feat_dim, 1, BehaviorConfig(units=8, two_hot_space="raw"))
    feat = torch.randn(5, wm.rssm.feat_dim)
    assert (wm.two_hot.mean(wm.reward_head(feat)) == 0.0).all()
    assert (behavior.value(feat) == 0.0).all()
    assert (behavior.value(feat, slow=True) == 0.0).all()


def _flags(*rows: str) -> torch.Tensor:
    """'FTF..' strings (one per env) -> [T, B] bool."""
    return torch.tensor([[c == "T" for c in row] for row in rows]).T


def test_replay_lambda_returns_by_hand():
    # index t holds o_t and the reward received on arriving at o_t (0 where is_first).
    # env 0: an episode ends by termination at t = 3 (is_last too), the next starts at t = 4.
    # env 1: the same rewards, but a reset without is_last at t = 4 (as after a prefill).
    rewards = torch.tensor([0.0, 1.0, 2.0, 3.0, 0.0, 5.0])[:, None].repeat(1, 2)
    is_first = _flags("TFFFTF", "TFFFTF")
    is_last = _flags("FFFTFF", "FFFFFF")
    is_terminal = _flags("FFFTFF", "FFFFFF")
    bootstrap = torch.tensor([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])[:, None].repeat(1, 2)
    returns, weights = replay_lambda_returns(
        rewards, is_terminal, is_first, is_last, bootstrap, lam=0.5, gamma=0.9
    )
    assert returns.shape == weights.shape == (5, 2)
    # the step 3 -> 4 crosses episodes in both envs: no target there
    assert weights.T.tolist() == [[1, 1, 1, 0, 1], [1, 1, 1, 0, 1]]
    # env 0: R4 = r5 + g B5 (end of the window) = 5 + 0.9 * 60 = 59
    #        R2 = r3 (terminal: no bootstrap) = 3
    #        R1 = r2 + g ((1 - l) B2 + l R2) = 2 + 0.9 (0.5 * 30 + 0.5 * 3) = 16.85
    #        R0 = 1 + 0.9 (0.5 * 20 + 0.5 * 16.85) = 17.5825
    env0 = returns[:, 0].tolist()
    assert [env0[i] for i in (0, 1, 2, 4)] == pytest.approx([17.5825, 16.85, 3.0, 59.0])
    # env 1: no termination at 3, the chain is cut before the reset: R2 = r3 + g B3 = 39
    #        R1 = 2 + 0.9 (0.5 * 30 + 0.5 * 39) = 33.05; R0 = 1 + 0.9 (0.5 * 20 + 0.5 * 33.05)
    env1 = returns[:, 1].tolist()
    assert [env1[i] for i in (0, 1, 2, 4)] == pytest.approx([24.8725, 33.05, 39.0, 59.0])
    # lam = 1 without boundaries: the discounted sum of rewards plus the last bootstrap
    mc, w = replay_lambda_returns(
        rewards[1:4, :1],
        _flags("FFF"),
        _flags("FFF"),
        _flags("FFF"),
        bootstrap[1:4, :1],
        lam=1.0,
        gamma=0.9,
    )
    assert mc[:, 0].tolist() == pytest.approx([2 + 0.9 * 3 + 0.81 * 40, 3 + 0.9 * 40])
    assert w.tolist() == [[1.0], [1.0]]


def test_replay_value_loss_adds_its_scaled_term_to_the_critic_loss():
    torch.manual_seed(0)
    wm = WorldModel(OBS_SPACE, 1, WorldModelConfig(rssm=SMALL_RSSM, units=8))
    T, B, K = 6, 3, 4
    batch = {
        "state": torch.randn(T, B, 3),
        "reward": torch.randn(T, B),
        "is_first": _flags("TFFFTF", "FFFFFF", "FFTFFF"),
        "is_last": _flags("FFFTFF", "FFFFFF", "FFFFFF"),
        "is_terminal": _flags("FFFTFF", "FFFFFF", "FFFFFF"),
        "action": torch.zeros(T, B, 1),
    }
    _, posts, _ = wm.loss(batch)
    posts = {k: v.detach() for k, v in posts.items()}
    replay = {k: batch[k] for k in ("reward", "is_terminal", "is_first", "is_last")}
    off = Behavior(wm.rssm.feat_dim, 1, BehaviorConfig(units=8, horizon=3, imagine_starts=K))
    on = Behavior(
        wm.rssm.feat_dim,
        1,
        BehaviorConfig(units=8, horizon=3, imagine_starts=K, replay_value_scale=0.3),
    )
    on.load_state_dict(off.state_dict())
    torch.nn.init.normal_(off.critic[-1].weight, std=0.1)  # a critic that predicts something
    on.load_state_dict(off.state_dict())
    torch.manual_seed(1)
    _, loss_off, m_off = off.loss(wm, posts, replay)
    torch.manual_seed(1)
    _, loss_on, m_on = on.loss(wm, posts, replay)
    assert m_on["ac/return"] == m_off["ac/return"]  # the same imagination
    assert loss_on.item() == pytest.approx(loss_off.item() + 0.3 * m_on["ac/replay_value_loss"])
    # the term itself: on the last K states, bootstrapped by the imagination return from each
    torch.manual_seed(1)
    start = {k: v[-K:].reshape(-1, *v.shape[2:]) for k, v in posts.items()}
    img_feat, _, img_rewards, img_continues = on.imagine(wm, start)
    img_returns = lambda_returns(img_rewards, on.value(img_feat), img_continues, 0.95, 0.997)
    last = {k: v[-K:] for k, v in replay.items()}
    target, weight = replay_lambda_returns(
        last["reward"],
        last["is_terminal"],
        last["is_first"],
        last["is_last"],
        img_returns[0].view(K, B),
        0.95,
        0.997,
    )
    assert weight[:, 0].tolist() == [1.0, 0.0, 1.0]  # steps 2..5 of env 0: 3 -> 4 crosses
    feat = wm.rssm.feat({k: v[-K:] for k, v in posts.items()})[:-1]
    logits = on.critic(feat)
    expected = weight * (
        on.two_hot.loss(logits, target) + on.two_hot.loss(logits, on.value(feat, slow=True))
    )
    assert m_on["ac/replay_value_loss"] == pytest.approx(expected.mean().item(), rel=1e-5)
    with pytest.raises(ValueError, match="replayed sequences"):
        on.loss(wm, posts)
    assert {"diag/critic_bias", "diag/critic_value", "diag/real_return"} <= set(m_off)
    assert {"ac/std/0"} <= set(m_off) and "ac/replay_value_loss" not in m_off


def _wm_batch(reward: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """A [5, 2] world-model batch: a completion (1500) at t = 2 in both envs, terminations at
    (t, env) = (0, 1) and (2, 0), vector dims of very different spread."""
    torch.manual_seed(0)
    if reward is None:
        reward = torch.tensor([0.0, -3.25, 1500.0, 7.5, -1.0])[:, None].repeat(1, 2)
    return {
        "state": torch.randn(5, 2, 3) * torch.tensor([0.001, 1.0, 30.0]),
        "reward": reward,
        "is_first": torch.zeros(5, 2, dtype=torch.bool),
        "is_last": torch.zeros(5, 2, dtype=torch.bool),
        "is_terminal": _flags("FFTFF", "TFFFF"),
        "action": torch.zeros(5, 2, 1),
    }


def _reward_ce(wm: WorldModel, posts: dict, target: torch.Tensor, burn_in: int = 0) -> float:
    logits = wm.reward_head(wm.rssm.feat(posts))
    return wm.two_hot.loss(logits, target)[burn_in:].mean().item()


@pytest.mark.parametrize("space", ["symlog", "raw"])
def test_reward_offset_shifts_the_reward_target_by_exactly_the_offset(space):
    batch = _wm_batch()
    plain = WorldModel(OBS_SPACE, 1, WorldModelConfig(rssm=SMALL_RSSM, units=8))
    shifted = WorldModel(
        OBS_SPACE,
        1,
        WorldModelConfig(rssm=SMALL_RSSM, units=8, reward_offset=9.0, two_hot_space=space),
    )
    assert torch.equal(plain.reward_target(batch), batch["reward"])
    assert torch.equal(shifted.reward_target(batch) - batch["reward"], torch.full((5, 2), 9.0))
    torch.nn.init.normal_(shifted.reward_head[-1].weight, std=0.1)
    torch.manual_seed(1)
    _, posts, metrics = shifted.loss(batch)
    assert metrics["wm/reward"] == pytest.approx(
        _reward_ce(shifted, posts, batch["reward"] + 9.0), rel=1e-5
    )
    # the diagnostic at completion steps is in env units (the offset taken off)
    pred = shifted.two_hot.mean(shifted.reward_head(shifted.rssm.feat(posts)))[2]
    assert metrics["wm/reward_pred_completion"] == pytest.approx(pred.mean().item() - 9.0)
    assert metrics["wm/reward_true_completion"] == 1500.0
    assert metrics["wm/completion_steps"] == 2.0
    no_completion = _wm_batch(reward=torch.zeros(5, 2))
    absent = shifted.loss(no_completion)[2]  # no completion in the batch: NaN, not reported
    assert all(math.isnan(absent[k]) for k in COMPLETION_METRICS)


@pytest.mark.parametrize("learn_terminations", [True, False])
def test_continue_targets(learn_terminations):
    batch = _wm_batch()
    cfg = WorldModelConfig(rssm=SMALL_RSSM, units=8, learn_terminations=learn_terminations)
    wm = WorldModel(OBS_SPACE, 1, cfg)
    target = wm.continue_target(batch)
    if learn_terminations:
        assert torch.equal(target, (~batch["is_terminal"]).float())
        assert target[0, 1].item() == 0.0 and target[2, 0].item() == 0.0
        assert target.sum().item() == 8.0
    else:
        assert torch.equal(target, torch.ones(5, 2))


def test_running_scale_merges_batches_and_is_saved_in_the_state_dict():
    torch.manual_seed(0)
    x = torch.randn(300, 3) * torch.tensor([0.001, 2.0, 50.0]) + torch.tensor([0.0, 1.0, -4.0])
    scale = RunningScale(3, floor=1e-2)
    assert torch.equal(scale.scale(), torch.ones(3))  # nothing seen yet
    scale.update(x[:100])
    scale.update(x[100:].view(20, 10, 3))
    expected = x.double().std(0, unbiased=False).clamp(min=1e-2).float()
    assert torch.allclose(scale.scale(), expected, rtol=1e-6)
    assert scale.scale()[0].item() == pytest.approx(1e-2)  # the floor

    batch = _wm_batch()
    cfg = WorldModelConfig(rssm=SMALL_RSSM, units=8, vector_scale="running")
    wm = WorldModel(OBS_SPACE, 1, cfg)
    wm.loss(batch)  # a training batch updates the statistics
    want = batch["state"].reshape(-1, 3).double().std(0, unbiased=False).clamp(min=1e-2).float()
    assert torch.allclose(wm.vec_scale.scale(), want, rtol=1e-6)
    assert torch.allclose(wm.vectors(batch), batch["state"] / want)
    state = wm.state_dict()
    assert {"vec_scale.count", "vec_scale.mean", "vec_scale.m2"} <= set(state)
    restored = WorldModel(OBS_SPACE, 1, cfg)
    assert not torch.allclose(restored.vectors(batch), wm.vectors(batch))
    restored.load_state_dict(state)
    assert torch.equal(restored.vectors(batch), wm.vectors(batch))
    assert torch.equal(restored.encode(batch), wm.encode(batch))
    # off by default: no buffers, so state_dicts of earlier runs load unchanged
    default = WorldModel(OBS_SPACE, 1, WorldModelConfig(rssm=SMALL_RSSM, units=8))
    assert not any(k.startswith("vec_scale") for k in default.state_dict())
    assert torch.equal(default.vectors(batch), batch["state"])


def test_burn_in_keeps_the_first_steps_out_of_the_losses():
    batch = _wm_batch()
    cfg = WorldModelConfig(rssm=SMALL_RSSM, units=8, burn_in=2)
    wm = WorldModel(OBS_SPACE, 1, cfg)
    torch.nn.init.normal_(wm.reward_head[-1].weight, std=0.1)
    torch.manual_seed(1)
    _, posts, metrics = wm.loss(batch)
    assert posts["deter"].shape[0] == 5  # all steps' posteriors come back
    assert metrics["wm/reward"] == pytest.approx(
        _reward_ce(wm, posts, batch["reward"], burn_in=2), rel=1e-5
    )
    assert metrics["wm/reward"] != pytest.approx(_reward_ce(wm, posts, batch["reward"]), rel=1e-3)
    with pytest.raises(ValueError, match="burn_in"):
        WorldModel(OBS_SPACE, 1, WorldModelConfig(rssm=SMALL_RSSM, units=8, burn_in=5)).loss(batch)


def test_config_fields_are_validated():
    with pytest.raises(ValueError, match="two_hot_space"):
        WorldModelConfig(two_hot_space="linear")
    with pytest.raises(ValueError, match="two_hot_space"):
        BehaviorConfig(two_hot_space="linear")
    with pytest.raises(ValueError, match="vector_scale"):
        WorldModelConfig(vector_scale="batch")
    with pytest.raises(ValueError, match="replay_value_scale"):
        BehaviorConfig(replay_value_scale=-1.0)


def test_train_step_with_every_option_on():
    torch.manual_seed(0)
    env = PointMass(4)
    cfg = DreamerConfig(
        world_model=WorldModelConfig(
            rssm=RSSMConfig(deter=32, hidden=32, groups=4, classes=4),
            units=32,
            two_hot_space="raw",
            reward_offset=9.0,
            learn_terminations=True,
            vector_scale="running",
            burn_in=3,
        ),
        behavior=BehaviorConfig(
            units=32, horizon=5, imagine_starts=6, two_hot_space="raw", replay_value_scale=0.3
        ),
    )
    agent = Dreamer(env.obs_space, env.action_dim, env.num_envs, cfg)
    replay = SequenceReplay(env.obs_space, env.action_dim, env.num_envs, capacity=200)
    obs, prev = env.reset(), torch.zeros(4, 2)
    for _ in range(70):
        action = agent.act(obs)
        replay.add({**{k: obs[k] for k in env.obs_space}, "action": prev})
        obs = env.step(action)
        prev = torch.where(obs["is_first"][:, None], 0.0, action)
    for _ in range(2):
        metrics = agent.train_step(replay.sample(8, 16))
    assert all(math.isfinite(v) for k, v in metrics.items() if k not in COMPLETION_METRICS)
    assert {"ac/replay_value_loss", "ac/replay_return", "diag/critic_bias", "ac/std/1"} <= set(
        metrics
    )
    # the reward offset is in the critic's units: the replayed returns include ~9 / step
    assert metrics["ac/replay_return"] > 0.0
    state = agent.state_dict()
    clone = Dreamer(env.obs_space, env.action_dim, env.num_envs, cfg)
    clone.load_state_dict(state)
    assert torch.equal(clone.world_model.vec_scale.count, agent.world_model.vec_scale.count)
    assert clone.world_model.vec_scale.count.item() == 2 * 8 * 16
