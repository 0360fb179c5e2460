"""`aerialpush.diff`: the rollouts of the cube and of the vehicle in free flight give the forward
simulator's trajectories (float32, in this process) and gradients equal to central finite
differences and to the closed form (float64, in a subprocess: tests/diff/gradcheck.py)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import aerialpush as ap
from aerialpush.diff import rollout_cube, rollout_vehicle

HERE = Path(__file__).parent
SUBSTEPS = 200
MU = torch.tensor([0.3, 0.5, 0.2])
FORCE = torch.tensor([[0.0, 0.0, 0.0], [3.0, 0.5, 0.0], [1.2, 0.0, 0.0]])  # N
VELOCITY = torch.tensor([[0.6, 0.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.2, 0.0]])  # m/s


@pytest.fixture(scope="module")
def forward_run():
    """(initial object state [3, 13], its state after SUBSTEPS forward substeps): the vehicle
    hovers at its start, far from the object."""
    sim = ap.Simulator(3)
    sim.set_friction(MU)
    sim.set_object_force(FORCE)
    sim.set_state(object_vel=VELOCITY)
    sim.command_velocity(torch.zeros(3, 3))
    start = sim.raw_state()[:, 1].clone()
    sim.step(SUBSTEPS)
    return start, sim.raw_state()[:, 1].clone()


def test_differentiable_rollout_matches_the_simulator(forward_run):
    start, end = forward_run
    traj = rollout_cube(start, FORCE[None].expand(SUBSTEPS, 3, 3), MU)
    assert traj.shape == (SUBSTEPS + 1, 3, 13)
    assert (traj[-1, :, :3] - end[:, :3]).abs().max() < 1e-5  # m, float32
    assert (traj[-1, :, 7:10] - end[:, 7:10]).abs().max() < 1e-3  # m/s
    assert (traj[-1, 1, :3] - start[1, :3]).norm() > 0.3  # the pushed cube did move


def test_gradients_reach_every_input(forward_run):
    start, _ = forward_run
    state = start.clone().requires_grad_(True)
    force = FORCE[None].repeat(SUBSTEPS, 1, 1).requires_grad_(True)
    mu = MU.clone().requires_grad_(True)
    mass = torch.full((3,), 0.5, requires_grad=True)
    traj = rollout_cube(state, force, mu, mass)
    traj[-1, :, 0].sum().backward()
    for grad in (state.grad, force.grad, mu.grad, mass.grad):
        assert torch.isfinite(grad).all()
    assert mu.grad[1] < 0 and mass.grad[1] < 0  # more friction or mass: the push goes less far
    assert force.grad[0, 1, 0] > force.grad[-1, 1, 0] > 0  # an early push counts for more


def test_leaving_the_supported_contact_is_an_error(forward_run):
    start, _ = forward_run
    force = FORCE.clone()
    force[2, 0] = 1.5  # slides off the table's edge within the rollout
    with pytest.raises(ValueError, match=r"envs \[2\]"):
        rollout_cube(start, force[None].expand(SUBSTEPS, 3, 3), MU)


def test_a_later_rollout_of_the_same_shape_leaves_the_earlier_graph_right(forward_run):
    """The kernels' fields hold the last rollout's states; an earlier graph's backward pass
    reruns its segment (a version count tells) and gets the gradients it would have got."""
    start, _ = forward_run
    force = FORCE[None].expand(SUBSTEPS, 3, 3)
    mu = MU.clone().requires_grad_(True)
    rollout_cube(start, force, mu)[-1, :, 0].sum().backward()
    alone = mu.grad.clone()
    mu.grad = None
    first = rollout_cube(start, force, mu)
    rollout_cube(start, force * 0.5, MU + 0.1)
    first[-1, :, 0].sum().backward()
    assert torch.equal(mu.grad, alone)


def run_gradcheck(*flags: str, timeout: int) -> dict:
    """The JSON line that tests/diff/gradcheck.py prints (its own process: float64 or 32)."""
    run = subprocess.run(
        [sys.executable, str(HERE / "gradcheck.py"), *flags],
        check=True,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def gradcheck() -> dict:
    return run_gradcheck(timeout=600)


def test_stopping_distance_gradient_against_finite_differences_and_closed_form(gradcheck):
    slide = gradcheck["slide"]
    assert slide["final_speed"] < 1e-3  # every cube has stopped
    assert slide["rel_err_fd"] < 1e-6
    # the discrete slide stops within n = v0 / (mu g dt) substeps: O(1/n) from the closed form
    assert slide["rel_err_closed_form"] < 0.03


def test_push_gradients_against_finite_differences(gradcheck):
    push = gradcheck["push"]
    assert push["final_x"] > -0.05  # moved over 0.2 m from its start at x = -0.25
    assert push["rel_err_fd"] < 1e-6
    assert push["grad_mu"] < 0 and push["grad_mass"] < 0


def test_free_flight_rollout_matches_the_simulator():
    sim = ap.Simulator(2)
    sim.set_state(vehicle_pos=torch.tensor([[-1.2, 0.5, 1.6], [-1.0, -0.8, 1.4]]))
    command = torch.tensor([[0.5, 0.2, 0.1, 0.3], [-0.2, 0.4, -0.1, -0.2]])
    sim.command_velocity(command[:, :3], yaw_rate=command[:, 3])
    start, thrust = sim.raw_state()[:, 0].clone(), sim.state().rotor_thrust
    sim.step(SUBSTEPS)
    states, thrusts = rollout_vehicle(start, thrust, command[None].expand(SUBSTEPS, 2, 4))
    assert states.shape == (SUBSTEPS + 1, 2, 13) and thrusts.shape == (SUBSTEPS + 1, 2, 4)
    assert (states[-1, :, :3] - sim.raw_state()[:, 0, :3]).abs().max() < 1e-5  # m, float32
    assert (thrusts[-1] - sim.state().rotor_thrust).abs().max() < 1e-4  # N


def test_free_flight_near_the_table_is_an_error():
    start = torch.zeros(1, 13)
    start[0, :3] = torch.tensor([0.0, 0.0, 0.9])  # above the table, within contact range
    start[0, 3] = 1.0
    with pytest.raises(ValueError, match="contact range"):
        rollout_vehicle(start, torch.full((1, 4), 2.45), torch.zeros(5, 1, 4))


@pytest.mark.parametrize("mode", ["velocity", "thrust"])
def test_free_flight_gradients_against_finite_differences(gradcheck, mode):
    flight = gradcheck[f"flight_{mode}"]
    assert flight["finite"]
    assert flight["rel_err_fd"] < 1e-6


def test_gradients_are_finite_over_random_rollouts_with_contacts():
    """1,000 cubes: dropped from up to 1 cm (contact onset) or resting, tilted up to 0.03 rad,
    yawed, spinning, sliding and pushed, on random friction and mass."""
    generator = torch.Generator().manual_seed(0)
    n, steps = 1000, 40

    def uniform(*shape, lo=-1.0, hi=1.0):
        return lo + (hi - lo) * torch.rand(*shape, generator=generator)

    state = torch.zeros(n, 13)
    state[:, 0] = uniform(n) * 0.15
    state[:, 1] = uniform(n) * 0.05
    state[:, 2] = uniform(n, lo=0.7998, hi=0.81)
    state[:, 3] = 1.0
    state[:, 4:7] = uniform(n, 3) * torch.tensor([0.015, 0.015, 0.5])  # half angles (rad)
    state[:, 7:9] = uniform(n, 2) * 0.3
    state[:, 10:13] = uniform(n, 3) * 0.5
    force = torch.zeros(steps, n, 3)
    force[:, :, :2] = uniform(1, n, 2) * 1.5
    inputs = [state, force, uniform(n, lo=0.05, hi=1.0), uniform(n, lo=0.3, hi=0.8)]
    for x in inputs:
        x.requires_grad_(True)
    traj = rollout_cube(*inputs)
    (traj[-1, :, :3].sum() + traj[-1, :, 7:10].sum()).backward()
    assert (traj[-1, :, 2] < 0.8005).float().mean() > 0.9  # they landed or stayed on the table
    for x in inputs:
        assert torch.isfinite(x.grad).all()


@pytest.mark.slow
def test_arm_push_gradients_against_finite_differences():
    """The vehicle pushing the object with its arm (kernels/diff/push.py): the object's final
    position against every substep's velocity command, the friction, the object's mass, the
    vehicle's velocity and the object's position and velocity, through checkpointed segments
    (16, 16, 8 substeps), and the same gradients in float32 against float64. Slow: the kernels
    of the vehicle, the arm contact and the object, plain and smoothed in float64 and plain in
    float32, compile in about 160 s (30 s with a warm kernel cache)."""
    out = run_gradcheck("--arm-push", timeout=3000)
    push = out["arm_push"]
    assert (
        push["object_moved"] > 0.003
    )  # m over the checked 0.2 s (6 mm measured): pushed throughout
    assert push["finite"]
    assert push["rel_err_fd"] < 1e-6
    assert push["grad_mu"] < 0  # more friction, a shorter push
    assert push["grad_mass"] < 0  # a heavier object, a shorter push
    # the last segment rerun (another rollout ran in between) gives the same gradients
    assert push["rerun_rel_diff"] < 1e-9
    smoothed = out["arm_push_smoothed"]
    assert smoothed["finite"] and smoothed["rel_err_fd"] < 1e-6
    assert smoothed["object_moved"] > 0.003
    # random pushes (commands, friction, mass, the cube's start): every gradient finite; most
    # stay in the supported contacts (1 of 1,001 left them, measured)
    random = out["random_arm_pushes"]
    assert random["rollouts"] >= 1000
    assert random["finite"] == random["rollouts"]
    assert random["unsupported"] < 0.1 * random["rollouts"]
    # float32: each of the 188 gradients of the base push (commands, friction, both bodies'
    # states, mass) within 5 % of float64's (max 0.96 % measured), none dropped to zero
    single32 = run_gradcheck("--arm-push-f32", timeout=3000)["arm_push"]["base_gradient"]
    single = torch.tensor(single32)
    double = torch.tensor(push["base_gradient"])
    assert single.shape == double.shape == (188,)
    assert ((single - double).abs() <= 0.05 * double.abs()).all()


@pytest.mark.parametrize("smoothing", [-0.1, float("nan"), float("inf"), "0.1"])
def test_push_rollout_rejects_a_bad_smoothing(smoothing):
    from aerialpush.diff import rollout_push

    state = torch.zeros(1, 13)
    state[:, 3] = 1.0
    command = torch.zeros(2, 1, 4)
    with pytest.raises(ValueError, match="smoothing"):
        rollout_push(state, torch.zeros(1, 4), state, command, torch.ones(1), smoothing=smoothing)


def test_push_rollout_matches_the_simulator():
    """The arm pushing the cube (the documented identify push), float32: the differentiable
    rollout's forward pass against Simulator.step after 200 substeps, at two frictions."""
    from aerialpush.diff import rollout_push
    from aerialpush.identify import PushProfile

    profile = PushProfile()
    sim = ap.Simulator(2)
    sim.set_friction(torch.tensor([0.3, 0.8]))
    cube = sim.raw_state()[:, 1].clone()
    vehicle = profile.vehicle_start(sim.params, cube[:, :2], sim.assets.vehicle_start[2])
    sim.set_state(vehicle_pos=vehicle[:, :3])
    start = sim.raw_state().clone()
    thrust = sim.state().rotor_thrust.clone()
    times = torch.arange(SUBSTEPS, dtype=torch.float64) * sim.substep
    command = profile.command_at(times).float()[:, None].expand(SUBSTEPS, 2, 4)
    for t in range(SUBSTEPS):
        sim.command_velocity(command[t, :, :3], yaw_rate=command[t, :, 3])
        sim.step(1)
    end = sim.raw_state()
    with torch.no_grad():
        traj = rollout_push(start[:, 0], thrust, start[:, 1], command, torch.tensor([0.3, 0.8]))
    assert (traj.object[-1, :, :3] - end[:, 1, :3]).abs().max() < 1e-5  # m, float32
    assert (traj.vehicle[-1, :, :3] - end[:, 0, :3]).abs().max() < 1e-5
    # in contact and moving after 1 s: 17 mm at mu 0.3, 6 mm at mu 0.8 (measured)
    assert (end[:, 1, 0] - start[:, 1, 0]).min() > 0.004


def _cube_inputs(n: int = 2, steps: int = 3):
    state = torch.zeros(n, 13)
    state[:, 2], state[:, 3], state[:, 7] = 0.8, 1.0, 0.5  # on the table top, sliding along x
    return state, torch.zeros(steps, n, 3), torch.full((n,), 0.4)


def _with(arguments, index, value):
    return [value if k == index else a for k, a in enumerate(arguments)]


@pytest.mark.parametrize(
    "index, bad, error, message",
    [
        (2, torch.tensor([0.4, -0.1]), ValueError, "friction must be >= 0"),
        (2, [0.4, 0.4], TypeError, "friction must be a tensor"),
        (2, torch.ones(2, dtype=torch.float16), TypeError, "friction must be float32"),
        (0, "nan-velocity", ValueError, "initial_state must be finite"),
        (0, "float16", TypeError, "initial_state must be float32"),
        (1, torch.zeros(0, 2, 3), ValueError, "object_force must be a tensor of shape"),
        (3, torch.tensor([0.25, 0.0]), ValueError, "object_mass must be > 0"),
    ],
)
def test_cube_rollout_names_each_bad_argument(index, bad, error, message):
    state, force, mu = _cube_inputs()
    if bad == "nan-velocity":
        bad = state.clone()
        bad[1, 7] = float("nan")
    elif bad == "float16":
        bad = state.half()
    arguments = _with([state, force, mu, torch.full((2,), 0.25)], index, bad)
    with pytest.raises(error, match=message):
        rollout_cube(*arguments)


@pytest.mark.parametrize("index, name", [(0, "vehicle_state"), (3, "command"), (4, "friction")])
def test_push_rollout_refuses_half_precision(index, name):
    from aerialpush.diff import rollout_push

    state = torch.zeros(1, 13)
    state[:, 3] = 1.0
    arguments = [state, torch.zeros(1, 4), state, torch.zeros(2, 1, 4), torch.ones(1)]
    arguments[index] = arguments[index].half()
    with pytest.raises(TypeError, match=f"{name} must be float32 or float64"):
        rollout_push(*arguments)
