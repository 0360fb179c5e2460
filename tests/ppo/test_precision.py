"""PPO under bfloat16 autocast (`PPOConfig.precision="bf16"`): the rollout's log-probabilities
are the update's own (the first minibatch of an update sees ratios of 1, nothing clipped), the
networks' matrix products do run in bfloat16, and the learner still learns the point mass."""

import pytest
import torch

from aerialpush.ppo.config import PPOConfig
from aerialpush.ppo.learner import PPO
from aerialpush.training.ppo_loop import PPOTrainer
from tests.point_mass import PointMass
from tests.ppo.test_learning import THRESHOLD, greedy_return

BF16 = PPOConfig(rollout_steps=16, hidden=(64, 64), precision="bf16")


def test_rollout_log_probs_are_those_of_the_update():
    env = PointMass(32, seed=0)
    torch.manual_seed(0)
    learner = PPO(env.obs_space, env.action_dim, env.num_envs, BF16)
    obs = env.reset()
    while not learner.rollout.full:
        obs = env.step(learner.observe(obs))
    rollout = learner.rollout
    batch = {
        "obs": rollout.obs.flatten(0, 1),
        "raw_actions": rollout.raw_actions.flatten(0, 1),
        "log_probs": rollout.log_probs.flatten(),
        "values": rollout.values.flatten(),
        "advantages": torch.randn(rollout.obs.shape[0] * rollout.obs.shape[1]),
        "returns": torch.zeros(rollout.obs.shape[0] * rollout.obs.shape[1]),
    }
    _, metrics = learner.minibatch_loss(batch)
    assert float(metrics["ppo/approx_kl"]) < 1e-6
    assert float(metrics["ppo/clip_fraction"]) == 0.0
    # and the forward pass is in bfloat16: an fp32 twin's means differ at bfloat16's resolution
    fp32 = PPO(env.obs_space, env.action_dim, env.num_envs, BF16.replace(precision="fp32"))
    fp32.model.load_state_dict(learner.model.state_dict())
    state = rollout.obs[0]
    with learner.autocast():
        mean_bf16 = learner.model.policy(state).mean
    mean_fp32 = fp32.model.policy(state).mean
    assert mean_bf16.dtype == torch.float32
    difference = float((mean_bf16 - mean_fp32).abs().max())
    assert 0 < difference < 0.02 * float(mean_fp32.abs().max()) + 1e-3


def test_bad_precision_is_an_error():
    with pytest.raises(ValueError, match="precision"):
        PPOConfig(precision="fp16")


def test_ppo_learns_point_mass_in_bf16():
    torch.manual_seed(0)
    env = PointMass(64, seed=0)
    config = PPOConfig(
        rollout_steps=64, epochs=8, minibatches=4, hidden=(64, 64), lr=1e-3, precision="bf16"
    )
    learner = PPO(env.obs_space, env.action_dim, env.num_envs, config)
    trainer = PPOTrainer(env, learner)
    history = []
    for rounds in range(1, 6):  # as the float32 test: up to 5 x 20 updates
        trainer.run(rounds * 20 * 64 * 64)
        history.append(round(greedy_return(learner), 1))
        if history[-1] > THRESHOLD:
            break
    assert history[-1] > THRESHOLD, f"greedy returns per 20 updates: {history}"
