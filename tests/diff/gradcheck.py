"""Gradient checks of `aerialpush.diff.rollout_cube` in float64 (run in its own process, since
Taichi's precision is fixed per process): reverse-mode gradients against central finite
differences, the finite-difference directions batched as envs. Prints one JSON line.

Scenarios (the derivative exists in both):
- slide: a cube sliding at v0 on the table comes to rest; d(stopping distance)/d mu against
  finite differences and against the closed form d(v0^2 / (2 mu g)) / d mu = -v0^2 / (2 mu^2 g).
- push: a cube pushed from rest by a force above the static threshold mu m g; the gradient of
  its final x + 0.3 y with respect to every substep's force, mu, the mass and the initial state,
  along random directions.
"""

import json
import sys

import torch

from aerialpush.config import SimConfig
from aerialpush.diff import rollout_cube, rollout_vehicle
from aerialpush.diff.push import rollout_push
from aerialpush.sim.assets import load_assets, world_params

EPS = 1e-6  # central differences (f64)
SUBSTEP = 0.002  # s; the slide stops within 25 to 65 substeps, 1/n of the closed form's time
DURATION = 0.45  # s; every SLIDE_MU has stopped by then
V0 = 0.5  # m/s, launch speed of the slide
SLIDE_MU = torch.tensor([0.2, 0.35, 0.5], dtype=torch.float64)
PUSH_FORCE = 3.0  # N along x; static threshold mu m g = 1.47 N at PUSH_MU
PUSH_MU = 0.3
DIRECTIONS = 6  # random directions of the push and flight checks
FLIGHT_SUBSTEPS = 100  # 0.5 s at the default substep
FLIGHT_START = [-1.2, 0.5, 1.5]  # m, clear of the table and the room
ARM_GAP = 0.02  # m, from the arm's tip to the object's face at the start of the arm push
ARM_LIFT = 0.03  # m, the vehicle above its start height (the tip 3 cm above the object's centre)
ARM_APPROACH = 160  # substeps of the approach (not checked): the arm ends up pushing
ARM_CHECKED = 40  # substeps checked: pushing throughout
ARM_SPEED = 0.4  # m/s, the velocity set point along x
ARM_MU = 0.3
ARM_ENVS = 1 + 2 * DIRECTIONS  # the base point and both signs of each direction
# substeps per checkpointed segment in the arm checks: the 40 checked substeps run as 16, 16, 8,
# chained through checkpoints; every arm rollout uses the same (envs, segment), one compilation
ARM_SEGMENT = 16
SMOOTHING = 0.05  # the contact laws' temperature of the smoothed arm push
RANDOM_PUSHES = 1001  # random arm pushes whose gradients must be finite (77 batches of 13 envs)


def _start(n: int, start: list[float]) -> torch.Tensor:
    state = torch.zeros(n, 13, dtype=torch.float64)
    state[:, :3] = torch.tensor(start, dtype=torch.float64)
    state[:, 3] = 1.0
    return state


def _slide_inputs(steps: int, start: list[float]):
    """A cube launched at V0 along x, for each of SLIDE_MU, plus and minus EPS."""
    mu = torch.cat([SLIDE_MU, SLIDE_MU + EPS, SLIDE_MU - EPS])
    state = _start(len(mu), start)
    state[:, 7] = V0
    return state, torch.zeros(steps, len(mu), 3, dtype=torch.float64), mu, None


def _slide_report(traj, mu_grad, gravity: float) -> dict:
    k = len(SLIDE_MU)
    distance = (traj[-1, :, 0] - traj[0, :, 0]).detach()
    ad = mu_grad[:k]
    fd = (distance[k : 2 * k] - distance[2 * k :]) / (2 * EPS)
    closed = -(V0**2) / (2 * SLIDE_MU**2 * gravity)
    return {
        "mu": SLIDE_MU.tolist(),
        "distance": distance[:k].tolist(),
        "distance_closed_form": (V0**2 / (2 * SLIDE_MU * gravity)).tolist(),
        "ad": ad.tolist(),
        "fd": fd.tolist(),
        "closed_form": closed.tolist(),
        "rel_err_fd": ((ad - fd).abs() / fd.abs()).max().item(),
        "rel_err_closed_form": ((ad - closed).abs() / closed.abs()).max().item(),
        "final_speed": traj[-1, :k, 7:10].detach().norm(dim=1).max().item(),
    }


def _push_directions(steps: int):
    """Random directions in (force [S, 3], mu, mass, initial state [13])."""
    generator = torch.Generator().manual_seed(0)
    d_force = torch.randn(DIRECTIONS, steps, 3, generator=generator, dtype=torch.float64)
    d_force[:, :, 2] *= 0.1  # keep the normal force small against gravity
    d_mu = torch.randn(DIRECTIONS, generator=generator, dtype=torch.float64) * 0.1
    d_mass = torch.randn(DIRECTIONS, generator=generator, dtype=torch.float64) * 0.1
    d_state = torch.zeros(DIRECTIONS, 13, dtype=torch.float64)
    d_state[:, 7:9] = torch.randn(DIRECTIONS, 2, generator=generator, dtype=torch.float64) * 0.1
    d_state[:, 0:2] = torch.randn(DIRECTIONS, 2, generator=generator, dtype=torch.float64) * 0.01
    return d_force, d_mu, d_mass, d_state


def _push_inputs(steps: int, start: list[float], mass: float):
    """A cube pushed from rest by PUSH_FORCE along x (and a small varying y force) at PUSH_MU:
    the base env, then EPS and -EPS along each direction."""
    d_force, d_mu, d_mass, d_state = _push_directions(steps)
    base_force = torch.zeros(steps, 3, dtype=torch.float64)
    base_force[:, 0] = PUSH_FORCE
    base_force[:, 1] = 0.4 * torch.sin(torch.arange(steps, dtype=torch.float64) / 10)
    signs = torch.cat([torch.zeros(1), torch.ones(DIRECTIONS), -torch.ones(DIRECTIONS)])
    signs = signs.to(torch.float64) * EPS
    index = torch.cat([torch.zeros(1, dtype=torch.long), torch.arange(DIRECTIONS).repeat(2)])
    force = base_force[:, None, :] + (signs[:, None, None] * d_force[index]).transpose(0, 1)
    mu = PUSH_MU + signs * d_mu[index]
    masses = mass + signs * d_mass[index]
    state = _start(len(signs), start) + signs[:, None] * d_state[index]
    return state, force, mu, masses


def _push_report(traj, grads, steps: int) -> dict:
    state_grad, force_grad, mu_grad, mass_grad = grads
    d_force, d_mu, d_mass, d_state = _push_directions(steps)
    objective = (traj[-1, :, 0] + 0.3 * traj[-1, :, 1]).detach()
    fd = (objective[1 : 1 + DIRECTIONS] - objective[1 + DIRECTIONS :]) / (2 * EPS)
    ad = (
        (force_grad[:, 0][None] * d_force).sum((1, 2))
        + mu_grad[0] * d_mu
        + mass_grad[0] * d_mass
        + (state_grad[0][None] * d_state).sum(1)
    )
    return {
        "final_x": traj[-1, 0, 0].item(),
        "grad_mu": mu_grad[0].item(),
        "grad_mass": mass_grad[0].item(),
        "grad_force_x_first": force_grad[0, 0, 0].item(),
        "grad_force_x_last": force_grad[-1, 0, 0].item(),
        "ad": ad.tolist(),
        "fd": fd.tolist(),
        "rel_err_fd": ((ad - fd).abs() / fd.abs().max()).max().item(),
    }


def flight(sim: SimConfig, hover_thrust: float, mode: str) -> dict:
    """Final x + 0.5 y + 0.3 z of the vehicle in free flight under a per-substep command
    (velocity set points, or rotor thrusts), from hover at 1.5 m, along random directions in the
    commands and the initial state."""
    steps = FLIGHT_SUBSTEPS
    generator = torch.Generator().manual_seed(1)
    scale = 0.1 if mode == "velocity" else 0.05  # m/s (rad/s) or N
    d_command = torch.randn(DIRECTIONS, steps, 4, generator=generator, dtype=torch.float64) * scale
    d_state = torch.zeros(DIRECTIONS, 13, dtype=torch.float64)
    d_state[:, 0:3] = torch.randn(DIRECTIONS, 3, generator=generator, dtype=torch.float64) * 0.01
    d_state[:, 7:10] = torch.randn(DIRECTIONS, 3, generator=generator, dtype=torch.float64) * 0.1
    d_state[:, 10:13] = torch.randn(DIRECTIONS, 3, generator=generator, dtype=torch.float64) * 0.1
    base = torch.tensor([0.5, 0.2, 0.1, 0.3], dtype=torch.float64)
    if mode == "thrust":
        base = hover_thrust * torch.tensor([1.02, 1.0, 0.99, 1.01], dtype=torch.float64)
    signs = torch.cat([torch.zeros(1), torch.ones(DIRECTIONS), -torch.ones(DIRECTIONS)])
    signs = signs.to(torch.float64) * EPS
    index = torch.cat([torch.zeros(1, dtype=torch.long), torch.arange(DIRECTIONS).repeat(2)])
    command = base + (signs[:, None, None] * d_command[index]).transpose(0, 1)
    state = _start(len(signs), FLIGHT_START) + signs[:, None] * d_state[index]
    thrust = torch.full((len(signs), 4), hover_thrust, dtype=torch.float64)
    command.requires_grad_(True)
    state.requires_grad_(True)
    states, _ = rollout_vehicle(state, thrust, command, mode, sim=sim)
    objective = states[-1, :, 0] + 0.5 * states[-1, :, 1] + 0.3 * states[-1, :, 2]
    objective[0].backward()
    fd = (objective[1 : 1 + DIRECTIONS] - objective[1 + DIRECTIONS :]).detach() / (2 * EPS)
    ad = (command.grad[:, 0][None] * d_command).sum((1, 2)) + (state.grad[0][None] * d_state).sum(1)
    return {
        "mode": mode,
        "displacement": (states[-1, 0, :3] - states[0, 0, :3]).tolist(),
        "ad": ad.tolist(),
        "fd": fd.tolist(),
        "rel_err_fd": ((ad - fd).abs() / fd.abs().max()).max().item(),
        "finite": bool(torch.isfinite(command.grad).all() and torch.isfinite(state.grad).all()),
    }


def _push(vehicle, thrust, cube, command, mu, sim, assets, smoothing=0.0, mass=None, on="raise"):
    """`rollout_push` of ARM_ENVS envs in segments of ARM_SEGMENT substeps."""
    return rollout_push(
        vehicle, thrust, cube, command, mu, object_mass=mass, sim=sim, assets=assets,
        smoothing=smoothing, segment=ARM_SEGMENT, on_unsupported=on,
    )  # fmt: skip


def _arm_push_start(sim: SimConfig, assets, params):
    """The vehicle's and object's states (and rotor thrusts) after ARM_APPROACH substeps of the
    approach from the task's start: the arm pushes the object at ARM_SPEED."""
    vehicle = _start(1, list(assets.vehicle_start))
    face = assets.object_start[0] - params.object_half[0]
    vehicle[0, 0] = face - params.arm_end[0] - params.arm_radius - ARM_GAP
    vehicle[0, 2] += ARM_LIFT
    cube = _start(1, list(assets.object_start))
    thrust = torch.full((1, 4), params.vehicle_mass * params.gravity / 4, dtype=torch.float64)
    ramp = torch.clamp(torch.arange(ARM_APPROACH, dtype=torch.float64) / 100, max=1.0)
    command = torch.zeros(ARM_APPROACH, 1, 4, dtype=torch.float64)
    command[:, 0, 0] = ARM_SPEED * ramp
    mu = torch.tensor([ARM_MU], dtype=torch.float64)
    n = ARM_ENVS  # the same envs as the checks (identical copies), so the same kernels
    with torch.no_grad():
        traj = _push(
            vehicle.expand(n, 13), thrust.expand(n, 4), cube.expand(n, 13),
            command.expand(-1, n, -1), mu.expand(n), sim, assets,
        )  # fmt: skip
    return traj.vehicle[-1, :1], traj.rotor_thrust[-1, :1], traj.object[-1, :1]


def arm_push(sim: SimConfig, assets, smoothing: float = 0.0) -> dict:
    """The vehicle pushing the object with its arm: the gradient of the object's final x + 0.3 y
    with respect to every substep's velocity command, the friction, the object's mass and both
    bodies' initial states, along random directions, against central differences (the
    directions batched as envs)."""
    params = world_params(assets, sim)
    vehicle, thrust, cube = _arm_push_start(sim, assets, params)
    steps = ARM_CHECKED
    generator = torch.Generator().manual_seed(2)
    d_command = torch.randn(DIRECTIONS, steps, 4, generator=generator, dtype=torch.float64) * 0.1
    d_mu = torch.randn(DIRECTIONS, generator=generator, dtype=torch.float64) * 0.1
    d_vehicle = torch.zeros(DIRECTIONS, 13, dtype=torch.float64)
    d_vehicle[:, 7:9] = torch.randn(DIRECTIONS, 2, generator=generator, dtype=torch.float64) * 0.1
    d_mass = torch.randn(DIRECTIONS, generator=generator, dtype=torch.float64) * 0.1  # kg
    d_cube = torch.zeros(DIRECTIONS, 13, dtype=torch.float64)  # position x, y and velocity x, y
    d_cube[:, [0, 1, 7, 8]] = torch.randn(DIRECTIONS, 4, generator=generator, dtype=torch.float64)
    d_cube[:, [0, 1, 7, 8]] *= torch.tensor([1e-3, 1e-3, 0.1, 0.1], dtype=torch.float64)
    signs = torch.cat([torch.zeros(1), torch.ones(DIRECTIONS), -torch.ones(DIRECTIONS)])
    signs = signs.to(torch.float64) * EPS
    index = torch.cat([torch.zeros(1, dtype=torch.long), torch.arange(DIRECTIONS).repeat(2)])
    base = torch.tensor([ARM_SPEED, 0.0, 0.0, 0.0], dtype=torch.float64)
    command = base + (signs[:, None, None] * d_command[index]).transpose(0, 1)
    mu = ARM_MU + signs * d_mu[index]
    vehicle_state = vehicle + signs[:, None] * d_vehicle[index]
    mass = params.object_mass + signs * d_mass[index]
    cube_state = cube + signs[:, None] * d_cube[index]
    n = len(signs)
    checked = (command, mu, vehicle_state, mass, cube_state)
    for x in checked:
        x.requires_grad_(True)

    def push(command, mu, vehicle_state, mass, cube_state):
        thrusts = thrust.expand(n, 4)
        return _push(vehicle_state, thrusts, cube_state, command, mu, sim, assets, smoothing, mass)

    traj = push(*checked)
    objective = traj.object[-1, :, 0] + 0.3 * traj.object[-1, :, 1]
    objective[0].backward()
    fd = (objective[1 : 1 + DIRECTIONS] - objective[1 + DIRECTIONS :]).detach() / (2 * EPS)
    ad = (
        (command.grad[:, 0][None] * d_command).sum((1, 2))
        + mu.grad[0] * d_mu
        + (vehicle_state.grad[0][None] * d_vehicle).sum(1)
        + mass.grad[0] * d_mass
        + (cube_state.grad[0][None] * d_cube).sum(1)
    )
    grads = tuple(x.grad for x in checked)
    # The same gradients again, with another rollout of the same kernels run between the forward
    # and the backward pass: the backward pass above found the last segment in the fields and
    # did not rerun it; this one must rerun it.
    inputs = [x.detach().clone().requires_grad_(True) for x in checked]
    again = push(*inputs)
    with torch.no_grad():
        other = [x.detach() for x in inputs]
        push(other[0] * 0.5, other[1] + 0.1, *other[2:])
    (again.object[-1, 0, 0] + 0.3 * again.object[-1, 0, 1]).backward()
    rerun_diff = max(
        ((a.grad - g).abs().max() / g.abs().max().clamp_min(1e-300)).item()
        for a, g in zip(inputs, grads, strict=True)
    )
    return {
        "base_gradient": torch.cat(
            [g[0].flatten() if g.dim() < 3 else g[:, 0].flatten() for g in grads]
        ).tolist(),
        "rerun_rel_diff": rerun_diff,
        "object_moved": (traj.object[-1, 0, 0] - cube[0, 0]).item(),
        "grad_mu": mu.grad[0].item(),
        "grad_mass": mass.grad[0].item(),
        "grad_command_x_first": command.grad[0, 0, 0].item(),
        "ad": ad.tolist(),
        "fd": fd.tolist(),
        "rel_err_fd": ((ad - fd).abs() / fd.abs().max()).max().item(),
        "finite": all(bool(torch.isfinite(g).all()) for g in grads),
    }


def random_arm_pushes(sim: SimConfig, assets, rollouts: int = RANDOM_PUSHES) -> dict:
    """Gradients of random arm pushes from the checked push's start: per env a random velocity
    command (x 0-0.6 m/s, y and z +- 0.2 m/s, yaw rate +- 1 rad/s) with per-substep jitter, a
    friction in 0.05-0.8, a mass of 0.5-2x the assets', the cube's start moved by up to 5 mm and
    given up to 0.2 m/s; the loss every final position. Counts the rollouts whose gradients are
    all finite and those that left the supported contacts (reported, not raised)."""
    params = world_params(assets, sim)
    vehicle, thrust, cube = _arm_push_start(sim, assets, params)
    generator = torch.Generator().manual_seed(3)
    n, steps = ARM_ENVS, ARM_CHECKED

    def uniform(*shape, lo=-1.0, hi=1.0):
        return lo + (hi - lo) * torch.rand(*shape, generator=generator, dtype=torch.float64)

    finite = unsupported = done = 0
    while done < rollouts:
        scale = torch.tensor([0.3, 0.2, 0.2, 1.0], dtype=torch.float64)
        command = torch.tensor([0.3, 0.0, 0.0, 0.0], dtype=torch.float64) + scale * uniform(n, 4)
        command = command + 0.05 * uniform(steps, n, 4)
        mu = uniform(n, lo=0.05, hi=0.8)
        mass = params.object_mass * uniform(n, lo=0.5, hi=2.0)
        cube_state = cube.expand(n, 13).clone()
        cube_state[:, :2] += 0.005 * uniform(n, 2)
        cube_state[:, 7:9] += 0.2 * uniform(n, 2)
        checked = (command, mu, mass, cube_state)
        for x in checked:
            x.requires_grad_(True)
        traj = _push(
            vehicle.expand(n, 13), thrust.expand(n, 4), cube_state, command, mu, sim, assets,
            mass=mass, on="report",
        )  # fmt: skip
        (traj.object[-1, :, :3].sum() + traj.vehicle[-1, :, :3].sum()).backward()
        ok = torch.ones(n, dtype=torch.bool)
        for x in checked:
            grad = x.grad if x.grad.dim() < 3 else x.grad.transpose(0, 1)
            ok &= torch.isfinite(grad.reshape(n, -1)).all(1)
        finite += int(ok.sum())
        unsupported += int((traj.unsupported > 0).sum())
        done += n
    return {"rollouts": done, "finite": finite, "unsupported": unsupported}


def main() -> None:
    """Both scenarios as one batch of envs (one compilation of the kernels)."""
    sim = SimConfig(precision="f64", cpu_threads=1, substep=SUBSTEP)
    assets = load_assets()
    params = world_params(assets, sim)
    start = list(assets.object_start)
    steps = round(DURATION / SUBSTEP)
    slide = _slide_inputs(steps, start)
    push = _push_inputs(steps, start, params.object_mass)
    k = len(slide[2])
    mass_slide = torch.full((k,), params.object_mass, dtype=torch.float64)
    state = torch.cat([slide[0], push[0]]).requires_grad_(True)
    force = torch.cat([slide[1], push[1]], 1).requires_grad_(True)
    mu = torch.cat([slide[2], push[2]]).requires_grad_(True)
    mass = torch.cat([mass_slide, push[3]]).requires_grad_(True)
    traj = rollout_cube(state, force, mu, mass, sim=sim)
    distance = traj[-1, :, 0] - traj[0, :, 0]
    pushed = traj[-1, k, 0] + 0.3 * traj[-1, k, 1]
    (distance[: len(SLIDE_MU)].sum() + pushed).backward()
    grads = (state.grad[k:], force.grad[:, k:], mu.grad[k:], mass.grad[k:])
    out = {
        "substep": SUBSTEP,
        "substeps": steps,
        "slide": _slide_report(traj[:, :k], mu.grad[:k], params.gravity),
        "push": _push_report(traj[:, k:], grads, steps),
    }
    flight_sim = SimConfig(precision="f64", cpu_threads=1)
    hover = world_params(assets, flight_sim)
    hover_thrust = hover.vehicle_mass * hover.gravity / 4
    out["flight_velocity"] = flight(flight_sim, hover_thrust, "velocity")
    out["flight_thrust"] = flight(flight_sim, hover_thrust, "thrust")
    print(json.dumps(out))


if __name__ == "__main__":
    if sys.argv[1:] == ["--arm-push-f32"]:  # the same push's gradients in float32
        print(json.dumps({"arm_push": arm_push(SimConfig(cpu_threads=1), load_assets())}))
    elif sys.argv[1:] == ["--arm-push"]:
        arm_sim = SimConfig(precision="f64", cpu_threads=1)
        assets = load_assets()
        out = {"arm_push": arm_push(arm_sim, assets)}
        out["arm_push_smoothed"] = arm_push(arm_sim, assets, smoothing=SMOOTHING)
        out["random_arm_pushes"] = random_arm_pushes(arm_sim, assets)
        print(json.dumps(out))
    else:
        main()
