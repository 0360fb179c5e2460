"""The checks every differentiable rollout makes of its tensors, each error naming the argument."""

from __future__ import annotations

import torch

FLOAT_DTYPES = (torch.float32, torch.float64)  # what the kernels compute in


def check_tensor(name: str, x, shape: tuple[int, ...]) -> None:
    """`x` is a float32 or float64 tensor of `shape` with finite entries (TypeError for
    another type or dtype, ValueError for the shape or a non-finite entry)."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a tensor of shape {list(shape)}, got {type(x).__name__}")
    if x.dtype not in FLOAT_DTYPES:
        raise TypeError(f"{name} must be float32 or float64, got {x.dtype}")
    if tuple(x.shape) != shape:
        raise ValueError(f"{name} must be a tensor of shape {list(shape)}, got {list(x.shape)}")
    if not torch.isfinite(x).all():
        raise ValueError(f"{name} must be finite")


def check_mass_and_friction(object_mass: torch.Tensor, friction: torch.Tensor) -> None:
    """Masses > 0 kg and Coulomb coefficients >= 0 (after check_tensor)."""
    if bool((object_mass <= 0).any()):
        raise ValueError("object_mass must be > 0 (kg)")
    if bool((friction < 0).any()):
        raise ValueError("friction must be >= 0")
