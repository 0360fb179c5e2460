"""`rollout_push`: the vehicle pushing the object with its arm, simulated with gradients.

The forward pass runs `kernels.diff.push.PushRollout` segment by segment through the forward
simulator's controller, motor, contact and rigid-body laws; `loss.backward()` reruns each segment
but the last and runs Taichi's reverse-mode kernels through it (aerialpush/diff/segments.py) and
gives the gradients with respect to the initial states, the initial rotor thrusts, every
substep's command and external force, the friction and the object's mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from aerialpush.config import SimConfig
from aerialpush.diff.inputs import check_mass_and_friction, check_tensor
from aerialpush.diff.segments import SegmentedRollout
from aerialpush.kernels import constants as kc
from aerialpush.kernels.diff import push as kp
from aerialpush.sim.assets import SceneAssets, load_assets, world_params
from aerialpush.sim.body_views import with_unit_quaternion
from aerialpush.sim.runtime import init_taichi, torch_dtype

MODES = {"action": kc.MODE_ACTION, "velocity": kc.MODE_VELOCITY, "thrust": kc.MODE_THRUST}
# substeps per checkpointed segment (1 s at the default 5 ms substep; for 256 envs its fields
# and their adjoints take ~130 MB): the backward pass reruns every segment but the last
DEFAULT_SEGMENT = 200
# on the CPU, up to this many envs run on one thread (kp.PushRollout's `serial`): the thread
# pool's dispatch (~70 us per launch measured on 2 cores) costs more than their work
SERIAL_ENVS = 16
_kernels: dict[tuple, kp.PushRollout] = {}  # compiled per (N, K, params, bodies simulated)


@dataclass(frozen=True)
class PushTrajectory:
    """A differentiable rollout's states at t = 0 .. S (tensors [S + 1, N, ...], W frame)."""

    vehicle: torch.Tensor  # [S + 1, N, 13] position m, quaternion (w, x, y, z), velocity m/s, rad/s
    rotor_thrust: torch.Tensor  # [S + 1, N, 4] N
    object: torch.Tensor  # [S + 1, N, 13]
    unsupported: torch.Tensor  # [N] int64, substeps with a contact the rollout does not simulate


def push_rollout_kernels(
    num_envs: int,
    segment: int = DEFAULT_SEGMENT,
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
    simulate_vehicle: bool = True,
    simulate_object: bool = True,
    smoothing: float = 0.0,
) -> kp.PushRollout:
    """The (cached) kernels and fields for `num_envs` envs and segments of `segment` substeps
    (`smoothing`: the contact laws' temperature, see `rollout_push`)."""
    sim = sim or SimConfig()
    init_taichi(sim.arch, sim.cpu_threads, sim.precision, sim.optimize_kernels)
    params = world_params(assets or load_assets(), sim)
    key = (num_envs, segment, params, simulate_vehicle, simulate_object, float(smoothing))
    if key not in _kernels:
        serial = sim.arch == "cpu" and (sim.cpu_threads == 1 or num_envs <= SERIAL_ENVS)
        _kernels[key] = kp.PushRollout(
            num_envs, segment, params, simulate_vehicle, simulate_object, float(smoothing), serial
        )
    return _kernels[key]


def _raise_unsupported(unsupported: torch.Tensor) -> None:
    envs = torch.nonzero(unsupported).flatten().tolist()
    raise ValueError(
        f"envs {envs}: a contact outside what the differentiable rollout simulates (only the "
        "object on the table top and the arm on the object are; the cage, the feet, the floor "
        "and walls, an edge of the object on the table, or the arm inside the object)"
    )


def rollout_push(
    vehicle_state: torch.Tensor,
    rotor_thrust: torch.Tensor,
    object_state: torch.Tensor,
    command: torch.Tensor,
    friction: torch.Tensor,
    object_mass: torch.Tensor | None = None,
    object_force: torch.Tensor | None = None,
    mode: str = "velocity",
    sim: SimConfig | None = None,
    assets: SceneAssets | None = None,
    segment: int = DEFAULT_SEGMENT,
    on_unsupported: str = "raise",
    smoothing: float = 0.0,
) -> PushTrajectory:
    """Simulate N envs of the vehicle, its arm and the object for S substeps, with gradients.

    Args:
        vehicle_state, object_state: [N, 13] position (m), quaternion (w, x, y, z; normalised
            here), velocity (m/s) and angular velocity (rad/s), in W.
        rotor_thrust: [N, 4] N, the rotors' thrusts at t = 0 (motor lag state).
        command: [S, N, 4] the vehicle's command at each substep, per `mode` as
            `Simulator.command_*`: "velocity" (v_x, v_y, v_z in the yaw frame m/s, yaw rate rad/s),
            "action" (the paper's action in [-1, 1]^4) or "thrust" (rotor thrusts N).
        friction: [N] object-table Coulomb mu.
        object_mass: [N] kg (the inertia scales with it); default the assets' mass.
        object_force: [S, N, 3] external force on the object (N, W, at its centre); default 0.
        sim: substep, solver and precision (the process's Taichi precision is fixed by its first
            call, see `runtime.init_taichi`); assets: the scene; segment: substeps per
            checkpointed segment (memory and compilation are per segment length, not per S).
        on_unsupported: "raise" (a ValueError, see below) or "report" (the trajectory's
            `unsupported` counts say which envs met such a contact; their states and gradients
            are then those of a rollout that ignored it).
        smoothing: a temperature tau >= 0 on the contact laws (0, the default: the forward
            simulator's laws). Above 0 the normal impulse clamp becomes a softplus and the
            Coulomb disc's projection a rounded one (`kernels.diff.solver.ManifoldRows`): the
            trajectory then differs from the simulator's, and its derivative has no jumps at
            stick/slip and impulse onset.

    Returns:
        A `PushTrajectory` connected to autograd: `loss.backward()` gives the gradients with
        respect to every input tensor. Only the object-table and arm-object contacts are
        simulated; a ValueError names the envs whose rollout met any other contact (the cage,
        the feet, the table under the arm, the floor and walls) or an unsupported contact kind.
    """
    sim = sim or SimConfig()
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if not (isinstance(smoothing, int | float) and 0.0 <= smoothing < float("inf")):
        raise ValueError(f"smoothing must be a finite number >= 0, got {smoothing!r}")
    if on_unsupported not in ("raise", "report"):
        raise ValueError(f"on_unsupported must be 'raise' or 'report', got {on_unsupported!r}")
    if isinstance(segment, bool) or not isinstance(segment, int) or segment < 1:
        raise ValueError(f"segment must be an integer >= 1, got {segment!r}")
    if not isinstance(vehicle_state, torch.Tensor) or vehicle_state.dim() != 2:
        raise ValueError("vehicle_state must be a tensor of shape [N, 13]")
    n = vehicle_state.shape[0]
    if not isinstance(command, torch.Tensor) or command.dim() != 3 or command.shape[0] < 1:
        raise ValueError("command must be a tensor of shape [S, N, 4] with S >= 1")
    s = command.shape[0]
    dtype = torch_dtype(sim.precision)
    kernels = push_rollout_kernels(n, segment, sim, assets, smoothing=float(smoothing))
    if object_mass is None:
        object_mass = torch.full((n,), kernels.p.object_mass, dtype=dtype)
    if object_force is None:
        object_force = torch.zeros(s, n, 3, dtype=dtype)
    for name, x, shape in (
        ("vehicle_state", vehicle_state, (n, kc.STATE_WIDTH)),
        ("rotor_thrust", rotor_thrust, (n, 4)),
        ("object_state", object_state, (n, kc.STATE_WIDTH)),
        ("command", command, (s, n, 4)),
        ("friction", friction, (n,)),
        ("object_mass", object_mass, (n,)),
        ("object_force", object_force, (s, n, 3)),
    ):
        check_tensor(name, x, shape)
    check_mass_and_friction(object_mass, friction)
    states, counts = run_rollout(
        kernels, vehicle_state, rotor_thrust, object_state, command, friction, object_mass,
        object_force, MODES[mode], on_unsupported, dtype,
    )  # fmt: skip
    return PushTrajectory(
        **{name: states[..., first:end] for name, (first, end) in kp.STATE_COLUMNS.items()},
        unsupported=counts,
    )


def run_rollout(
    kernels: kp.PushRollout,
    vehicle_state: torch.Tensor,
    rotor_thrust: torch.Tensor,
    object_state: torch.Tensor,
    command: torch.Tensor,
    friction: torch.Tensor,
    object_mass: torch.Tensor,
    object_force: torch.Tensor,
    mode: int,
    on_unsupported: str,
    dtype: torch.dtype,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The checkpointed rollout of checked inputs (shapes as `rollout_push`'s, `mode` a
    kernels.constants MODE_*, `dtype` the kernels' precision): (packed states
    [S + 1, N, kp.STATE_SIZE] connected to autograd, the per-env unsupported counts [N])."""
    n = vehicle_state.shape[0]
    state = torch.cat(
        [
            with_unit_quaternion(vehicle_state.to(dtype)),
            rotor_thrust.to(dtype),
            with_unit_quaternion(object_state.to(dtype)),
        ],
        1,
    )
    inputs = torch.cat([command.to(dtype), object_force.to(dtype)], 2)
    params = torch.stack([friction.to(dtype), object_mass.to(dtype)], 1)
    counts = torch.zeros(n, dtype=torch.int64)

    def handle(unsupported: torch.Tensor) -> None:
        counts.copy_(unsupported)
        if on_unsupported == "raise":
            _raise_unsupported(unsupported)

    states = SegmentedRollout.apply(state, inputs, params, kernels, mode, handle)
    return states, counts
