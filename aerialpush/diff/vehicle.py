"""`rollout_vehicle`: the vehicle in free flight, simulated with gradients (torch autograd).

The forward pass runs `kernels.diff.vehicle.VehicleRollout` substep by substep through the forward
simulator's controller, motor and rigid-body laws and keeps every state; `loss.backward()` runs
Taichi's reverse-mode kernels from the last substep to the first and gives the gradients with
respect to the initial state, the initial rotor thrusts and every substep's command.
"""

from __future__ import annotations

import torch

from aerialpush.config import SimConfig
from aerialpush.diff.field_version import bump_version
from aerialpush.kernels import constants as kc
from aerialpush.kernels.diff.vehicle import VehicleRollout
from aerialpush.sim.assets import SceneAssets, load_assets, world_params
from aerialpush.sim.body_views import with_unit_quaternion
from aerialpush.sim.runtime import init_taichi, torch_dtype

MODES = {"action": kc.MODE_ACTION, "velocity": kc.MODE_VELOCITY, "thrust": kc.MODE_THRUST}
_rollouts: dict[tuple, VehicleRollout] = {}  # compiled per (N, S, params): fields have fixed shapes


def vehicle_rollout_kernels(
    num_envs: int,
    num_substeps: int,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> VehicleRollout:
    """The (cached) kernels and fields for `num_envs` envs over `num_substeps` substeps."""
    sim = sim or SimConfig()
    init_taichi(sim.arch, sim.cpu_threads, sim.precision, sim.optimize_kernels)
    params = world_params(assets or load_assets(), sim)
    key = (num_envs, num_substeps, params)
    if key not in _rollouts:
        _rollouts[key] = VehicleRollout(num_envs, num_substeps, params)
    return _rollouts[key]


class _VehicleRolloutFunction(torch.autograd.Function):
    """(state [N, 13], thrust [N, 4], command [S, N, 4]) -> (states [S + 1, N, 13],
    thrusts [S + 1, N, 4])."""

    @staticmethod
    def forward(ctx, state, thrust, command, mode: int, kernels: VehicleRollout):
        kernels.load(*(x.detach().contiguous() for x in (state, thrust, command)))
        for t in range(kernels.num_substeps):
            kernels.clearance(t)
            kernels.substep(t, mode)
        kernels.clearance(kernels.num_substeps)
        touching = kernels.touching.to_torch()
        if bool((touching > 0).any()):
            envs = torch.nonzero(touching).flatten().tolist()
            raise ValueError(
                f"envs {envs}: the vehicle came within contact range of the table or the room; "
                "the free-flight rollout has no contacts"
            )
        n, s = kernels.num_envs, kernels.num_substeps
        states = torch.empty(s + 1, n, kc.STATE_WIDTH, dtype=state.dtype)
        thrusts = torch.empty(s + 1, n, 4, dtype=state.dtype)
        kernels.trajectory(states, thrusts, 0)
        ctx.kernels, ctx.version, ctx.mode = kernels, bump_version(kernels), mode
        return states, thrusts

    @staticmethod
    def backward(ctx, grad_states, grad_thrusts):
        kernels: VehicleRollout = ctx.kernels
        if kernels.version != ctx.version:
            raise RuntimeError(
                "a later vehicle rollout of the same shape overwrote this one's states: call "
                "backward before the next rollout of the same (num_envs, num_substeps)"
            )
        kernels.seed(grad_states.contiguous(), grad_thrusts.contiguous())
        for t in reversed(range(kernels.num_substeps)):
            kernels.substep.grad(t, ctx.mode)
        n, s, dtype = kernels.num_envs, kernels.num_substeps, grad_states.dtype
        states = torch.empty(s + 1, n, kc.STATE_WIDTH, dtype=dtype)
        thrusts = torch.empty(s + 1, n, 4, dtype=dtype)
        kernels.trajectory(states, thrusts, 1)
        command = torch.empty(s, n, 4, dtype=dtype)
        kernels.command_grads(command)
        return states[0], thrusts[0], command, None, None


def rollout_vehicle(
    initial_state: torch.Tensor,
    rotor_thrust: torch.Tensor,
    command: torch.Tensor,
    mode: str = "velocity",
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Simulate N vehicles in free flight for S substeps; differentiable in every input.

    Args:
        initial_state: [N, 13] the vehicle's position (m), quaternion (w, x, y, z; normalised
            here), velocity (m/s) and angular velocity (rad/s), in W.
        rotor_thrust: [N, 4] the rotors' thrusts at t = 0 (N).
        command: [S, N, 4] per substep, as `Simulator.command_*` per `mode`: "velocity" (yaw-frame
            velocity m/s and yaw rate rad/s), "thrust" (rotor thrust set points, N) or "action"
            (the paper's action in [-1, 1]^4).
        sim, assets: as `rollout_cube`.

    Returns:
        ([S + 1, N, 13] states, [S + 1, N, 4] rotor thrusts), connected to autograd. No contacts:
        a ValueError names the envs whose vehicle came within contact range of the table or room.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {sorted(MODES)}, got {mode!r}")
    sim = sim or SimConfig()
    dtype = torch_dtype(sim.precision)
    if initial_state.dim() != 2 or initial_state.shape[1] != kc.STATE_WIDTH:
        raise ValueError(
            f"initial_state must be [N, {kc.STATE_WIDTH}], got {list(initial_state.shape)}"
        )
    n = initial_state.shape[0]
    if rotor_thrust.shape != (n, 4):
        raise ValueError(f"rotor_thrust must be [{n}, 4], got {list(rotor_thrust.shape)}")
    if command.dim() != 3 or command.shape[1:] != (n, 4) or command.shape[0] < 1:
        raise ValueError(f"command must be [S, {n}, 4], got {list(command.shape)}")
    kernels = vehicle_rollout_kernels(n, command.shape[0], sim, assets)
    state = with_unit_quaternion(initial_state.to(dtype))
    return _VehicleRolloutFunction.apply(
        state, rotor_thrust.to(dtype), command.to(dtype), MODES[mode], kernels
    )
