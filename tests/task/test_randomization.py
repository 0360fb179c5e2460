"""`EnvConfig.randomization`: each range draws inside its bounds per env and per episode, from
the env's own streams (the same draws whatever the batch split); action latency delays the
response by exactly its steps; observation and depth noise have their stated statistics and
leave the true state alone; bad ranges are one clear error; the named profiles."""

import gc
import math

import pytest
import torch

import aerialpush as ap
from aerialpush.config import (
    HOVER_ACTION,
    RANDOMIZATION_PROFILES,
    STATE_GROUPS,
    RandomizationConfig,
    apply_randomization,
)

RANGES = dict(
    object_mass=(0.2, 1.0),
    object_edge=(0.08, 0.12),
    vehicle_mass=(0.85, 1.15),
    thrust_scale=(0.85, 1.1),
    motor_time_constant=(0.028, 0.052),
)
STARTS = dict(
    vehicle_start_xy=0.03, vehicle_start_yaw=0.1, object_start_xy=0.02, object_start_yaw=0.2
)


def _env(randomization: RandomizationConfig, num_envs: int = 4, **kw) -> ap.PushEnv:
    gc.collect()  # give collected envs' worlds back to the pool: the next env reuses one
    kw.setdefault("friction", 0.4)
    kw.setdefault("depth", False)
    return ap.PushEnv(ap.EnvConfig(num_envs=num_envs, randomization=randomization, **kw))


def _yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.double().unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _draws(env: ap.PushEnv, obs: dict) -> dict[str, torch.Tensor]:
    out = env.sim.physical_params()
    out["latency"] = env.randomizer.latency.clone()
    for body in ("vehicle", "object"):
        out[f"{body}_xy"] = obs[f"priv/{body}_pos"][:, :2].double()
        out[f"{body}_yaw"] = _yaw(obs[f"priv/{body}_quat"])
    return out


def test_each_range_draws_inside_its_bounds_per_env_and_per_episode():
    env = _env(RandomizationConfig(**RANGES, **STARTS, action_latency=(1, 3)), num_envs=6)
    start = env.sim.start_bodies()
    episodes = [_draws(env, env.reset()) for _ in range(4)]
    for name, (low, high) in RANGES.items():
        values = torch.stack([draw[name] for draw in episodes])  # [episodes, envs]
        assert values.min() >= low and values.max() <= high, name
        assert values.std(dim=1).min() > 0 and values.std(dim=0).min() > 0, name  # vary
    latency = torch.stack([draw["latency"] for draw in episodes])
    assert latency.min() >= 1 and latency.max() <= 3 and len(latency.unique()) == 3
    for body in ("vehicle", "object"):
        xy = torch.stack([draw[f"{body}_xy"] for draw in episodes])
        offset = xy - getattr(start, body).pos[:2].double()
        assert offset.abs().max() <= STARTS[f"{body}_start_xy"] + 1e-6
        assert offset.std() > STARTS[f"{body}_start_xy"] / 4
        yaw = torch.stack([draw[f"{body}_yaw"] for draw in episodes])
        assert yaw.abs().max() <= STARTS[f"{body}_start_yaw"] + 1e-6
        assert yaw.std() > STARTS[f"{body}_start_yaw"] / 4
    # the cube rests at its own height, the goal point with it
    obs = env.reset()
    edge = env.sim.physical_params()["object_edge"]
    top = env.sim.assets.table_top_z
    assert torch.allclose(obs["priv/object_pos"][:, 2].double(), top + edge / 2, atol=1e-6)
    assert torch.allclose(env._goal_height.double(), top + edge / 2, atol=1e-6)


def test_the_draws_do_not_depend_on_the_batch_split():
    config = RandomizationConfig(**RANGES, **STARTS, action_latency=(0, 2), obs_noise_std=0.01)
    actions = torch.rand(3, 4, 4, generator=torch.Generator().manual_seed(1)) * 2 - 1

    def run(env):
        obs = [env.reset()]
        draws = _draws(env, obs[0])
        ids = env.config.env_ids or range(4)
        obs += [env.step(actions[t, list(ids)]) for t in range(3)]
        return draws, torch.stack([o["state"] for o in obs])

    together = run(_env(config))
    halves = [run(_env(config, num_envs=2, env_ids=ids)) for ids in ((0, 1), (2, 3))]
    for name, value in together[0].items():
        assert torch.equal(value, torch.cat([h[0][name] for h in halves])), name
    assert torch.equal(together[1], torch.cat([h[1] for h in halves], 1))


def _forward_speeds(latency: int) -> torch.Tensor:
    """The vehicle's x velocity [steps] of env 0 under 3 hover steps, then full speed ahead."""
    env = _env(RandomizationConfig(action_latency=(latency, latency)))
    env.reset()
    hover = torch.tensor(HOVER_ACTION).expand(4, 4)
    ahead = torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(4, 4)
    speeds = [env.step(hover if t < 3 else ahead)["priv/vehicle_vel"][0, 0] for t in range(10)]
    return torch.stack(speeds).double()


def test_action_latency_delays_the_response_by_exactly_its_steps():
    base = _forward_speeds(0)
    assert base[:3].abs().max() < 1e-4 and base[3] > 0.05  # responds in the step it is given
    for k in (1, 2):
        delayed = _forward_speeds(k)
        first = int((delayed > 0.05).nonzero()[0])
        assert first == 3 + k
        assert torch.allclose(delayed[k:], base[: len(base) - k], atol=1e-4)


def test_observation_noise_has_its_standard_deviation_and_leaves_the_state_alone():
    std = {"attitude": 0.003, "velocity": 0.005, "angular_velocity": 0.01, "goal_progress": 0.001}
    steps, n = 30, 16
    actions = torch.rand(steps, n, 4, generator=torch.Generator().manual_seed(2)) * 2 - 1

    def run(randomization):
        env = _env(randomization, num_envs=n)
        out = [env.reset()]
        out += [{k: v.clone() for k, v in env.step(actions[t]).items()} for t in range(steps)]
        return out

    noisy, clean = run(RandomizationConfig(obs_noise_std=std)), run(RandomizationConfig())
    for a, b in zip(noisy, clean, strict=True):
        for key in a:
            if key != "state":  # rewards, flags, logs and the true state: untouched
                assert torch.equal(a[key], b[key]), key
    noise = torch.stack([a["state"] - b["state"] for a, b in zip(noisy, clean, strict=True)])
    noise = noise.double().reshape(-1, 16)  # [samples, entry]
    sigma = torch.zeros(16, dtype=torch.float64)
    for group, value in std.items():
        sigma[list(STATE_GROUPS[group])] = value
    assert torch.all(noise[:, sigma == 0] == 0)
    samples = noise[:, sigma > 0] / sigma[sigma > 0]  # standard normals if the std is right
    count = samples.numel()
    assert abs(float(samples.mean())) < 5 / math.sqrt(count)
    assert abs(float(samples.std()) - 1) < 5 / math.sqrt(2 * count)
    per_entry = samples.std(dim=0)  # each entry: 5 sigma of a std from len(noise) samples
    assert (per_entry - 1).abs().max() < 5 / math.sqrt(2 * noise.shape[0])


def test_depth_noise_drops_its_fraction_and_adds_its_range_noise():
    dropout, range_std, steps = 0.1, 0.01, 4
    far = 5.0

    def run(randomization):
        env = _env(randomization, depth=True, depth_size=24)
        obs = [env.reset()] + [env.step(torch.zeros(4, 4)) for _ in range(steps)]
        return torch.stack([o["depth"] for o in obs]).double(), obs[-1]["state"]

    (noisy, state), (clean, clean_state) = (
        run(RandomizationConfig(depth_dropout=dropout, depth_noise_std=range_std)),
        run(RandomizationConfig()),
    )
    assert torch.equal(state, clean_state)  # the depth noise touches nothing else
    seen = clean > 0
    dropped = (noisy == 0) & seen
    count = int(seen.sum())
    fraction = float(dropped.sum()) / count
    assert abs(fraction - dropout) < 5 * math.sqrt(dropout * (1 - dropout) / count)
    inside = seen & (clean > 0.1) & (clean < 0.9) & ~dropped
    error = (noisy - clean)[inside] * far  # m
    assert abs(float(error.mean())) < 5 * range_std / math.sqrt(error.numel())
    assert abs(float(error.std()) / range_std - 1) < 5 / math.sqrt(2 * error.numel())
    assert noisy.min() >= 0 and noisy.max() <= 1


def test_a_randomised_env_resumes_exactly_from_its_state_dict():
    config = RANDOMIZATION_PROFILES["wide"]
    actions = torch.rand(8, 4, 4, generator=torch.Generator().manual_seed(3)) * 2 - 1
    env = _env(config, depth=True, depth_size=8)
    env.reset()
    for t in range(4):
        env.step(actions[t])
    saved = env.state_dict()
    later = [env.step(actions[t]) for t in range(4, 8)]
    del env
    resumed = _env(config, depth=True, depth_size=8)
    resumed.load_state_dict(saved)
    for t, expected in zip(range(4, 8), later, strict=True):
        obs = resumed.step(actions[t])
        for key in ("state", "depth", "reward", "priv/object_pos"):
            assert torch.equal(obs[key], expected[key]), (t, key)


@pytest.mark.parametrize(
    "changes, field",
    [
        (dict(object_mass=(0.0, 0.5)), "object_mass"),
        (dict(object_mass=(-0.2, 0.5)), "object_mass"),
        (dict(vehicle_mass=(1.2, 0.9)), "vehicle_mass"),
        (dict(object_edge=(0.1, float("nan"))), "object_edge"),
        (dict(thrust_scale=(0.0, 1.0)), "thrust_scale"),
        (dict(motor_time_constant=(0.04,)), "motor_time_constant"),
        (dict(action_latency=(-1, 2)), "action_latency"),
        (dict(action_latency=(0, 1.5)), "action_latency"),
        (dict(action_latency=(2, 1)), "action_latency"),
        (dict(obs_noise_std=-0.01), "obs_noise_std"),
        (dict(obs_noise_std={"speed": 0.01}), "obs_noise_std"),
        (dict(obs_noise_std=(0.01,) * 15), "obs_noise_std"),
        (dict(depth_noise_std=-0.001), "depth_noise_std"),
        (dict(depth_dropout=1.0), "depth_dropout"),
        (dict(depth_dropout=-0.1), "depth_dropout"),
        (dict(vehicle_start_yaw=4.0), "vehicle_start_yaw"),
        (dict(object_start_xy=float("inf")), "object_start_xy"),
    ],
)
def test_a_bad_range_is_one_clear_error(changes, field):
    with pytest.raises(ValueError, match=f"randomization.{field}"):
        RandomizationConfig(**changes)


def test_the_profiles():
    config = ap.EnvConfig()
    assert apply_randomization(config, "none") == config  # today's env
    wide = apply_randomization(config, "wide").randomization
    nominal = ap.Simulator(1).physical_params()
    for name in RandomizationConfig.PHYSICAL:  # about the assets' values
        low, high = getattr(wide, name)
        assert low < float(nominal[name][0]) < high, name
    assert wide.action_latency == (0, 2) and wide.depth_dropout == 0.02
    start = RANDOMIZATION_PROFILES["perturbed-start"]
    assert not start.physical and start.start_offsets
    shifted = {  # the shifted evaluation envs: degenerate ranges
        "light-cube": ("object_mass", (0.3, 0.3)),
        "heavy-cube": ("object_mass", (0.8, 0.8)),
        "weak-thrust": ("thrust_scale", (0.9, 0.9)),
        "latency-2": ("action_latency", (2, 2)),
    }
    for profile, (name, value) in shifted.items():
        assert getattr(RANDOMIZATION_PROFILES[profile], name) == value
    assert RANDOMIZATION_PROFILES["noisy-obs"].obs_noise_std == wide.obs_noise_std
    with pytest.raises(ValueError, match="unknown randomization profile 'widest'.*wide"):
        apply_randomization(config, "widest")
