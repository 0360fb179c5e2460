"""Simulators reuse the compiled worlds of collected ones (aerialpush.sim.world_pool): a leased
world behaves exactly as a new one, whatever its previous owner did with it."""

import gc

import torch

import aerialpush as ap
from aerialpush.sim.world_pool import pooled_worlds


def _run(sim: ap.Simulator) -> torch.Tensor:
    sim.set_friction(torch.tensor([0.2, 0.4, 0.6]))
    sim.set_state(object_vel=torch.tensor([0.4, 0.0, 0.0]))
    states = []
    for k in range(6):
        sim.command_action(torch.tensor([[0.5, 0.1 * k, 0.0, -0.2]]).expand(3, 4))
        sim.step(10)
        states.append(sim.raw_state().clone())
    return torch.stack(states)


def test_a_leased_world_behaves_as_a_new_one():
    gc.collect()
    used = ap.Simulator(3)
    used.set_friction(0.9)
    used.set_object_force(torch.tensor([3.0, -2.0, 1.0]))
    used.command_thrust(torch.full((3, 4), 2.5))
    used.step(50)
    world = used.world
    before = pooled_worlds()
    del used
    assert pooled_worlds() == before + 1  # given back as soon as its owner is gone
    leased = ap.Simulator(3)
    assert leased.world is world and pooled_worlds() == before
    fresh = ap.Simulator(3)  # the leased world is taken: a new one
    assert fresh.world is not world
    assert torch.equal(_run(leased), _run(fresh))
    other = ap.Simulator(3, ap.SimConfig(substep=0.002))  # other parameters: never shared
    assert other.world is not world and other.world is not fresh.world
