"""Agent building blocks: network shapes and the sequence replay."""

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
