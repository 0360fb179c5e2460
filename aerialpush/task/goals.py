"""`GoalSampler`: the push task's goals on the table top (docs/spec.md section 7), the alternating
pair or random draws from per-env streams."""

from __future__ import annotations

import torch

from aerialpush.config import EnvConfig
from aerialpush.random_streams import RandomStreams


class GoalSampler:
    """Goals on the table top: the alternating pair, or uniform draws that keep their distance.

    Random goals come from one stream per env (`RandomStreams`), so an env's goal sequence depends
    on its own episode only, not on the other envs of its batch."""

    def __init__(
        self,
        config: EnvConfig,
        table_top_size: tuple[float, float],
        goal_z: float,
        device,
        streams: RandomStreams,
    ):
        self.config = config
        self.device = device
        self.goal_z = goal_z
        self.streams = streams
        margin = config.random_goal_edge_margin
        self.half_range = torch.tensor(
            [table_top_size[0] / 2 - margin, table_top_size[1] / 2 - margin]
        )

    def first(self, object_xy: torch.Tensor, envs: torch.Tensor | None = None) -> torch.Tensor:
        """Goals [n, 2] for new episodes of the envs `envs` (bool mask [N] or n indices; None:
        all): the far end (alternating) or a draw (random)."""
        if self.config.task == "alternating":
            x = self.config.alternating_goal_x
            far = torch.where(object_xy[:, 0] < 0, torch.full_like(object_xy[:, 0], x), -x)
            return torch.stack([far, torch.zeros_like(far)], -1)
        return self._draw(object_xy, object_xy, envs)

    def next(
        self, previous: torch.Tensor, object_xy: torch.Tensor, envs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Goals [n, 2] after the envs `envs` (as in `first`) completed `previous` [n, 2]."""
        if self.config.task == "alternating":
            return torch.stack([-previous[:, 0], previous[:, 1]], -1)
        return self._draw(previous, object_xy, envs)

    def _draw(
        self, previous: torch.Tensor, object_xy: torch.Tensor, envs: torch.Tensor | None
    ) -> torch.Tensor:
        """Rejection sampling, each env from its own stream until its candidate keeps its
        distance from the previous goal and the object."""
        n = previous.shape[0]
        if envs is None:
            index = torch.arange(self.streams.num_envs)
        else:
            envs = torch.as_tensor(envs).cpu()
            index = envs.nonzero().flatten() if envs.dtype == torch.bool else envs.long()
        if index.shape[0] != n:
            raise ValueError(f"{n} goals to draw for {index.shape[0]} envs")
        out = torch.zeros(n, 2)
        todo = torch.ones(n, dtype=torch.bool)
        prev = previous.detach().cpu().float()
        obj = object_xy.detach().cpu().float()
        sep = self.config.random_goal_min_separation
        while todo.any():
            rows = todo.nonzero().flatten()
            draw = self.streams.uniform((2,), index[rows]).cpu()
            cand = (draw * 2 - 1) * self.half_range
            ok = ((cand - prev[rows]).norm(dim=-1) >= sep) & (
                (cand - obj[rows]).norm(dim=-1) >= sep
            )
            out[rows[ok]] = cand[ok]
            todo[rows[ok]] = False
        return out.to(device=self.device, dtype=previous.dtype)

    def with_height(self, goal_xy: torch.Tensor) -> torch.Tensor:
        return torch.cat([goal_xy, torch.full_like(goal_xy[:, :1], self.goal_z)], -1)
