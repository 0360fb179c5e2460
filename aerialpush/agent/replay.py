"""Uniform replay of fixed-length sequences, stored per env in a ring buffer (torch tensors on
the CPU, or on the learner's device: then a batch never crosses the bus)."""

from __future__ import annotations

import torch


class SequenceReplay:
    """Holds the last `capacity` steps of each of `num_envs` envs; `sample(batch, length)` draws
    sequences uniformly over all stored start points that have `length` steps after them.

    Each step stores the observation keys given by `spec` ({name: (shape, dtype)}) plus the action
    taken before it (`action`), so a sequence is (o_t, a_{t-1}) pairs, Dreamer's convention.
    """

    def __init__(
        self,
        spec: dict[str, tuple[tuple[int, ...], torch.dtype]],
        action_dim: int,
        num_envs: int,
        capacity: int,
        device: str | torch.device = "cpu",
    ):
        self.num_envs, self.capacity = num_envs, capacity
        self.device = torch.device(device)
        self.data = {
            k: torch.zeros(num_envs, capacity, *shape, dtype=dtype, device=self.device)
            for k, (shape, dtype) in spec.items()
        }
        self.data["action"] = torch.zeros(num_envs, capacity, action_dim, device=self.device)
        self.cursor = 0  # next write position (same for all envs: they step in lockstep)
        self.count = 0  # steps stored per env

    def state_dict(self) -> dict:
        """The stored steps and the write position (tensors and ints: `weights_only` loadable)."""
        return {"data": self.data, "cursor": self.cursor, "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict` of a replay with the same layout (ValueError otherwise)."""
        data = state["data"]
        if set(data) != set(self.data) or any(
            data[k].shape != self.data[k].shape or data[k].dtype != self.data[k].dtype for k in data
        ):
            raise ValueError("the saved replay's entries, shapes or dtypes differ from this one's")
        data = {k: v.to(self.device) for k, v in data.items()}  # saved from any device
        self.data, self.cursor, self.count = data, int(state["cursor"]), int(state["count"])

    def __len__(self) -> int:
        return self.count * self.num_envs

    def add(self, step: dict[str, torch.Tensor]) -> None:
        """step: {name: [num_envs, ...]} including `action`."""
        for key, buf in self.data.items():
            buf[:, self.cursor] = step[key].to(buf.device, buf.dtype)
        self.cursor = (self.cursor + 1) % self.capacity
        self.count = min(self.count + 1, self.capacity)

    def sample(
        self, batch: int, length: int, generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """{name: [length, batch, ...]} sequences in time order, on the replay's device; entries
        stored in float16 (to save memory) come back as float32. The draws come from `generator`
        (a CPU generator) wherever the data lives, so a seed gives the same batch on every device."""
        if self.count < length:
            raise ValueError(
                f"replay holds {self.count} steps per env, fewer than a sequence of {length}"
            )
        starts_per_env = self.count - length + 1
        env = torch.randint(self.num_envs, (batch,), generator=generator)
        start = torch.randint(starts_per_env, (batch,), generator=generator)
        oldest = (self.cursor - self.count) % self.capacity
        index = (
            oldest + start[:, None] + torch.arange(length)[None, :]
        ) % self.capacity  # [batch, length]
        env, index = env.to(self.device), index.to(self.device)
        out = {}
        for key, buf in self.data.items():
            seq = buf[env[:, None], index]  # [batch, length, ...]
            if seq.dtype == torch.float16:
                seq = seq.float()
            out[key] = seq.transpose(0, 1).contiguous()
        return out
