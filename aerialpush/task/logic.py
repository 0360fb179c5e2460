"""`TaskKernels`: the push task's per-step logic (reward terms, goal completion, terminations, the
observation vector) run by the kernels of kernels/task_logic.py on a simulator's exported state,
and the task's names (`REWARD_TERMS`, `END_CAUSES`, `STATE_DIM`), defined once there.

tests/task/test_logic.py checks the kernels against a torch reference
(tests/task/reference_task.py) over rollouts. Goal draws stay in torch (aerialpush/task/goals.py):
they come from per-env random streams.
"""

from __future__ import annotations

import torch

from aerialpush.config import EnvConfig
from aerialpush.kernels import task_logic
from aerialpush.kernels.task_logic import (
    COUNTERS,
    END_CAUSES,
    REWARD_TERMS,
    STATE_DIM,
    TaskParams,
)

__all__ = ["COUNTERS", "END_CAUSES", "REWARD_TERMS", "STATE_DIM", "TaskKernels", "task_params"]


def task_params(config: EnvConfig, manipulator_origin, table_top_z: float) -> TaskParams:
    """The constants of `config`'s task, for the kernels."""
    reward = config.reward
    return TaskParams(
        manipulator_origin=tuple(float(v) for v in manipulator_origin),
        approach_xy_gain=reward.approach_xy_gain,
        approach_xy_threshold=reward.approach_xy_threshold,
        tilt_gain=reward.tilt_gain,
        approach_z_gain=reward.approach_z_gain,
        approach_z_threshold=reward.approach_z_threshold,
        progress_gain=reward.progress_gain,
        completion_gain=reward.completion_gain,
        completion_radius=config.completion_radius,
        contact_limit=round(config.contact_timeout / config.control_dt),
        off_table_limit=round(config.object_off_table_timeout / config.control_dt),
        max_distance=config.max_distance,
        table_centre=(0.0, 0.0, float(table_top_z)),
        table_contact_ends=not config.eval_mode,
        episode_steps=config.episode_steps,
    )


class TaskKernels:
    """Launches the task kernels for `num_envs` envs; every tensor is on `device`, contiguous."""

    def __init__(self, num_envs: int, params: TaskParams, device: torch.device):
        self.params = params
        self.num_envs = num_envs
        self.device = device
        n = num_envs
        self._terms = torch.zeros(n, task_logic.NUM_TERMS, device=device)
        self._object_xy = torch.zeros(n, 2, device=device)
        self._goal_done = torch.zeros(n, dtype=torch.int32, device=device)
        self._cause = torch.zeros(n, dtype=torch.int32, device=device)

    def rewards_and_endings(
        self,
        state: torch.Tensor,
        touch: torch.Tensor,
        goal_xy: torch.Tensor,
        prev_object_xy: torch.Tensor,
        live: torch.Tensor,
        counters: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """After an advance: state [N, 2, 13] (Simulator.raw_state()), touch [N, 5] int32, goal_xy
        and prev_object_xy [N, 2] float32, live [N] bool (not resetting this step), counters
        [N, 3] int32 (COUNTERS, updated in place). Returns the reward terms [N, 4]
        float32 (0 where not live), the object's xy [N, 2] float32, goal_done [N] bool and the
        end cause [N] int64 (index into END_CAUSES, time limit included). The returned
        tensors are this object's buffers: read them before the next call."""
        non_finite = (~torch.isfinite(state).flatten(1).all(-1)).to(torch.int32)
        task_logic.rewards_and_endings(
            state,
            touch,
            non_finite,
            goal_xy,
            prev_object_xy,
            live.to(torch.int32),
            counters,
            self._terms,
            self._object_xy,
            self._goal_done,
            self._cause,
            self.params,
        )
        return self._terms, self._object_xy, self._goal_done.bool(), self._cause.long()

    def observation(
        self,
        state: torch.Tensor,
        goal_xy: torch.Tensor,
        goal_z: float | torch.Tensor,
        prev_object_xy: torch.Tensor,
        first: torch.Tensor,
    ) -> torch.Tensor:
        """The state vector [N, 16] float32 (a new tensor) against the goals (goal_xy [N, 2], at
        height goal_z m: one for every env or [N]); delta d_og is 0 where first [N] bool."""
        out = torch.empty(self.num_envs, STATE_DIM, device=self.device)
        height = torch.as_tensor(goal_z, dtype=torch.float32, device=self.device)
        height = height.expand(self.num_envs).contiguous()
        task_logic.observation(
            state, goal_xy, height, prev_object_xy, first.to(torch.int32), out, self.params
        )
        return out
