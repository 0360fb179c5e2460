"""The push that `aerialpush identify --simulate` performs: where the vehicle starts and the
velocity commands it flies, from the task's start of the cube."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from aerialpush.sim.body_views import STATE_WIDTH, BodyView


@dataclass(frozen=True)
class PushProfile:
    """A straight push along +x_W through the arm, then a retreat while the cube slides to rest.

    The vehicle starts level and at rest, its arm's tip `gap` behind the cube's -x face and `lift`
    above the task's start height, with the rotors at hover thrust. Its velocity set point (x_W,
    the yaw frame at yaw 0) ramps linearly from 0 to `push_speed` over `ramp`, holds until
    `push_end`, then is -`retreat_speed` with a climb of `retreat_climb` until `duration` (the
    vehicle sinks a few cm under the push's load; climbing keeps its feet off the table top while
    it backs over the table's edge); otherwise v_y, v_z and the yaw rate are 0.
    """

    gap: float = 0.02  # m, arm tip to the cube's face at t = 0
    lift: float = 0.03  # m, above the task's start height of the vehicle
    push_speed: float = 0.4  # m/s
    ramp: float = 0.5  # s, from 0 to push_speed
    push_end: float = 1.5  # s
    retreat_speed: float = 0.3  # m/s
    retreat_climb: float = 0.2  # m/s, v_z while retreating
    duration: float = 2.5  # s
    sample_interval: float = 0.01  # s, between the observation's samples

    def __post_init__(self):
        for name in ("push_speed", "ramp", "push_end", "duration", "sample_interval"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PushProfile.{name} must be > 0, got {getattr(self, name)}")
        if not self.ramp <= self.push_end < self.duration:
            raise ValueError("PushProfile needs ramp <= push_end < duration")
        if self.gap < 0 or self.retreat_speed < 0:
            raise ValueError("PushProfile.gap and retreat_speed must be >= 0")

    def command_at(self, time: torch.Tensor) -> torch.Tensor:
        """[T] s -> [T, 4] velocity commands (v_x, v_y, v_z m/s in the yaw frame, yaw rate rad/s)."""
        vx = torch.where(
            time < self.push_end,
            self.push_speed * torch.clamp(time / self.ramp, max=1.0),
            torch.full_like(time, -self.retreat_speed),
        )
        zero = torch.zeros_like(vx)
        vz = torch.where(time < self.push_end, zero, zero + self.retreat_climb)
        return torch.stack([vx, zero, vz, zero], 1)

    def sample_times(self) -> torch.Tensor:
        """[T] s, 0 .. duration every sample_interval."""
        count = round(self.duration / self.sample_interval) + 1
        return torch.arange(count, dtype=torch.float64) * self.sample_interval

    def vehicle_start(self, params, cube_xy: torch.Tensor, start_z: float):
        """[N, 13] the vehicle's state at t = 0 behind cubes at [N, 2] cube_xy (m, W); params:
        the world's parameters (`Simulator.params`: arm_end, arm_radius, object_half)."""
        tip = params.arm_end[0] + params.arm_radius
        state = torch.zeros(cube_xy.shape[0], STATE_WIDTH, dtype=cube_xy.dtype)
        vehicle = BodyView.of(state)
        vehicle.pos[:, 0] = cube_xy[:, 0] - params.object_half[0] - tip - self.gap
        vehicle.pos[:, 1] = cube_xy[:, 1]
        vehicle.pos[:, 2] = start_z + self.lift
        vehicle.quat[:, 0] = 1.0
        return state
