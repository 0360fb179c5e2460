"""PPO units: GAE against a hand computation (a termination and a time-limit truncation), the
clipped losses against hand-computed values, the normalisers against NumPy, the rollout layout
under NEXT_STEP autoreset, and a checkpoint round trip through `torch.load(weights_only=True)`."""

import io
import math

import numpy as np
import pytest
import torch

from aerialpush.ppo.config import PPOConfig
from aerialpush.ppo.gae import gae
from aerialpush.ppo.learner import PPO
from aerialpush.ppo.loss import ppo_loss
from aerialpush.ppo.normalise import ReturnScaler, RunningMeanStd
from tests.point_mass import PointMass


def column(*values, dtype=torch.float32):
    return torch.tensor(values, dtype=dtype)[:, None]  # [T, 1]


def test_gae_matches_a_hand_computation_with_termination_and_truncation():
    # s_2 is terminal (after transition 1); the episode is cut by the time limit after s_4
    rewards = column(1.0, 2.0, 3.0, 4.0, 5.0)
    values = column(0.5, 1.0, 1.5, 2.0, 2.5)
    terminations = column(False, True, False, False, False, dtype=torch.bool)
    truncations = column(False, False, False, True, False, dtype=torch.bool)
    advantages, returns = gae(
        rewards, values, terminations, truncations, torch.tensor([3.0]), gamma=0.9, lam=0.8
    )
    # deltas: 1 + .9*1 - .5 = 1.4; 2 - 1 = 1 (terminal); 3 + .9*2 - 1.5 = 3.3;
    # 4 + .9*2.5 - 2 = 4.25 (bootstraps from the truncated episode's last value); 5 + .9*3 - 2.5 = 5.2
    # A4 = 5.2; A3 = 4.25 (not carried over the cut); A2 = 3.3 + .72*4.25; A1 = 1; A0 = 1.4 + .72*1
    expected = [2.12, 1.0, 6.36, 4.25, 5.2]
    assert advantages[:, 0].tolist() == pytest.approx(expected, abs=1e-6)
    assert returns[:, 0].tolist() == pytest.approx(
        [a + v for a, v in zip(expected, [0.5, 1.0, 1.5, 2.0, 2.5], strict=True)], abs=1e-6
    )


def test_gae_with_lambda_one_is_the_discounted_return_plus_bootstrap():
    rewards = torch.tensor([[1.0, 0.0], [2.0, 1.0], [3.0, 1.0]])  # [T=3, N=2]
    values = torch.tensor([[9.0, 1.0], [9.0, 2.0], [9.0, 3.0]])
    none = torch.zeros(3, 2, dtype=torch.bool)
    _, returns = gae(rewards, values, none, none, torch.tensor([10.0, 0.0]), gamma=0.5, lam=1.0)
    # env 0: R0 = 1 + .5*2 + .25*3 + .125*10; env 1: R0 = 0 + .5 + .25 + 0
    assert returns[0].tolist() == pytest.approx([1 + 1 + 0.75 + 1.25, 0.75])
    assert returns[2].tolist() == pytest.approx([3 + 5.0, 1.0])


def _loss_inputs():
    ratios = torch.tensor([1.1, 1.5, 0.5, 0.5])
    return {
        "log_prob": ratios.log(),
        "old_log_prob": torch.zeros(4),
        "advantages": torch.tensor([1.0, 2.0, -1.0, 1.0]),
        "values": torch.tensor([1.0, 2.0, 0.0, 3.0]),
        "old_values": torch.tensor([0.5, 2.0, 0.5, 3.0]),
        "returns": torch.tensor([2.0, 1.0, 1.0, 3.0]),
        "entropy": torch.tensor([1.0, 2.0, 3.0, 4.0]),
    }


def test_clipped_policy_loss_matches_hand_values():
    inputs = _loss_inputs()
    inputs["log_prob"].requires_grad_(True)
    loss = ppo_loss(**inputs, clip=0.2, value_coef=0.5, entropy_coef=0.01)
    # min(r A, clip(r) A): 1.1 (inside); min(3.0, 2.4) = 2.4; min(-0.5, -0.8) = -0.8; min(0.5, 0.8) = 0.5
    assert float(loss.policy.detach()) == pytest.approx(-(1.1 + 2.4 - 0.8 + 0.5) / 4)
    assert float(loss.value) == pytest.approx(0.5 * (1 + 1 + 1 + 0) / 4)
    assert float(loss.entropy) == pytest.approx(2.5)
    assert float(loss.total.detach()) == pytest.approx(-0.8 + 0.5 * 0.375 - 0.01 * 2.5)
    assert float(loss.clip_fraction) == pytest.approx(3 / 4)
    kl = sum((r - 1) - math.log(r) for r in (1.1, 1.5, 0.5, 0.5)) / 4
    assert float(loss.approx_kl) == pytest.approx(kl, rel=1e-5)
    loss.policy.backward()
    # d/dlogp of -r A / B: the clipped sample 1 and the pessimistic-clipped sample 2 get no gradient
    grad = inputs["log_prob"].grad.tolist()
    assert grad == pytest.approx([-1.1 / 4, 0.0, 0.0, -0.5 / 4])


def test_value_clipping_takes_the_larger_error():
    inputs = _loss_inputs()
    off = ppo_loss(**inputs, clip=0.2, value_clip=0.0)
    on = ppo_loss(**inputs, clip=0.2, value_clip=0.2)
    assert float(off.value) == pytest.approx(0.375)
    # clipped values 0.7, 2.0, 0.3, 3.0: errors max(1, 1.69), max(1, 1), max(1, 0.49), 0
    assert float(on.value) == pytest.approx(0.5 * (1.69 + 1 + 1 + 0) / 4)


def test_running_mean_std_matches_numpy():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 3)) * [1, 10, 0.1] for n in (5, 17, 1, 40)]
    stats = RunningMeanStd((3,), clip=1e9)
    for batch in batches:
        stats.update(torch.from_numpy(batch))
    everything = np.concatenate(batches)
    np.testing.assert_allclose(stats.mean.numpy(), everything.mean(0), rtol=1e-12)
    np.testing.assert_allclose(stats.var.numpy(), everything.var(0), rtol=1e-10)
    assert float(stats.count) == 63
    x = torch.tensor([[0.0, 1.0, 2.0]])
    expected = (x.numpy() - everything.mean(0)) / np.sqrt(everything.var(0) + 1e-8)
    np.testing.assert_allclose(stats.normalise(x).numpy(), expected, rtol=1e-5)
    clipped = RunningMeanStd((3,), clip=0.5)
    clipped.load_state_dict(stats.state_dict())
    assert clipped.normalise(x).abs().max() == pytest.approx(0.5)


def test_return_scaler_divides_by_the_std_of_the_discounted_return():
    scaler = ReturnScaler(1, gamma=0.5)
    for reward, first in ((0.0, True), (2.0, False), (2.0, False), (0.0, True)):
        scaler.update(torch.tensor([reward]), torch.tensor([first]))
    # returns seen: 0, 2, 2 + .5*2 = 3, 0 (a new episode): variance 1.6875
    assert float(scaler.stats.var) == pytest.approx(np.var([0.0, 2.0, 3.0, 0.0]))
    assert float(scaler.scale(torch.tensor(1.0))) == pytest.approx(1 / math.sqrt(1.6875))


def test_rollout_rows_follow_next_step_autoreset():
    env = PointMass(2, seed=0)
    env.episode_steps = 3  # o0 first, o1, o2, o3 last, o4 first, ...
    learner = PPO(env.obs_space, env.action_dim, 2, PPOConfig(rollout_steps=8, hidden=(8,)))
    obs = env.reset()
    for _ in range(8):
        obs = env.step(learner.observe(obs))
    rollout = learner.rollout
    assert rollout.full and learner.updates == 0
    assert rollout.valid[:, 0].tolist() == [True, True, True, False, True, True, True, False]
    # the time limit ends episodes at rows 3 and 7: their predecessors bootstrap, nothing terminates
    assert rollout.truncations[:7, 0].tolist() == [False, False, True, False, False, False, True]
    assert not rollout.terminations.any()
    learner.observe(obs)  # completes the rollout: one update, a fresh rollout
    assert learner.updates == 1 and rollout.position == 1
    assert math.isfinite(learner.last_metrics["ppo/total"])
    assert learner.last_metrics["ppo/minibatch_steps"] == 5 * 4


@pytest.mark.parametrize("bootstrap", [False, True])
def test_terminations_are_terminal_unless_bootstrapped(bootstrap):
    env = PointMass(1, seed=0)
    config = PPOConfig(rollout_steps=4, hidden=(8,), bootstrap_terminations=bootstrap)
    learner = PPO(env.obs_space, env.action_dim, 1, config)
    obs = env.reset()
    for step in range(4):
        obs = env.step(learner.observe(obs))
        if step == 1:  # the env ends this episode by a termination
            obs = {**obs, "is_last": torch.tensor([True]), "is_terminal": torch.tensor([True])}
    rows = learner.rollout
    # row 1's action led to the terminal observation (row 2)
    assert rows.terminations[:3, 0].tolist() == [False, not bootstrap, False]
    assert rows.truncations[:3, 0].tolist() == [False, bootstrap, False]


def test_sampled_actions_come_from_each_envs_own_stream():
    from aerialpush.random_streams import RandomStreams, stream_keys

    env = PointMass(4, seed=0)
    learner = PPO(env.obs_space, env.action_dim, 4, PPOConfig(hidden=(8,)))
    obs = env.reset()

    def streams(ids):
        return RandomStreams(stream_keys(0, "t", [0.3] * len(ids), ids, "policy"), "cpu")

    all_four = learner.recurrent_actor(4, streams([0, 1, 2, 3])).act(obs, explore=True)
    last_two = learner.recurrent_actor(2, streams([2, 3]))
    part = last_two.act({k: v[2:] for k, v in obs.items()}, explore=True)
    assert torch.equal(all_four[2:], part)  # an env samples the same in any batch
    greedy = learner.recurrent_actor(4, streams([0, 1, 2, 3])).act(obs, explore=False)
    assert torch.equal(greedy, learner.act(obs)) and not torch.equal(greedy, all_four)
    assert all_four.abs().max() <= 1.0


def test_actions_are_bounded_and_deterministic_when_greedy():
    env = PointMass(64, seed=0)
    learner = PPO(env.obs_space, env.action_dim, 64, PPOConfig(init_log_std=1.0, hidden=(8,)))
    obs = env.reset()
    explored = learner.observe(obs)
    assert explored.shape == (64, 2) and explored.abs().max() == 1.0  # std e: some clamped
    greedy = learner.act(obs)
    assert torch.equal(greedy, learner.act(obs)) and greedy.abs().max() < 1.0


def test_state_dict_round_trip_through_weights_only_load():
    env = PointMass(4, seed=0)
    config = PPOConfig(rollout_steps=4, hidden=(16,))
    learner = PPO(env.obs_space, env.action_dim, 4, config)
    obs = env.reset()
    for _ in range(9):  # two updates
        obs = env.step(learner.observe(obs))
    buffer = io.BytesIO()
    torch.save(learner.state_dict(), buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)
    copy = PPO(env.obs_space, env.action_dim, 4, config)
    copy.load_state_dict(state)
    assert copy.updates == learner.updates == 2
    assert torch.equal(copy.obs_norm.mean, learner.obs_norm.mean)
    assert torch.equal(copy.reward_scaler.stats.var, learner.reward_scaler.stats.var)
    assert torch.equal(copy.act(obs), learner.act(obs))
    assert (
        copy.optimizer.state_dict()["state"][0]["step"] == 4 * 2 * 5
    )  # minibatches epochs updates
    with pytest.raises(ValueError, match="state only"):
        PPO({**env.obs_space, "depth": ((1, 8, 8), torch.float32)}, 2, 4, config)
