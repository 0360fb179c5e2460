"""Per-env random streams: Philox known answers, per-env independence, and an evaluation that plays
the same episodes in one batch of every friction as in chunks of one friction's envs."""

import torch

from aerialpush.evaluation.evaluate import EvalConfig, _eval_env
from aerialpush.evaluation.policies import builtin_policy
from aerialpush.evaluation.rollout import rollout
from aerialpush.random_streams import RandomStreams, philox4x32, stream_keys


def _words(values):
    return [torch.tensor([v], dtype=torch.int64) for values in [values] for v in values]


def test_philox_matches_the_published_known_answers():
    # Random123's kat_vectors for philox4x32_10
    cases = [
        ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
        ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
        (
            (0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344),
            (0xA4093822, 0x299F31D0),
            (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1),
        ),
    ]
    for counter, key, expected in cases:
        out = philox4x32(_words(counter), _words(key))
        assert tuple(int(w) for w in out) == expected


def test_an_envs_draws_do_not_depend_on_the_other_envs():
    keys = stream_keys(3, "random", [0.3, 0.3, 0.5], [0, 1, 0], "goals")
    assert len(set(keys.tolist())) == 3
    batch = RandomStreams(keys)
    alone = RandomStreams(keys[2:])
    first = batch.uniform((5,))
    assert first.shape == (3, 5) and (first >= 0).all() and (first < 1).all()
    assert torch.equal(first[2:], alone.uniform((5,)))
    # envs 0 and 1 draw twice more; env 2's next draw is still its second
    batch.uniform((5,), torch.tensor([True, True, False]))
    batch.uniform((5,), torch.tensor([0, 1]))
    assert torch.equal(batch.uniform((5,), torch.tensor([2])), alone.uniform((5,)))
    normal = RandomStreams(keys).normal((4000,))
    assert abs(normal.mean()) < 0.05 and abs(normal.std() - 1) < 0.05


def test_an_episode_is_the_same_in_a_batch_of_all_frictions_and_in_a_chunk():
    """Random goals and the random policy: env k of mu 0.5 plays bit for bit the same in a batch
    with mu 0.3 as in a chunk of envs 2..3 of mu 0.5 alone."""

    def final_state(config):
        env = _eval_env("random", config, 0, None)
        result = rollout(env, builtin_policy("random", env, 7), 40)
        obs = result.last_obs
        return torch.cat([obs["priv/vehicle_pos"], obs["priv/goal_xy"]], -1)

    full = final_state(EvalConfig(tasks=("random",), frictions=(0.3, 0.5), envs=4, seconds=10.0))
    chunk = final_state(
        EvalConfig(tasks=("random",), frictions=(0.5,), envs=2, first_env=2, seconds=10.0)
    )
    assert torch.equal(full[6:8], chunk)
    assert not torch.equal(full[0:2], full[4:6])  # the frictions' envs differ
