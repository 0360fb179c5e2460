"""Per-env physical parameters (`Simulator.set_physical_params`): the cube's mass and size, the
vehicle's mass, the thrust scale and the motor time constant act per env as the closed forms say,
without recompiling, and the nominal values leave a world without per-env bodies unchanged."""

import pytest
import torch

import aerialpush as ap
from aerialpush.sim.physical_params import nominal_physical_params

MU = 0.3


@pytest.fixture(scope="module")
def per_env_sim() -> ap.Simulator:
    return ap.Simulator(4, per_env_bodies=True)


@pytest.fixture()
def psim(per_env_sim: ap.Simulator) -> ap.Simulator:
    sim = per_env_sim
    sim.set_physical_params(**nominal_physical_params(sim.params))
    sim.reset()
    sim.set_friction(MU)
    sim.set_object_force(torch.zeros(3))
    sim.command_velocity(torch.zeros(3))
    return sim


def test_a_heavier_cube_slides_less_under_the_same_force(psim):
    # a = F / m - mu g from rest; semi-implicit Euler: x_n = a dt^2 n (n + 1) / 2
    masses = torch.tensor([0.3, 0.5, 0.8, 1.0], dtype=torch.float64)
    force = 4.0
    psim.set_physical_params(object_mass=masses)
    psim.set_object_force(torch.tensor([force, 0.0, 0.0]))
    start = psim.state().object_pos[:, 0].double()
    n, dt, g = 40, psim.substep, psim.gravity
    psim.step(n)
    moved = psim.state().object_pos[:, 0].double() - start
    expected = (force / masses - MU * g) * dt * dt * n * (n + 1) / 2
    assert torch.all(moved[1:] < moved[:-1])  # heavier, less far
    assert torch.allclose(moved, expected, rtol=0.05), (moved, expected)


def test_a_resized_cube_rests_at_its_height_and_is_seen_at_its_face(psim):
    edges = torch.tensor([0.06, 0.1, 0.12, 0.14], dtype=torch.float64)
    psim.set_physical_params(object_edge=edges)
    psim.reset()
    top = psim.assets.table_top_z
    z0 = psim.state().object_pos[:, 2].double()
    assert torch.allclose(z0, top + edges / 2, atol=1e-6)
    # the vehicle keeps its arm at the cube's mid-height
    lift = psim.state().vehicle_pos[:, 2].double() - psim.assets.vehicle_start[2]
    assert torch.allclose(lift, (edges - 0.1) / 2, atol=1e-6)
    psim.advance(1.0)
    pos = psim.state().object_pos.double()
    assert (pos[:, 2] - z0).abs().max() < 1e-3  # resting on the table, not sinking or floating
    # a camera 0.5 m in front of the cube's -x face, looking at it along +x (the vehicle moved away)
    psim.set_state(vehicle_pos=torch.tensor([-1.5, 1.0, 1.5]))
    start = pos[:, :3].clone()
    camera = torch.zeros(4, 7)
    camera[:, 0] = (start[:, 0] - 0.5).float()
    camera[:, 1] = start[:, 1].float()
    camera[:, 2] = start[:, 2].float()
    camera[:, 3] = 1.0
    depth = psim.render_depth(9, camera_pose=camera)[:, 0, 4, 4].double() * 5.0
    assert torch.allclose(depth, 0.5 - edges / 2, atol=0.01)


def test_thrust_scale_and_vehicle_mass(psim):
    # hovering with zero velocity command: the controller knows the mass, not the thrust scale;
    # steady state s m (k_v (0 - v_z) + g) = m g gives v_z = -(1 / s - 1) g / k_v
    scale = torch.tensor([1.0, 0.9, 1.0, 1.1], dtype=torch.float64)
    mass = torch.tensor([1.0, 1.0, 1.3, 0.8], dtype=torch.float64)
    psim.set_physical_params(thrust_scale=scale, vehicle_mass=mass)
    psim.reset()
    assert torch.allclose(
        psim.state().rotor_thrust.double(), (mass * psim.gravity / 4 / scale)[:, None].expand(4, 4)
    )
    psim.set_state(vehicle_pos=torch.tensor([-1.5, 1.0, 1.5]))
    psim.advance(2.0)
    vz = psim.state().vehicle_vel[:, 2].double()
    k_vz = psim.params.controller.k_vel[2]
    expected = -(1 / scale - 1) * psim.gravity / k_vz
    assert torch.allclose(vz, expected, atol=2e-3), (vz, expected)


def test_motor_time_constant(psim):
    taus = torch.tensor([0.02, 0.04, 0.06, 0.08], dtype=torch.float64)
    psim.set_physical_params(motor_time_constant=taus)
    psim.set_state(vehicle_pos=torch.tensor([-1.5, 1.0, 1.5]))
    before = psim.state().rotor_thrust.double()
    target = 3.0
    psim.command_thrust(torch.full((4, 4), target))
    n = 6
    psim.step(n)
    after = psim.state().rotor_thrust.double()
    alpha = 1 - torch.exp(-psim.substep / taus)
    expected = target + (before - target) * (1 - alpha)[:, None] ** n
    assert torch.allclose(after, expected, atol=1e-5)


def test_nominal_values_keep_a_world_without_per_env_bodies(sim):
    assert not sim.params.per_env_bodies
    sim.set_physical_params(object_mass=0.5, thrust_scale=1.0)  # nominal: nothing recompiled
    assert not sim.params.per_env_bodies


def test_other_values_move_to_a_per_env_world_with_the_state():
    sim = ap.Simulator(2)
    sim.set_friction(0.4)
    sim.command_velocity(torch.tensor([0.3, 0.0, 0.1]))
    sim.step(30)
    before = sim.state_dict()
    sim.set_physical_params(object_mass=torch.tensor([0.5, 0.9], dtype=torch.float64))
    assert sim.params.per_env_bodies
    after = sim.state_dict()
    for key in ("bodies", "rotor_thrust", "touch", "friction", "command"):
        assert torch.equal(before[key], after[key]), key
    assert after["physical"]["object_mass"].tolist() == [0.5, 0.9]
    sim.step(10)
    restored = ap.Simulator(2, per_env_bodies=True)
    restored.load_state_dict(after)
    restored.step(10)
    assert torch.equal(sim.raw_state(), restored.raw_state())


@pytest.mark.parametrize(
    "values",
    [
        {"object_mass": 0.0},
        {"object_edge": -0.1},
        {"vehicle_mass": float("nan")},
        {"thrust_scale": torch.tensor([1.0, 1.0, 0.0, 1.0])},
        {"motor_time_constant": -0.01},
        {"cube_mass": 1.0},
    ],
)
def test_bad_values_are_an_error_naming_them(sim, values):
    name = next(iter(values))
    with pytest.raises(ValueError, match=name):
        sim.set_physical_params(**values)
    assert not sim.params.per_env_bodies
