"""docs/spec.md section 10: the physics invariants with analytic answers, at the default substep."""

import math

import pytest
import torch

from aerialpush.sim.rotation import quat_to_matrix

MASS = 0.5  # kg, the object (assets/scene.toml)
START_X = -0.25  # m


def _object(sim, env=0):
    s = sim.state()
    return s.object_pos[env].double(), s.object_vel[env].double()


def test_free_fall_matches_semi_implicit_euler_closed_form(sim):
    sim.set_state(
        object_pos=torch.tensor([1.0, 1.0, 2.5]), object_vel=torch.tensor([0.2, 0.0, 0.5])
    )
    n, dt, g = 100, sim.substep, sim.gravity
    sim.step(n)
    pos, vel = _object(sim)
    # v_k = v0 - k g dt, x_n = x0 + dt sum_{k=1..n} v_k
    z = 2.5 + 0.5 * n * dt - g * dt * dt * n * (n + 1) / 2
    assert pos[2].item() == pytest.approx(z, abs=1e-5)
    assert pos[0].item() == pytest.approx(1.0 + 0.2 * n * dt, abs=1e-5)
    assert vel[2].item() == pytest.approx(0.5 - g * n * dt, abs=1e-5)


@pytest.mark.parametrize("mu", [0.05, 0.2, 0.4, 0.6, 0.8])
def test_resting_object_does_not_drift(sim, mu):
    sim.set_friction(mu)
    start, _ = _object(sim)
    sim.advance(10.0)
    pos, _ = _object(sim)
    assert (pos - start).norm().item() < 1e-3


@pytest.mark.parametrize("mu", [0.05, 0.5])
def test_a_resting_cube_settles_within_the_slop_and_then_stays(sim, mu):
    """The 4-sweep Gauss-Seidel solver does not converge on the four corner contacts in one
    substep: the first-solved corners take more of the load, so a cube set down at rest tilts
    and sinks a little before it settles (docs/physics.md, "A cube at rest"). Bounded: within
    2 s it sinks less than the 0.5 mm penetration slop, tilts < 0.5 deg and slides < 0.5 mm
    (measured 0.25 mm, 0.29 deg, 0.26 mm at mu 0.05); from 4 s to 10 s it stays put."""
    sim.set_friction(mu)
    start, _ = _object(sim)
    sim.advance(2.0)
    pos, _ = _object(sim)
    assert 0 < start[2] - pos[2] < sim.params.solver.penetration_slop
    assert _tilt_deg(sim.state().object_quat[0]) < 0.5
    assert (pos[:2] - start[:2]).norm() < 5e-4
    sim.advance(2.0)
    settled, _ = _object(sim)
    sim.advance(6.0)
    pos, vel = _object(sim)
    assert (pos - settled).norm() < 1e-5
    assert vel.norm() < 1e-4


@pytest.mark.parametrize("mu", [0.2, 0.5, 0.8])
def test_sliding_stopping_distance(sim, mu):
    sim.set_friction(mu)
    sim.set_state(object_vel=torch.tensor([1.0, 0.0, 0.0]))
    sim.advance(1.0)
    pos, vel = _object(sim)
    expected = 1.0 / (2 * mu * sim.gravity)
    assert vel.norm().item() < 1e-3  # stopped
    assert (pos[0].item() - START_X) == pytest.approx(expected, rel=0.05)
    assert abs(pos[1].item()) < 1e-3  # went straight


@pytest.mark.parametrize("mu", [0.05, 0.3, 0.8])
def test_push_force_below_friction_holds(sim, mu):
    sim.set_friction(mu)
    force = 0.89 * mu * MASS * sim.gravity
    sim.set_object_force(torch.tensor([force, 0.0, 0.0]))
    sim.advance(2.0)
    pos, vel = _object(sim)
    assert abs(pos[0].item() - START_X) < 1e-3
    assert vel.norm().item() < 1e-3


@pytest.mark.parametrize("mu", [0.05, 0.3, 0.8])
def test_push_force_above_friction_accelerates(sim, mu):
    sim.set_friction(mu)
    force = 1.5 * mu * MASS * sim.gravity
    sim.set_object_force(torch.tensor([force, 0.0, 0.0]))
    sim.advance(0.1)  # settle into sliding
    _, v1 = _object(sim)
    sim.advance(0.2)
    _, v2 = _object(sim)
    acceleration = (v2[0] - v1[0]).item() / 0.2
    assert acceleration == pytest.approx((force - mu * MASS * sim.gravity) / MASS, rel=0.05)


def _tilt_deg(quat):
    w, x, y, z = quat.double().unbind(-1)
    return torch.rad2deg(torch.acos((1 - 2 * (x * x + y * y)).clamp(-1, 1)))


def test_hover_holds_position(sim):
    start = torch.tensor([-1.5, 1.0, 1.5])
    sim.set_state(vehicle_pos=start)
    sim.command_velocity(torch.zeros(3))
    sim.advance(10.0)
    assert (sim.state().vehicle_pos[0] - start).norm().item() < 0.02


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_velocity_step_response(sim, axis):
    sim.set_state(vehicle_pos=torch.tensor([-1.5, 1.0, 1.5]))
    cmd = torch.zeros(3)
    cmd[axis] = 0.5
    sim.command_velocity(cmd)
    speeds, tilts = [], []
    for _ in range(round(2.0 / sim.substep)):
        sim.step(1)
        s = sim.state()
        speeds.append(s.vehicle_vel[0, axis].item())
        tilts.append(_tilt_deg(s.vehicle_quat[0]).item())
    steps_to_90 = next(k for k, v in enumerate(speeds) if v >= 0.45) + 1
    assert steps_to_90 * sim.substep <= 1.0
    assert max(speeds) <= 0.5 * 1.2
    assert max(tilts) < 35.0


def test_tilt_limit_under_full_speed_command(sim):
    sim.set_state(vehicle_pos=torch.tensor([-1.5, -1.5, 1.5]))
    sim.command_velocity(torch.tensor([3.0, 3.0, 0.0]))  # far beyond the action range
    worst = 0.0
    for _ in range(40):
        sim.step(5)
        worst = max(worst, _tilt_deg(sim.state().vehicle_quat[0]).item())
    assert worst < 35.0


def test_yaw_rate_command(sim):
    sim.set_state(vehicle_pos=torch.tensor([-1.5, 1.0, 1.5]))
    sim.command_velocity(torch.zeros(3), yaw_rate=torch.tensor(math.pi / 4))
    sim.advance(2.0)
    assert sim.state().vehicle_omega[0, 2].item() == pytest.approx(math.pi / 4, rel=0.02)


def test_pushing_moves_object_and_slows_vehicle(sim):
    """Two-way coupling: the arm's tip starts at the cube's rear face and pushes it along; the same
    flight with the cube removed (env 1) goes further and faster."""
    sim.set_friction(0.1)
    # arm tip (x_B 0.43 + radius 0.012) just behind the cube's rear face at x = -0.30; flying a
    # little high keeps the tip clear of the table top while the vehicle pitches forward
    tip_reach = 0.43 + 0.012
    sim.set_state(vehicle_pos=torch.tensor([-0.30 - tip_reach - 0.002, 0.0, 0.92]))
    sim.set_state(object_pos=torch.tensor([2.0, -2.0, 0.05]), mask=torch.tensor([0, 1, 0, 0]))
    sim.command_velocity(torch.tensor([0.3, 0.0, 0.0]))
    sim.advance(2.0)
    s = sim.state()
    assert not s.touch[0, 1]  # the vehicle never rests on the table in the last step
    assert s.touch[0, 0]  # vehicle-object contact
    pushed = s.object_pos[0, 0].item() - START_X
    assert pushed > 0.3  # the cube moved with the arm...
    tip_x = s.vehicle_pos[0, 0].item() + tip_reach
    assert tip_x == pytest.approx(s.object_pos[0, 0].item() - 0.05, abs=0.02)  # ...and stays at it
    assert (
        s.vehicle_pos[1, 0].item() > s.vehicle_pos[0, 0].item() + 0.01
    )  # free flight went further
    assert s.vehicle_vel[0, 0].item() < s.vehicle_vel[1, 0].item() - 0.005  # pushing slows it


def test_depth_of_a_box_face_at_known_distance(sim):
    # camera 1.0 m in front of the table's -x face (x = -0.4), looking +x at mid-height
    sim.set_state(vehicle_pos=torch.tensor([-2.0, 2.0, 2.5]))
    pose = torch.tensor([-1.4, 0.0, 0.375, 1.0, 0.0, 0.0, 0.0])
    depth = sim.render_depth(64, camera_pose=pose)[0, 0].double()
    far = sim.params.camera_far
    centre = depth[24:40, 24:40] * far  # pixels on the table face (z-depth is constant on it)
    assert (centre - 1.0).abs().max().item() < 0.01


def test_vehicle_camera_sees_floor_at_analytic_depth(sim):
    # vehicle level at 1.5 m, facing +x from the middle of the room; centre ray hits the floor
    sim.set_state(vehicle_pos=torch.tensor([-2.3, 1.5, 1.5]))
    depth = sim.render_depth(64)[0, 0].double() * sim.params.camera_far
    pitch = sim.params.camera_pitch_down
    # camera 1.5 m up; optical axis pitched down; pixel rows around the centre look along it
    # pixel ray (forward, -x_img, -y_img) in the camera frame: z-depth of the floor hit is
    # h / (sin(pitch) + y_img cos(pitch)); column 24 is clear of the arm (on the centre line)
    tan_y = math.tan(sim.params.camera_hfov / 2)
    for row in (31, 40, 55):
        y_img = (2 * (row + 0.5) / 64 - 1) * tan_y
        z_depth = 1.5 / (math.sin(pitch) + y_img * math.cos(pitch))
        assert depth[row, 24].item() == pytest.approx(z_depth, abs=0.01)


def test_vehicle_camera_matches_the_same_pose_given_explicitly(sim):
    """The vehicle camera reuses a cached image of the arm and feet; the general path casts them."""
    yaw, tilt = 0.7, 0.15
    q_yaw = torch.tensor([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q_tilt = torch.tensor([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
    q_v = _quat_mul(q_yaw, q_tilt)
    sim.set_state(vehicle_pos=torch.tensor([-0.8, -0.3, 0.95]), vehicle_quat=q_v)
    pitch = sim.params.camera_pitch_down
    q_cam = _quat_mul(q_v, torch.tensor([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]))
    s = sim.state()
    rot = quat_to_matrix(s.vehicle_quat[0:1].double())[0]
    cam_pos = s.vehicle_pos[0].double() + rot @ torch.tensor(sim.params.camera_position).double()
    pose = torch.cat([cam_pos.float(), q_cam])
    own = sim.render_depth(48)[0, 0]
    given = sim.render_depth(48, camera_pose=pose)[0, 0]
    assert (own < 0.2).any()  # the arm is in view
    assert (own - given).abs().max().item() < 1e-3


def _quat_mul(a, b):
    aw, ax, ay, az = a.tolist()
    bw, bx, by, bz = b.tolist()
    return torch.tensor(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )
