"""A count on a rollout's kernels object of what its time-indexed Taichi fields hold.

Every rollout of the same kernels overwrites their fields. A forward pass records the count it
left; its backward pass can reuse what is in the fields only while the count is unchanged.
"""

from __future__ import annotations


def bump_version(kernels) -> int:
    """Count a change of what `kernels`' time-indexed fields hold; returns the new count."""
    kernels.version = getattr(kernels, "version", 0) + 1
    return kernels.version
