"""`rollout_cube`: the object alone on the table, simulated with gradients (torch autograd).

The forward pass runs `kernels.diff_cube.CubeRollout` substep by substep and keeps every state;
`loss.backward()` runs Taichi's reverse-mode kernels from the last substep to the first and hands
torch the gradients with respect to the initial state, the per-substep external force, the
friction and the mass. The physics is that of `Simulator` for the object (see the kernel module);
a forward `Simulator` run with the vehicle far from the object gives the same trajectory.
"""

from __future__ import annotations

import torch

from aerialpush.assets_io import SceneAssets, load_assets, world_params
from aerialpush.config import SimConfig
from aerialpush.diff.field_version import bump_version
from aerialpush.kernels.constants import STATE_WIDTH
from aerialpush.kernels.diff_cube import CubeRollout
from aerialpush.runtime import init_taichi, torch_dtype

_rollouts: dict[tuple, CubeRollout] = {}  # compiled per (N, S, params): fields have fixed shapes


def cube_rollout_kernels(
    num_envs: int,
    num_substeps: int,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> CubeRollout:
    """The (cached) kernels and fields for `num_envs` envs over `num_substeps` substeps."""
    sim = sim or SimConfig()
    init_taichi(sim.arch, sim.cpu_threads, sim.precision, sim.optimize_kernels)
    params = world_params(assets or load_assets(), sim)
    key = (num_envs, num_substeps, params)
    if key not in _rollouts:
        _rollouts[key] = CubeRollout(num_envs, num_substeps, params)
    return _rollouts[key]


class _CubeRolloutFunction(torch.autograd.Function):
    """(state [N, 13], force [S, N, 3], mu [N], mass [N]) -> trajectory [S + 1, N, 13]."""

    @staticmethod
    def forward(ctx, state, force, mu, mass, kernels: CubeRollout):
        inputs = (x.detach().contiguous() for x in (state, force, mu, mass))
        kernels.load(*inputs)
        for t in range(kernels.num_substeps):
            kernels.classify(t)
            kernels.substep(t)
        unsupported = kernels.unsupported.to_torch()
        if bool((unsupported > 0).any()):
            envs = torch.nonzero(unsupported).flatten().tolist()
            raise ValueError(
                f"envs {envs}: the object's contact left the supported kinds (a face on the "
                "table top, inside its edges): edge contact, tipping or the table's edge"
            )
        out = torch.empty(
            kernels.num_substeps + 1, kernels.num_envs, STATE_WIDTH, dtype=state.dtype
        )
        kernels.trajectory(out, 0)
        ctx.kernels = kernels
        ctx.version = bump_version(kernels)
        return out

    @staticmethod
    def backward(ctx, grad_out):
        kernels: CubeRollout = ctx.kernels
        if kernels.version != ctx.version:
            raise RuntimeError(
                "a later cube rollout of the same shape overwrote this one's states: call "
                "backward before the next rollout of the same (num_envs, num_substeps)"
            )
        dtype = grad_out.dtype
        kernels.seed(grad_out.contiguous())
        for t in reversed(range(kernels.num_substeps)):
            kernels.substep.grad(t)
        n, s = kernels.num_envs, kernels.num_substeps
        states = torch.empty(s + 1, n, STATE_WIDTH, dtype=dtype)
        kernels.trajectory(states, 1)
        force = torch.empty(s, n, 3, dtype=dtype)
        mu = torch.empty(n, dtype=dtype)
        mass = torch.empty(n, dtype=dtype)
        kernels.parameter_grads(force, mu, mass)
        return states[0], force, mu, mass, None


def rollout_cube(
    initial_state: torch.Tensor,
    object_force: torch.Tensor,
    friction: torch.Tensor,
    object_mass: torch.Tensor | None = None,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> torch.Tensor:
    """Simulate N cubes on the table for S substeps; differentiable in every input.

    Args:
        initial_state: [N, 13] the object's position (m), quaternion (w, x, y, z; normalised
            here), velocity (m/s) and angular velocity (rad/s), in W.
        object_force: [S, N, 3] external force (N, W) at the object's centre during each substep;
            S is the number of substeps.
        friction: [N] object-table Coulomb mu.
        object_mass: [N] kg (the inertia scales with it); default the assets' mass.
        sim: substep, solver and precision (the process's Taichi precision is fixed by the first
            call, see `runtime.init_taichi`); assets: the scene.

    Returns:
        [S + 1, N, 13] the states at t = 0 (normalised) .. S, in the layout of the input,
        connected to autograd. The vehicle is absent; the object must stay on the table top
        (a ValueError says which envs left the supported contact).
    """
    sim = sim or SimConfig()
    dtype = torch_dtype(sim.precision)
    if initial_state.dim() != 2 or initial_state.shape[1] != STATE_WIDTH:
        raise ValueError(
            f"initial_state must be [N, {STATE_WIDTH}], got {list(initial_state.shape)}"
        )
    n = initial_state.shape[0]
    if object_force.dim() != 3 or object_force.shape[1:] != (n, 3) or object_force.shape[0] < 1:
        raise ValueError(f"object_force must be [S, {n}, 3], got {list(object_force.shape)}")
    if friction.shape != (n,):
        raise ValueError(f"friction must be [{n}], got {list(friction.shape)}")
    assets = assets or load_assets()
    kernels = cube_rollout_kernels(n, object_force.shape[0], sim, assets)
    if object_mass is None:
        object_mass = torch.full((n,), kernels.p.object_mass, dtype=dtype)
    if object_mass.shape != (n,):
        raise ValueError(f"object_mass must be [{n}], got {list(object_mass.shape)}")
    state = initial_state.to(dtype)
    quat = state[:, 3:7] / state[:, 3:7].norm(dim=1, keepdim=True)
    state = torch.cat([state[:, :3], quat, state[:, 7:]], 1)
    return _CubeRolloutFunction.apply(
        state, object_force.to(dtype), friction.to(dtype), object_mass.to(dtype), kernels
    )
