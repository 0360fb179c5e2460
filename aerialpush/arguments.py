"""Checks of the values a user hands to the Python API: real finite tensors of the expected
batched shape, whole numbers, finite durations. Each failure is a ValueError or TypeError that
names the argument and what was expected, raised before anything is changed."""

from __future__ import annotations

import math
import numbers

import torch


def real_tensor(name: str, value, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """`value` (number, sequence, NumPy array or tensor) as a finite real tensor of `dtype`.

    Complex and non-numeric values are a TypeError (a complex value would lose its imaginary
    part silently); NaN or infinity is a ValueError."""
    if isinstance(value, torch.Tensor):
        if value.is_complex():
            raise TypeError(f"{name} must be real, got a complex tensor ({value.dtype})")
    elif isinstance(value, complex):
        raise TypeError(f"{name} must be real, got the complex number {value!r}")
    elif isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a number or a tensor, got {type(value).__name__}")
    try:
        probe = torch.as_tensor(value)
    except (TypeError, ValueError, RuntimeError) as error:
        raise TypeError(f"{name} must be a number or a tensor of numbers: {error}") from None
    if probe.is_complex():
        raise TypeError(f"{name} must be real, got complex values ({probe.dtype})")
    tensor = probe.to(dtype=dtype, device=device)
    if not torch.isfinite(tensor).all():
        raise ValueError(f"{name} contains non-finite values")
    return tensor


def per_env(name: str, value: torch.Tensor, num_envs: int, shape: tuple[int, ...]) -> torch.Tensor:
    """Broadcast one value of `shape` to every env, or take one per env: [*shape] or
    [N, *shape] -> [N, *shape]. Anything else is a ValueError naming both accepted shapes."""
    if tuple(value.shape) == shape:
        return value.expand(num_envs, *shape)
    if tuple(value.shape) == (num_envs, *shape):
        return value
    accepted = f"[{num_envs}{''.join(f', {d}' for d in shape)}]"
    single = f"[{', '.join(str(d) for d in shape)}]" if shape else "a scalar"
    raise ValueError(f"{name} must have shape {accepted} or {single}, got {list(value.shape)}")


def whole_number(name: str, value, low: int = 1, high: int | None = None) -> int:
    """A Python or NumPy integer in [low, high] (bool and non-integral floats are a TypeError)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be a whole number, got {value!r}")
    value = int(value)
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


def finite_real(name: str, value) -> float:
    """A finite real number (not bool, not complex)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def unit_quaternions(name: str, quat: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """[..., 4] quaternions (w, x, y, z) normalised to unit length; a zero one is a ValueError."""
    norm = quat.norm(dim=-1, keepdim=True)
    if not torch.all(norm > eps):
        raise ValueError(f"{name} has a zero quaternion (w, x, y, z); it cannot be normalised")
    return quat / norm
