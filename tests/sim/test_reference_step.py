"""The kernel's substep against the NumPy reference (controller, motors, integration, one contact)."""

import math

import numpy as np
import torch

from tests.sim.reference_step import quat_to_mat, substep


def _axis_angle_quat(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    axis /= np.linalg.norm(axis)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * axis)])


def test_one_substep_matches_numpy_reference(sim):
    p = sim.params
    q_obj = _axis_angle_quat([1.0, 1.0, 0.0], 0.6)
    rot_o = quat_to_mat(q_obj)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.05
    lowest = corners[np.argmin((corners @ rot_o.T)[:, 2])]
    depth = 0.001  # m, the lowest corner is 1 mm into the floor, all others well above
    centre = np.array([1.2, -1.0, 0.0])
    centre[2] = -(rot_o @ lowest)[2] - depth
    corner_w = centre + rot_o @ lowest
    state = np.zeros((2, 13))
    state[0, 0:3] = [-1.0, 1.0, 1.5]
    state[0, 3:7] = _axis_angle_quat([0.3, -0.5, 1.0], 0.2)
    state[0, 7:10] = [0.2, -0.1, 0.05]
    state[0, 10:13] = [0.3, -0.2, 0.1]
    state[1, 0:3] = centre
    state[1, 3:7] = q_obj
    state[1, 7:10] = [0.3, -0.2, -0.4]
    state[1, 10:13] = [0.5, 1.0, -2.0]
    thrust = np.array([2.0, 2.6, 2.3, 2.5])
    command = np.array([0.4, -0.2, 0.1, 0.3])

    sim.set_state(
        vehicle_pos=torch.tensor(state[0, 0:3]),
        vehicle_quat=torch.tensor(state[0, 3:7]),
        vehicle_vel=torch.tensor(state[0, 7:10]),
        vehicle_omega=torch.tensor(state[0, 10:13]),
        object_pos=torch.tensor(state[1, 0:3]),
        object_quat=torch.tensor(state[1, 3:7]),
        object_vel=torch.tensor(state[1, 7:10]),
        object_omega=torch.tensor(state[1, 10:13]),
        rotor_thrust=torch.tensor(thrust),
    )
    sim.command_velocity(torch.tensor(command[:3]), torch.tensor(command[3]))
    sim.step(1)
    got = sim.raw_state()[0].double().numpy()
    got_thrust = sim.state().rotor_thrust[0].double().numpy()
    contact_point = corner_w + 0.5 * depth * np.array([0, 0, 1.0])
    want, want_thrust = substep(p, state, thrust, command, 0.5, contact_point, depth)

    np.testing.assert_allclose(got_thrust, want_thrust, atol=2e-5)
    np.testing.assert_allclose(got[0], want[0], atol=2e-5)  # vehicle
    np.testing.assert_allclose(got[1], want[1], atol=2e-5)  # object with the contact
    # the contact did something: the object's downward velocity was stopped at the corner
    assert want[1, 9] > -0.1 and abs(want[1, 9] - state[1, 9]) > 0.1
