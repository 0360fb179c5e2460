"""The training loop's schedules and the replay's own save/load."""

import pytest
import torch

from aerialpush.agent.replay import SequenceReplay
from aerialpush.training.schedule import Clock, Every


def test_every_fires_once_per_multiple_reached():
    every = Every(100, start=150)  # resumed at 150: next at 200
    assert [every(c) for c in (160, 199, 200, 210, 450, 499, 500)] == [
        False,
        False,
        True,
        False,
        True,  # 300 and 400 passed at once: one firing
        False,
        True,
    ]
    assert every.last_fired == 500
    never = Every(0)
    assert not any(never(c) for c in (0, 10**9))


def test_clock_fires_after_its_interval():
    clock = Clock(30.0, now=0.0)
    assert [clock(t) for t in (10.0, 29.9, 30.0, 45.0, 60.1)] == [False, False, True, False, True]


def test_replay_saves_and_loads_itself():
    spec = {"state": ((3,), torch.float32), "is_first": ((), torch.bool)}
    replay = SequenceReplay(spec, action_dim=2, num_envs=2, capacity=5)
    for k in range(7):  # wraps around
        replay.add(
            {
                "state": torch.full((2, 3), float(k)),
                "is_first": torch.tensor([k == 0, False]),
                "action": torch.ones(2, 2),
            }
        )
    copy = SequenceReplay(spec, action_dim=2, num_envs=2, capacity=5)
    copy.load_state_dict(replay.state_dict())
    g1, g2 = torch.Generator().manual_seed(0), torch.Generator().manual_seed(0)
    a, b = replay.sample(3, 4, g1), copy.sample(3, 4, g2)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert (copy.cursor, copy.count) == (replay.cursor, replay.count) == (2, 5)
    other = SequenceReplay(spec, action_dim=2, num_envs=2, capacity=6)
    with pytest.raises(ValueError, match="differ"):
        other.load_state_dict(replay.state_dict())
