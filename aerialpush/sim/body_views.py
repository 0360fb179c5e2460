"""Named views of the packed body state: `views.vehicle.pos`, `views.object.quat`, ...

The simulator keeps every env's bodies in one [N, 2, 13] buffer (vehicle, object; position,
quaternion w x y z, velocity, angular velocity, all in the world frame W). `BodyViews.of(buffer)`
slices it once by the layout the kernels define (`STATE_FIELDS`), so nothing else needs to know
which column is which. The views share memory with the buffer (no copies); `clone()` copies.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from aerialpush.kernels.bodies import OBJECT, VEHICLE
from aerialpush.kernels.constants import STATE_FIELDS, STATE_WIDTH

BODY_FIELDS = tuple(STATE_FIELDS)  # ("pos", "quat", "vel", "omega")
BODY_NAMES = ("vehicle", "object")


@dataclass(frozen=True)
class BodyView:
    """One body in every env: [N, 3] position (m), [N, 4] quaternion (body to W), [N, 3]
    velocity (m/s), [N, 3] angular velocity (rad/s), all in W."""

    pos: torch.Tensor
    quat: torch.Tensor
    vel: torch.Tensor
    omega: torch.Tensor

    @classmethod
    def of(cls, state: torch.Tensor) -> BodyView:
        """Zero-copy named views of one body's [..., 13] packed state (e.g. the [N, 13] inputs
        and [S + 1, N, 13] outputs of `aerialpush.diff`): writing `view.vel[:, 0] = 0.5` writes
        the state."""
        if state.shape[-1] != STATE_WIDTH:
            raise ValueError(
                f"a body's packed state is [..., {STATE_WIDTH}], got {list(state.shape)}"
            )
        return cls(**{name: state[..., a:b] for name, (a, b) in STATE_FIELDS.items()})

    def clone(self) -> BodyView:
        return BodyView(*(getattr(self, f.name).clone() for f in fields(self)))

    def packed(self) -> torch.Tensor:
        """A new [..., 13] packed state of these fields (in the layout `of` reads)."""
        return torch.cat([getattr(self, name) for name in BODY_FIELDS], -1)


def with_unit_quaternion(state: torch.Tensor) -> torch.Tensor:
    """A new [..., 13] body state whose quaternion is `state`'s normalised (differentiably)."""
    body = BodyView.of(state)
    quat = body.quat / body.quat.norm(dim=-1, keepdim=True)
    return BodyView(body.pos, quat, body.vel, body.omega).packed()


@dataclass(frozen=True)
class BodyViews:
    """Both bodies of every env, as views of one packed [N, 2, 13] state."""

    vehicle: BodyView
    object: BodyView

    @classmethod
    def of(cls, state: torch.Tensor) -> BodyViews:
        """Zero-copy named views of a [N, 2, 13] (or [2, 13]) packed state."""
        if state.shape[-2:] != (2, STATE_WIDTH):
            raise ValueError(f"a packed state is [N, 2, {STATE_WIDTH}], got {list(state.shape)}")

        return cls(
            vehicle=BodyView.of(state[..., VEHICLE, :]), object=BodyView.of(state[..., OBJECT, :])
        )

    def clone(self) -> BodyViews:
        return BodyViews(self.vehicle.clone(), self.object.clone())


def field_columns(name: str) -> slice:
    """The columns of a body field (`pos`, `quat`, `vel`, `omega`) in the packed state."""
    first, end = STATE_FIELDS[name]
    return slice(first, end)


def body_index(name: str) -> int:
    """The body axis index of `vehicle` or `object` in the packed state."""
    return VEHICLE if name == "vehicle" else OBJECT
