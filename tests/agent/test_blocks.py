"""Agent building blocks: network shapes and the sequence replay."""

import dataclasses

import pytest
import torch

from aerialpush.agent.networks import ConvDecoder, ConvEncoder, mlp
from aerialpush.agent.replay import SequenceReplay


@pytest.mark.parametrize("size", [16, 32, 64])
def test_conv_encoder_decoder_shapes(size):
    enc = ConvEncoder(size, depth=8)
    dec = ConvDecoder(enc.out_dim, size, depth=8)
    images = torch.rand(3, 1, size, size)
    feat = enc(images)
    assert feat.shape == (3, enc.out_dim)
    assert dec(feat).shape == (3, 1, size, size)
    with pytest.raises(ValueError, match="power of two"):
        ConvEncoder(48)


def test_mlp_shape():
    assert mlp(16, 5, layers=2, units=32)(torch.zeros(7, 16)).shape == (7, 5)


def test_replay_sequences_are_contiguous_in_time_per_env():
    spec = {"state": ((2,), torch.float32), "is_first": ((), torch.bool)}
    replay = SequenceReplay(spec, action_dim=1, num_envs=3, capacity=10)
    for t in range(25):  # wraps around the ring twice
        state = torch.stack([torch.full((3,), float(t)), torch.arange(3.0)], -1)  # (time, env)
        replay.add(
            {
                "state": state,
                "is_first": torch.zeros(3, dtype=torch.bool),
                "action": torch.zeros(3, 1),
            }
        )
    assert replay.count == 10 and len(replay) == 30
    batch = replay.sample(64, 4, torch.Generator().manual_seed(0))
    assert batch["state"].shape == (4, 64, 2) and batch["action"].shape == (4, 64, 1)
    times, envs = batch["state"][..., 0], batch["state"][..., 1]
    assert torch.equal(times[1:] - times[:-1], torch.ones(3, 64))  # consecutive steps
    assert (envs == envs[0]).all()  # one env per sequence
    assert times.min() >= 15 and times.max() <= 24  # only the last `capacity` steps
    with pytest.raises(ValueError, match="fewer than a sequence"):
        SequenceReplay(spec, 1, 1, 10).sample(1, 4)


@pytest.mark.parametrize(
    "bf16, scan_autocast",
    [(False, False), (True, False), (True, True)],
    ids=["fp32", "bf16", "bf16-scan"],
)
def test_world_model_loss_decreases_on_a_fixed_batch(bf16, scan_autocast):
    from aerialpush.agent.rssm import RSSMConfig
    from aerialpush.agent.world_model import WorldModel, WorldModelConfig

    torch.manual_seed(0)
    obs_space = {
        "state": ((5,), torch.float32),
        "depth": ((1, 16, 16), torch.float32),
        "reward": ((), torch.float32),
        "is_first": ((), torch.bool),
        "is_terminal": ((), torch.bool),
    }
    cfg = WorldModelConfig(
        rssm=RSSMConfig(deter=32, hidden=16, groups=4, classes=4),
        units=32,
        cnn_depth=4,
        scan_autocast=scan_autocast,
    )
    wm = WorldModel(obs_space, action_dim=2, config=cfg)
    T, B = 8, 4
    batch = {
        "state": torch.randn(T, B, 5),
        "depth": torch.rand(T, B, 1, 16, 16),
        "reward": torch.randn(T, B) * 10,
        "is_first": torch.zeros(T, B, dtype=torch.bool),
        "is_terminal": torch.zeros(T, B, dtype=torch.bool),
        "action": torch.randn(T, B, 2),
    }
    batch["is_first"][0] = True
    opt = torch.optim.Adam(wm.parameters(), lr=3e-3)
    autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16)  # Dreamer.autocast
    with autocast:
        first, posts, metrics = wm.loss(batch)
    assert posts["deter"].shape == (T, B, 32)
    assert {"wm/kl", "wm/vector", "wm/depth", "wm/reward", "wm/continue"} <= set(metrics)
    assert first.dtype == torch.float32 and posts["deter"].dtype == torch.float32
    if scan_autocast:  # the scan's matmuls in bfloat16: close to, not the same as, float32's
        float_scan = dataclasses.replace(wm.config, scan_autocast=False)
        wm.config, own = float_scan, wm.config
        with autocast:
            reference, _, _ = wm.loss(batch)
        wm.config = own
        assert 0 < abs(first.item() - reference.item()) < 0.02 * reference.item()
    for _ in range(60):
        with autocast:
            loss, _, _ = wm.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.7 * first.item()


@pytest.mark.parametrize("learn_terminations", [True, False])
def test_continue_target_follows_learn_terminations(learn_terminations):
    from aerialpush.agent.rssm import RSSMConfig
    from aerialpush.agent.world_model import WorldModel, WorldModelConfig

    torch.manual_seed(0)
    obs_space = {"state": ((3,), torch.float32), "reward": ((), torch.float32)}
    cfg = WorldModelConfig(
        rssm=RSSMConfig(deter=16, hidden=16, groups=2, classes=4),
        units=16,
        learn_terminations=learn_terminations,
    )
    wm = WorldModel(obs_space, action_dim=1, config=cfg)
    T, B = 3, 2
    batch = {
        "state": torch.randn(T, B, 3),
        "reward": torch.zeros(T, B),
        "is_first": torch.zeros(T, B, dtype=torch.bool),
        "is_terminal": torch.ones(T, B, dtype=torch.bool),  # every step a termination
        "action": torch.zeros(T, B, 1),
    }
    torch.manual_seed(1)
    _, posts, metrics = wm.loss(batch)
    logits = wm.cont_head(wm.rssm.feat(posts))[..., 0]
    target = torch.zeros(T, B) if learn_terminations else torch.ones(T, B)
    expected = torch.nn.functional.binary_cross_entropy_with_logits(logits, target)
    assert metrics["wm/continue"] == pytest.approx(expected.item(), rel=1e-5)


def test_replay_returns_half_precision_entries_as_float32():
    spec = {"depth": ((1, 4, 4), torch.float16)}
    replay = SequenceReplay(spec, action_dim=1, num_envs=2, capacity=8)
    for _ in range(3):
        replay.add({"depth": torch.rand(2, 1, 4, 4), "action": torch.zeros(2, 1)})
    assert replay.data["depth"].dtype == torch.float16
    assert replay.sample(2, 3)["depth"].dtype == torch.float32
