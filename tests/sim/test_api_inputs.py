"""Bad input through the Simulator's Python API: each raises ValueError/TypeError naming the
argument and the expected shape or range, and leaves the simulator as it was."""

import math

import numpy as np
import pytest
import torch

import aerialpush as ap


def _snapshot(sim: ap.Simulator):
    state = sim.state()
    return (
        sim.raw_state().clone(),
        state.rotor_thrust.clone(),
        sim.friction.clone(),
        sim._command.clone(),
    )


def _assert_unchanged(sim, before):
    after = _snapshot(sim)
    for a, b in zip(before, after, strict=True):
        assert torch.equal(a, b)


BAD_CALLS = [
    # (call, exception, message pattern)
    (lambda s: s.advance(seconds=float("nan")), ValueError, "seconds must be finite"),
    (lambda s: s.advance(seconds=float("inf")), ValueError, "seconds must be finite"),
    (lambda s: s.advance(seconds=-1.0), ValueError, "at least one substep"),
    (lambda s: s.advance(seconds=1e12), ValueError, "at most"),
    (lambda s: s.advance(seconds="1"), TypeError, "seconds must be a real number"),
    (lambda s: s.step(2.5), TypeError, "n_substeps must be a whole number"),
    (lambda s: s.step(True), TypeError, "n_substeps must be a whole number"),
    (lambda s: s.step(0), ValueError, r"n_substeps must be in \[1"),
    (lambda s: s.render_depth(0), ValueError, r"size \(height\) must be in \[1, 4096\]"),
    (lambda s: s.render_depth(16.0), TypeError, "size .* whole number"),
    (lambda s: s.render_depth((8, 8, 8)), ValueError, "height, width"),
    (
        lambda s: s.render_depth(8, camera_pose=torch.tensor([0.0, 0, 1, 0, 0, 0, 0])),
        ValueError,
        "camera_pose has a zero quaternion",
    ),
    (
        lambda s: s.render_depth(8, camera_pose=torch.zeros(3, 7)),
        ValueError,
        r"camera_pose must have shape \[4, 7\] or \[7\], got \[3, 7\]",
    ),
    (
        lambda s: s.render_depth(8, out=torch.empty(4, 1, 8, 9)),
        ValueError,
        r"out must be .*\[4, 1, 8, 8\]",
    ),
    (
        lambda s: s.set_state(object_pos=torch.zeros(4, 2)),
        ValueError,
        r"object_pos must have shape \[4, 3\] or \[3\], got \[4, 2\]",
    ),
    (
        lambda s: s.set_state(vehicle_quat=torch.zeros(4)),
        ValueError,
        "vehicle_quat has a zero quaternion",
    ),
    (
        lambda s: s.set_state(rotor_thrust=torch.ones(2, 4)),
        ValueError,
        r"rotor_thrust must have shape \[4, 4\] or \[4\]",
    ),
    # one good value and one bad: nothing may be written
    (
        lambda s: s.set_state(object_pos=torch.ones(3), object_vel=torch.ones(5)),
        ValueError,
        "object_vel must have shape",
    ),
    (
        lambda s: s.set_state(object_vel=torch.ones(3, dtype=torch.complex64)),
        TypeError,
        "object_vel must be real",
    ),
    (lambda s: s.set_state(object_vel=[1j, 0, 0]), TypeError, "object_vel must be real"),
    (lambda s: s.set_state(object_vel="fast"), TypeError, "object_vel must be a number"),
    (
        lambda s: s.set_state(object_pos=torch.ones(3), mask=torch.ones(4)),
        TypeError,
        "mask must be a \\[4\\] bool tensor",
    ),
    (
        lambda s: s.set_state(object_pos=torch.ones(3), mask=torch.ones(3, dtype=torch.bool)),
        ValueError,
        r"mask must have shape \[4\]",
    ),
    (lambda s: s.set_friction(torch.tensor(0.3 + 0.1j)), TypeError, "friction must be real"),
    (lambda s: s.set_friction(np.array([0.3, 0.4])), ValueError, "friction must have shape"),
    (
        lambda s: s.command_velocity(torch.zeros(4, 3, dtype=torch.complex128)),
        TypeError,
        "velocity must be real",
    ),
    (
        lambda s: s.command_velocity(torch.zeros(3), yaw_rate=torch.zeros(2)),
        ValueError,
        r"yaw_rate must have shape \[4\] or a scalar",
    ),
    (lambda s: s.command_thrust(torch.zeros(5)), ValueError, r"thrust must have shape \[4, 4\]"),
    (lambda s: s.set_object_force([1.0, float("nan"), 0.0]), ValueError, "non-finite"),
    (lambda s: s.reset(mask=torch.tensor([1, 2, 0, 0])), TypeError, "mask must be"),
]


@pytest.mark.parametrize("call,error,message", BAD_CALLS)
def test_bad_input_names_the_argument_and_changes_nothing(sim, call, error, message):
    sim.command_velocity(torch.tensor([0.2, 0.0, 0.1]), yaw_rate=0.1)
    sim.set_friction(torch.tensor([0.2, 0.4, 0.6, 0.8]))
    sim.advance(0.05)
    before = _snapshot(sim)
    with pytest.raises(error, match=message):
        call(sim)
    _assert_unchanged(sim, before)


def test_camera_quaternion_is_normalised(sim):
    """A camera pose with a quaternion of any non-zero length gives the unit quaternion's image."""
    q = torch.tensor([0.96, -0.04, 0.2, 0.18])
    q = q / q.norm()
    unit = torch.cat([torch.tensor([-1.2, 0.3, 1.5]), q])
    twice = torch.cat([unit[:3], 2.0 * q])
    a = sim.render_depth(24, camera_pose=unit).clone()
    b = sim.render_depth(24, camera_pose=twice).clone()
    assert (a - b).abs().max() < 1e-5
    assert a.std() > 0.01  # the image shows something


def test_valid_forms_are_accepted(sim):
    sim.set_state(object_vel=np.array([0.1, 0.0, 0.0]), vehicle_pos=[[0.0, 0.0, 1.5]] * 4)
    sim.set_state(object_pos=torch.tensor([-0.25, 0.0, 0.80]), mask=[True, False, True, False])
    sim.step(np.int64(2))
    sim.advance(seconds=np.float32(0.01))
    sim.set_friction(0.3)
    sim.set_friction([0.1, 0.2, 0.3, 0.4])
    assert sim.render_depth((8, 12)).shape == (4, 1, 8, 12)
    out = torch.empty(4, 1, 8, 8)
    assert sim.render_depth(8, out=out) is out
    assert math.isclose(float(sim.friction[3]), 0.4, rel_tol=1e-6)


def test_optimize_kernels_reaches_taichi(monkeypatch):
    """SimConfig.optimize_kernels is handed to the one place Taichi is initialised."""
    import aerialpush.sim.simulator as simulator_module

    seen = {}

    class Stop(Exception):
        pass

    def fake_init(arch, cpu_threads, precision, optimize):
        seen.update(arch=arch, threads=cpu_threads, precision=precision, optimize=optimize)
        raise Stop

    monkeypatch.setattr(simulator_module, "init_taichi", fake_init)
    with pytest.raises(Stop):
        ap.Simulator(2, ap.SimConfig(optimize_kernels=True, cpu_threads=1))
    assert seen == {"arch": "cpu", "threads": 1, "precision": "f32", "optimize": True}
