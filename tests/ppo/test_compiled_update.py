"""PPO's compiled minibatch update (`PPOConfig.compile`) against the eager one: from the same
parameters and minibatch, the same loss, metrics and gradients; after the same whole update
(every epoch and minibatch, the same shuffles), the same parameters within float32 rounding;
and the learner still learns the point mass with it on."""

import copy

import pytest
import torch

from aerialpush.ppo.config import PPOConfig
from aerialpush.ppo.learner import PPO
from aerialpush.training.ppo_loop import PPOTrainer
from tests.point_mass import PointMass
from tests.ppo.test_learning import THRESHOLD, greedy_return

CONFIG = PPOConfig(rollout_steps=16, epochs=2, minibatches=2, hidden=(32, 32), value_clip=0.2)


def twin_learners(num_envs: int = 16) -> tuple[PPO, PPO, PointMass]:
    """An eager and a compiled learner with equal parameters, and the env they act in."""
    env = PointMass(num_envs, seed=0)
    torch.manual_seed(0)
    eager = PPO(env.obs_space, env.action_dim, num_envs, CONFIG)
    compiled = PPO(env.obs_space, env.action_dim, num_envs, CONFIG.replace(compile=True))
    compiled.load_state_dict(copy.deepcopy(eager.state_dict()))
    return eager, compiled, env


def fill_rollout(learner: PPO, env: PointMass) -> torch.Tensor:
    """Act until the rollout is full; the value of the observation after its last row."""
    obs = env.reset()
    torch.manual_seed(1)
    while not learner.rollout.full:
        obs = env.step(learner.observe(obs))
    learner.rollout.add_outcome(
        obs["reward"].float(), obs["is_last"].bool(), obs["is_terminal"].bool()
    )
    return learner.model.value(learner.normalise(obs)).detach()


def test_compiled_minibatch_loss_and_gradients_match_eager():
    eager, compiled, env = twin_learners()
    fill_rollout(eager, env)
    rollout = eager.rollout
    batch = {
        "obs": rollout.obs.flatten(0, 1)[:100],
        "raw_actions": rollout.raw_actions.flatten(0, 1)[:100] + 0.1,  # ratios away from 1
        "log_probs": rollout.log_probs.flatten()[:100],
        "values": rollout.values.flatten()[:100],
        "advantages": torch.linspace(-2.0, 3.0, 100),
        "returns": torch.linspace(1.0, -1.0, 100),
    }
    results = []
    for learner in (eager, compiled):
        learner.model.zero_grad(set_to_none=True)
        total, metrics = learner.minibatch_loss(batch)
        total.backward()
        grads = [p.grad.clone() for p in learner.model.parameters()]
        results.append((total.detach(), metrics, grads))
    (total_e, metrics_e, grads_e), (total_c, metrics_c, grads_c) = results
    torch.testing.assert_close(total_c, total_e, rtol=1e-5, atol=1e-6)
    assert metrics_c.keys() == metrics_e.keys()
    for key in metrics_e:
        torch.testing.assert_close(metrics_c[key], metrics_e[key], rtol=1e-5, atol=1e-6)
    assert float(metrics_e["ppo/clip_fraction"]) > 0  # the clipped branch is exercised
    for g_c, g_e in zip(grads_c, grads_e, strict=True):
        torch.testing.assert_close(g_c, g_e, rtol=1e-4, atol=1e-5 * float(g_e.abs().max()))


def test_a_compiled_update_ends_with_the_eager_parameters():
    eager, compiled, env = twin_learners()
    last_value = fill_rollout(eager, env)
    compiled.load_state_dict(copy.deepcopy(eager.state_dict()))  # normaliser statistics too
    compiled.rollout.load_state_dict(copy.deepcopy(eager.rollout.state_dict()))
    compiled.generator.set_state(eager.generator.get_state())
    metrics = [learner.update(last_value) for learner in (eager, compiled)]
    assert metrics[0].keys() == metrics[1].keys()
    assert metrics[1]["ppo/minibatch_steps"] == CONFIG.epochs * CONFIG.minibatches
    for key, value in metrics[0].items():
        assert metrics[1][key] == pytest.approx(value, rel=1e-3, abs=1e-5), key
    for (name, p_e), p_c in zip(
        eager.model.named_parameters(), compiled.model.parameters(), strict=True
    ):
        torch.testing.assert_close(p_c, p_e, rtol=1e-4, atol=1e-5, msg=name)
    moved = [
        not torch.equal(p, q)
        for p, q in zip(
            eager.model.parameters(), twin_learners()[0].model.parameters(), strict=True
        )
    ]
    assert all(moved)  # the update changed every parameter tensor


@pytest.mark.slow
def test_ppo_learns_point_mass_compiled():
    torch.manual_seed(0)
    env = PointMass(64, seed=0)
    config = PPOConfig(
        rollout_steps=64, epochs=8, minibatches=4, hidden=(64, 64), lr=1e-3, compile=True
    )
    learner = PPO(env.obs_space, env.action_dim, env.num_envs, config)
    trainer = PPOTrainer(env, learner)
    history = []
    for rounds in range(1, 6):
        trainer.run(rounds * 20 * 64 * 64)
        history.append(round(greedy_return(learner), 1))
        if history[-1] > THRESHOLD:
            break
    assert history[-1] > THRESHOLD, f"greedy returns per 20 updates: {history}"
