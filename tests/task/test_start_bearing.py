"""`EnvConfig.start_bearing_spread`: the vehicle starts on the circle about the cube's start at
the usual distance and height, facing the cube, at a bearing within the spread, drawn from each
env's own stream; 0 keeps the fixed start."""

import math

import pytest
import torch

import aerialpush as ap


def _env(spread: float, num_envs: int = 6, friction=0.4, **kw) -> ap.PushEnv:
    cfg = ap.EnvConfig(
        num_envs=num_envs, friction=friction, depth=False, start_bearing_spread=spread, **kw
    )
    return ap.PushEnv(cfg)


def _starts(env: ap.PushEnv):
    obs = env.reset()
    return obs["priv/vehicle_pos"].double(), obs["priv/vehicle_quat"].double(), obs


def test_zero_spread_is_the_fixed_start():
    pos, quat, _ = _starts(_env(0.0))
    start = ap.Simulator(1).start_bodies()
    assert torch.allclose(pos, start.vehicle.pos.double().expand_as(pos), atol=1e-6)
    assert torch.allclose(quat, start.vehicle.quat.double().expand_as(quat), atol=1e-6)


def test_spread_starts_face_the_cube_at_the_usual_distance_and_height():
    spread = 2.0
    env = _env(spread, num_envs=16)
    pos, quat, obs = _starts(env)
    start = env.sim.start_bodies()
    cube = start.object.pos.double()
    usual = start.vehicle.pos.double()
    offset = pos[:, :2] - cube[:2]
    radius = float((usual[:2] - cube[:2]).norm())
    assert torch.allclose(offset.norm(dim=-1), torch.full((16,), radius, dtype=torch.float64))
    assert torch.allclose(pos[:, 2], usual[2].expand(16).double(), atol=1e-6)
    bearing = torch.atan2(offset[:, 1], offset[:, 0])
    off_usual = torch.remainder(bearing - math.pi + math.pi, 2 * math.pi) - math.pi
    assert off_usual.abs().max() <= spread + 1e-6
    assert off_usual.std() > 0.3  # they differ between envs
    w, z = quat[:, 0], quat[:, 3]
    yaw = 2.0 * torch.atan2(z, w)
    heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], -1)
    to_cube = -offset / offset.norm(dim=-1, keepdim=True)
    assert torch.allclose(heading, to_cube, atol=1e-5)  # the body x axis points at the cube
    assert torch.allclose(quat[:, 1:3], torch.zeros(16, 2, dtype=torch.float64))
    assert obs["priv/vehicle_vel"].abs().max() == 0


def test_spread_starts_do_not_depend_on_the_batch_and_change_per_episode():
    big, _, _ = _starts(_env(1.0, num_envs=6, friction=(0.2, 0.2, 0.4, 0.4, 0.6, 0.6)))
    small, _, _ = _starts(_env(1.0, num_envs=2, friction=(0.4, 0.4), env_ids=(2, 3)))
    assert torch.equal(big[2:4], small)  # the same envs (mu 0.4, ids 2 and 3) alone
    env = _env(1.0, num_envs=2)
    first, _, _ = _starts(env)
    env.seed(123)
    second, _, _ = _starts(env)
    assert not torch.allclose(first, second)


@pytest.mark.parametrize("spread", [-0.1, 3.5, float("nan"), True])
def test_a_bad_spread_is_an_error(spread):
    with pytest.raises(ValueError, match="start_bearing_spread"):
        ap.EnvConfig(start_bearing_spread=spread)
