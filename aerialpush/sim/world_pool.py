"""Compiled worlds reused within a process: a `Simulator` leases a `World` of its size and
parameters, and gives it back when it is garbage collected.

Taichi compiles a data-oriented object's kernels for each instance (its fields are part of the
kernel), about a second per kernel: every new simulator of a process would otherwise pay that
again. A world's state lives entirely in what a simulator writes when it starts (body states,
rotor thrusts, contact flags, friction and external force for every env); the contact set is
rebuilt every substep and the render caches at every render, so a leased world behaves as a new
one. Worlds are never freed (Taichi keeps a field's memory for the life of the process anyway).
"""

from __future__ import annotations

import weakref

from aerialpush.kernels.params import WorldParams
from aerialpush.kernels.world import World

_FREE: dict[tuple[int, WorldParams], list[World]] = {}


def lease_world(owner: object, num_envs: int, params: WorldParams) -> World:
    """A World for `num_envs` envs compiled with `params`, free until `owner` is collected:
    one given back by an earlier owner when there is one, else a new one."""
    key = (num_envs, params)
    free = _FREE.setdefault(key, [])
    world = free.pop() if free else World(num_envs, params)
    weakref.finalize(owner, free.append, world)
    return world


def pooled_worlds() -> int:
    """How many worlds are free for lease (for tests and diagnostics)."""
    return sum(len(free) for free in _FREE.values())
