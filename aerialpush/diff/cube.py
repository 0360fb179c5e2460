"""`rollout_cube`: the object alone on the table, simulated with gradients (torch autograd).

It runs on the push's kernels with the vehicle left out (`kernels.diff.push.PushRollout` with
`simulate_vehicle=False`: the vehicle is carried along unchanged and takes part in no contact),
so the cube has the push's physics, contact solver and adjoint, in checkpointed segments
(aerialpush/diff/segments.py). `loss.backward()` gives the gradients with respect to the initial
state, the per-substep external force, the friction and the mass. The physics is that of
`Simulator` for the object; a forward `Simulator` run with the vehicle far from the object
gives the same trajectory.
"""

from __future__ import annotations

import torch

from aerialpush.config import SimConfig
from aerialpush.diff.inputs import check_mass_and_friction, check_tensor
from aerialpush.diff.push import DEFAULT_SEGMENT, MODES, push_rollout_kernels, run_rollout
from aerialpush.kernels.constants import STATE_WIDTH
from aerialpush.kernels.diff import push as kp
from aerialpush.sim.assets import SceneAssets
from aerialpush.sim.body_views import BodyView
from aerialpush.sim.runtime import torch_dtype


def cube_rollout_kernels(
    num_envs: int,
    segment: int = DEFAULT_SEGMENT,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
) -> kp.PushRollout:
    """The (cached) kernels and fields for `num_envs` cubes and segments of `segment` substeps:
    the push's, without the vehicle."""
    return push_rollout_kernels(num_envs, segment, sim, assets, simulate_vehicle=False)


def rollout_cube(
    initial_state: torch.Tensor,
    object_force: torch.Tensor,
    friction: torch.Tensor,
    object_mass: torch.Tensor | None = None,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
    segment: int = DEFAULT_SEGMENT,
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
            call, see `runtime.init_taichi`); assets: the scene; segment: substeps per
            checkpointed segment (as `rollout_push`).

    Returns:
        [S + 1, N, 13] the states at t = 0 (normalised) .. S, in the layout of the input,
        connected to autograd. The vehicle is absent; the object must stay on the table top
        (a ValueError says which envs met another contact: the floor, a wall, an edge on the
        table, or tipping over its edge).
    """
    sim = sim or SimConfig()
    dtype = torch_dtype(sim.precision)
    if not isinstance(initial_state, torch.Tensor) or initial_state.dim() != 2:
        raise ValueError(f"initial_state must be a tensor of shape [N, {STATE_WIDTH}]")
    n = initial_state.shape[0]
    if (
        not isinstance(object_force, torch.Tensor)
        or object_force.dim() != 3
        or not object_force.shape[0]
    ):
        raise ValueError(f"object_force must be a tensor of shape [S, {n}, 3] with S >= 1")
    if isinstance(segment, bool) or not isinstance(segment, int) or segment < 1:
        raise ValueError(f"segment must be an integer >= 1, got {segment!r}")
    steps = object_force.shape[0]
    kernels = cube_rollout_kernels(n, segment, sim, assets)
    if object_mass is None:
        object_mass = torch.full((n,), kernels.p.object_mass, dtype=dtype)
    for name, x, shape in (
        ("initial_state", initial_state, (n, STATE_WIDTH)),
        ("object_force", object_force, (steps, n, 3)),
        ("friction", friction, (n,)),
        ("object_mass", object_mass, (n,)),
    ):
        check_tensor(name, x, shape)
    check_mass_and_friction(object_mass, friction)
    parked = torch.zeros(n, STATE_WIDTH, dtype=dtype)  # the vehicle: not simulated, no contact
    BodyView.of(parked).quat[:, 0] = 1.0
    states, _ = run_rollout(
        kernels, parked, torch.zeros(n, 4, dtype=dtype), initial_state, torch.zeros(steps, n, 4),
        friction, object_mass, object_force, MODES["velocity"], "raise", dtype,
    )  # fmt: skip
    first, end = kp.STATE_COLUMNS["object"]
    return states[..., first:end]
