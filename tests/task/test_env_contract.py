"""PushEnv contract: shapes, flags timeline with NEXT_STEP reset, terminations, rewards, friction."""

import math

import pytest
import torch

import aerialpush as ap
from aerialpush.config import training_friction
from aerialpush.task.logic import END_CAUSES

N = 4
HOVER = torch.tensor([-1.0, 0.0, 0.0, 0.0])  # zero planar speed, no climb, no yaw


@pytest.fixture(scope="module")
def env():
    return ap.PushEnv(
        ap.EnvConfig(num_envs=N, task="alternating", depth=True, depth_size=32, seed=0)
    )


@pytest.fixture()
def fresh(env):
    env.reset()
    return env


def hover(n=N):
    return HOVER.expand(n, 4).clone()


def test_shapes_and_dtypes(fresh):
    obs = fresh.step(hover())
    assert obs["state"].shape == (N, 16) and obs["state"].dtype == torch.float32
    assert obs["depth"].shape == (N, 1, 32, 32) and obs["depth"].dtype == torch.float32
    assert obs["depth"].min() >= 0 and obs["depth"].max() <= 1
    assert obs["reward"].shape == (N,) and obs["reward"].dtype == torch.float32
    for flag in ("is_first", "is_last", "is_terminal"):
        assert obs[flag].shape == (N,) and obs[flag].dtype == torch.bool
    for key in ("goals_completed", "reward_approach_xy", "reward_approach_z", "reward_progress"):
        assert obs[f"log/{key}"].shape == (N,)
    assert set(fresh.obs_space) >= {
        "state",
        "depth",
        "reward",
        "is_first",
        "is_last",
        "is_terminal",
    }


def test_reset_observation_is_first(fresh):
    obs = fresh.reset()
    assert obs["is_first"].all() and not obs["is_last"].any()
    assert (obs["reward"] == 0).all()
    state = obs["state"]
    # at the start: level, at rest, arm 0.345 m behind the cube, goal at the far end
    assert torch.allclose(state[:, 0:8], torch.zeros(N, 8), atol=1e-6)
    assert state[:, 8] == pytest.approx(0.345, abs=1e-5)  # d_mo
    assert torch.allclose(state[:, 9:12], torch.tensor([1.0, 0.0, 0.0]).expand(N, 3), atol=1e-5)
    assert state[:, 12] == pytest.approx(0.5, abs=1e-5)  # d_og (goal at +0.25)
    assert torch.allclose(state[:, 14:16], torch.tensor([1.0, 0.0]).expand(N, 2), atol=1e-5)


def test_observations_are_not_aliased(fresh):
    first = fresh.step(hover())
    saved = {k: v.clone() for k, v in first.items()}
    fresh.step(torch.ones(N, 4) * 0.5)
    for key, value in saved.items():
        assert torch.equal(first[key], value), key


def test_time_limit_flags_and_next_step_reset(fresh):
    steps = fresh.config.episode_steps
    assert steps == 1000
    for t in range(1, steps + 1):
        obs = fresh.step(hover())
        assert not obs["is_first"].any()
        assert obs["is_last"].all() == (t == steps), t
    assert not obs["is_terminal"].any()  # a time limit is not a termination
    assert (obs["log/end_cause"] == END_CAUSES.index("time_limit")).all()
    assert (obs["log/episode_step"] == steps).all()
    after = fresh.step(torch.full((N, 4), 0.9))  # action ignored on the reset step
    assert after["is_first"].all() and not after["is_last"].any()
    assert (after["reward"] == 0).all()
    assert (after["log/episode_step"] == 0).all()
    assert torch.allclose(after["state"][:, 2:8], torch.zeros(N, 6), atol=1e-6)  # at rest
    nxt = fresh.step(hover())
    assert not nxt["is_first"].any()


def _run_until_last(env, action, max_steps=40):
    for t in range(1, max_steps + 1):
        obs = env.step(action)
        if obs["is_last"].any():
            return t, obs
    return None, obs


def test_object_off_table_terminates_after_two_seconds(fresh):
    fresh.sim.set_state(object_pos=torch.tensor([1.5, 1.5, 0.05]), mask=torch.tensor([1, 0, 0, 0]))
    t, obs = _run_until_last(fresh, hover())
    assert t == 20
    assert obs["is_terminal"].tolist() == [True, False, False, False]
    assert obs["is_last"].tolist() == [True, False, False, False]
    assert obs["log/end_cause"].tolist() == [END_CAUSES.index("object_off_table"), 0, 0, 0]


def test_vehicle_contact_with_floor_terminates_after_two_seconds(fresh):
    # vehicle standing on its feet on the floor, commanded down
    fresh.sim.set_state(
        vehicle_pos=torch.tensor([-1.5, 1.0, 0.114]), mask=torch.tensor([0, 1, 0, 0])
    )
    down = hover()
    down[:, 2] = -1.0
    t, obs = _run_until_last(fresh, down)
    assert t == 20
    assert obs["is_terminal"].tolist() == [False, True, False, False]
    assert obs["log/end_cause"].tolist() == [0, END_CAUSES.index("vehicle_room_contact"), 0, 0]


def test_vehicle_far_from_table_terminates(fresh):
    fresh.sim.set_state(vehicle_pos=torch.tensor([6.0, 0.0, 1.0]), mask=torch.tensor([0, 0, 1, 0]))
    obs = fresh.step(hover())
    assert obs["is_terminal"].tolist() == [False, False, True, False]
    assert obs["log/end_cause"].tolist() == [0, 0, END_CAUSES.index("too_far"), 0]


def test_table_contact_ends_training_but_not_evaluation_episodes():
    results = {}
    for eval_mode in (False, True):
        env = ap.PushEnv(ap.EnvConfig(num_envs=2, depth=False, eval_mode=eval_mode))
        env.reset()
        # vehicle resting on the table top (feet down) away from the cube, commanded down
        env.sim.set_state(vehicle_pos=torch.tensor([0.2, 0.0, 0.864]))
        down = hover(2)
        down[:, 2] = -1.0
        t, obs = _run_until_last(env, down, max_steps=30)
        results[eval_mode] = t
        assert env.sim.state().touch[:, 1].all()  # on the table
        if not eval_mode:
            assert (obs["log/end_cause"] == END_CAUSES.index("vehicle_table_contact")).all()
    assert results[False] == 20
    assert results[True] is None


def test_completion_switches_goal_without_penalty(fresh):
    # cube 3 cm short of the goal at (+0.25, 0), then on it
    mask = torch.tensor([1, 0, 0, 0])
    fresh.sim.set_state(object_pos=torch.tensor([0.22, 0.0, 0.80]), mask=mask)
    assert fresh.step(hover())["log/goals_completed"][0].item() == 0.0
    fresh.sim.set_state(object_pos=torch.tensor([0.25, 0.0, 0.80]), mask=mask)
    obs = fresh.step(hover())
    assert obs["log/reward_completion"].tolist() == [1500.0, 0.0, 0.0, 0.0]
    assert obs["log/goals_completed"].tolist() == [1.0, 0.0, 0.0, 0.0]
    # observation refers to the new goal at (-0.25, 0): d_og = 0.5, and delta d_og is the cube's
    # own motion measured against the new goal (0.47 - 0.50), not the 0.475 m jump of the goal
    assert obs["state"][0, 12].item() == pytest.approx(0.5, abs=1e-3)
    assert obs["state"][0, 13].item() == pytest.approx(-0.03, abs=1e-3)
    nxt = fresh.step(hover())
    assert abs(nxt["log/reward_progress"][0].item()) < 0.5  # no spurious -1000 * 0.5
    assert nxt["log/goals_completed"][0].item() == 1.0


def test_reward_terms_match_hand_computation(fresh):
    fresh.sim.set_state(
        object_pos=torch.tensor([-0.10, 0.05, 0.80]),
        vehicle_pos=torch.tensor([-0.60, -0.20, 1.00]),
        mask=torch.tensor([1, 0, 0, 0]),
    )
    obs = fresh.step(hover())
    s = fresh.sim.state()
    w, x, y, z = s.vehicle_quat[0].double().tolist()
    rot = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    p_v = s.vehicle_pos[0].double().tolist()
    m_b = (0.305, 0.0, -0.08)
    p_m = [p_v[i] + sum(rot[i][j] * m_b[j] for j in range(3)) for i in range(3)]
    p_o = s.object_pos[0].double().tolist()
    d_xy = math.hypot(p_m[0] - p_o[0], p_m[1] - p_o[1])
    d_z = abs(p_m[2] - p_o[2])
    d_q = abs(1 - rot[2][2])
    f_plus = lambda d, g: g / (1 + d * d)  # noqa: E731
    f_minus = lambda d, g, tau: f_plus(d, g) - g - 1 if d > tau else -1.0  # noqa: E731
    approach_xy = f_minus(d_xy, 2, 0.125) * (1 + f_plus(d_q, 1))
    approach_z = f_minus(d_z, 2, 0.05)
    # the previous object position was the start (-0.25, 0); the goal is (+0.25, 0)
    d_prev = math.hypot(-0.25 - 0.25, 0.0)
    d_now = math.hypot(p_o[0] - 0.25, p_o[1])
    progress = 1000 * (d_prev - d_now)
    assert obs["log/reward_approach_xy"][0].item() == pytest.approx(approach_xy, rel=1e-4)
    assert obs["log/reward_approach_z"][0].item() == pytest.approx(approach_z, rel=1e-4)
    assert obs["log/reward_progress"][0].item() == pytest.approx(progress, rel=1e-3)
    assert obs["log/reward_completion"][0].item() == 0.0
    total = approach_xy + approach_z + progress
    assert obs["reward"][0].item() == pytest.approx(total, rel=1e-3)


def test_training_friction_spread():
    values = training_friction(32, (0.05, 0.3), (0.55, 0.8))
    assert values[:16] == pytest.approx([0.05 + 0.25 * k / 15 for k in range(16)])
    assert values[16:] == pytest.approx([0.55 + 0.25 * k / 15 for k in range(16)])
    odd = training_friction(5, (0.05, 0.3), (0.55, 0.8))
    assert odd == pytest.approx([0.05, 0.175, 0.3, 0.55, 0.8])


def test_friction_assignment_per_env(fresh):
    assert fresh.sim.friction.tolist() == pytest.approx(
        training_friction(N, (0.05, 0.3), (0.55, 0.8))
    )
    obs = fresh.step(hover())
    assert obs["log/friction"].tolist() == pytest.approx(fresh.sim.friction.tolist())
    cfg = ap.EnvConfig(num_envs=3, friction=[0.2, 0.4, 0.6], depth=False)
    assert ap.config.friction_values(cfg) == [0.2, 0.4, 0.6]
    assert ap.config.friction_values(cfg.replace(friction=0.35)) == [0.35] * 3
