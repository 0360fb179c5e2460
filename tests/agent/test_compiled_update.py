"""The compiled update (`DreamerConfig.compile`) against the eager one on the debug preset's agent:
from the same parameters and batch, with inductor's random draws made eager
(`torch._inductor.config.fallback_random`, so both draw the same latent samples and actions),
the world model's, actor's and critic's losses and every parameter's gradient agree within
float32 rounding; and one whole update of each leaves the same parameters."""

import dataclasses

import pytest
import torch

from aerialpush.agent.dreamer import Dreamer
from aerialpush.runs.train_config import preset

SPACE = {
    "state": ((16,), torch.float32),
    "reward": ((), torch.float32),
    "is_first": ((), torch.bool),
    "is_last": ((), torch.bool),
    "is_terminal": ((), torch.bool),
}
ACTIONS, STEPS, BATCH = 4, 8, 4  # the debug preset's sequences


def _batch(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    is_first = torch.zeros(STEPS, BATCH, dtype=torch.bool)
    is_first[0], is_first[5, 1] = True, True
    is_last = torch.zeros(STEPS, BATCH, dtype=torch.bool)
    is_last[4, 1] = True
    return {
        "state": torch.randn(STEPS, BATCH, 16, generator=g),
        "reward": torch.randn(STEPS, BATCH, generator=g) * 3 - 2,
        "is_first": is_first,
        "is_last": is_last,
        "is_terminal": is_last.clone(),
        "action": torch.rand(STEPS, BATCH, ACTIONS, generator=g) * 2 - 1,
    }


def _agents() -> tuple[Dreamer, Dreamer]:
    config = preset("debug").agent
    torch.manual_seed(0)
    eager = Dreamer(SPACE, ACTIONS, 4, config)
    compiled = Dreamer(SPACE, ACTIONS, 4, dataclasses.replace(config, compile=True))
    compiled.load_state_dict(eager.state_dict(), optimizers=False)
    return eager, compiled


def _losses_and_gradients(agent: Dreamer, batch: dict) -> tuple[list, list]:
    """The update's three losses and every parameter's gradient, before the optimiser steps."""
    torch.manual_seed(1)
    model_loss, posts, _ = agent.world_model_loss(batch)
    agent.model_opt.zero_grad(set_to_none=True)
    model_loss.backward()
    posts, replay = agent.behavior_inputs(batch, {k: v.detach() for k, v in posts.items()})
    actor_loss, critic_loss, _ = agent.behavior_loss(agent.world_model, posts, replay)
    actor = list(agent.behavior.actor.parameters())
    critic = list(agent.behavior.critic.parameters())
    actor_grads = torch.autograd.grad(actor_loss, actor, retain_graph=True)
    critic_grads = torch.autograd.grad(critic_loss, critic)
    grads = [p.grad for p in agent.world_model.parameters()] + [*actor_grads, *critic_grads]
    losses = [model_loss.detach(), actor_loss.detach(), critic_loss.detach()]
    return losses, [g.clone() for g in grads]


@pytest.fixture()
def eager_random(monkeypatch):
    import torch._inductor.config as inductor

    monkeypatch.setattr(inductor, "fallback_random", True)


@pytest.mark.slow  # inductor compiles the two graphs: ~1-3 minutes on 2 cores
def test_the_compiled_update_gives_the_eager_losses_and_gradients(eager_random):
    eager, compiled = _agents()
    batch = _batch()
    (losses_e, grads_e), (losses_c, grads_c) = (
        _losses_and_gradients(agent, batch) for agent in (eager, compiled)
    )
    for name, a, b in zip(("model", "actor", "critic"), losses_e, losses_c, strict=True):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5), f"{name} loss {a} vs {b}"
    assert len(grads_e) == len(grads_c)
    for k, (a, b) in enumerate(zip(grads_e, grads_c, strict=True)):
        scale = a.abs().max().clamp_min(1e-6)
        assert (a - b).abs().max() <= 1e-3 * scale, f"gradient {k} differs by {(a - b).abs().max()}"
    # whole updates from the same state (the compiled one with fused Adam) stay together
    torch.manual_seed(2)
    metrics_e = eager.train_step(_batch(1))
    torch.manual_seed(2)
    metrics_c = compiled.train_step(_batch(1))
    for key in ("wm/loss", "ac/actor_loss", "ac/critic_loss"):
        assert torch.allclose(metrics_e[key], metrics_c[key], rtol=1e-4, atol=1e-5), key
    for a, b in zip(eager.world_model.parameters(), compiled.world_model.parameters(), strict=True):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-6)


def test_compile_builds_compiled_losses_and_fused_optimisers():
    config = preset("debug").agent
    eager = Dreamer(SPACE, ACTIONS, 4, config)
    compiled = Dreamer(SPACE, ACTIONS, 4, dataclasses.replace(config, compile=True))
    assert eager.world_model_loss == eager.world_model.loss
    assert compiled.world_model_loss != compiled.world_model.loss
    assert compiled.behavior_loss != compiled.behavior.loss
    for opt in (compiled.model_opt, compiled.actor_opt, compiled.critic_opt):
        assert opt.param_groups[0]["fused"] is True
    assert eager.model_opt.param_groups[0]["fused"] in (None, False)
