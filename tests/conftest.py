"""Shared fixtures: one Taichi runtime per test process (CPU, f32) and reusable simulators."""

import pytest
import torch

import aerialpush as ap


@pytest.fixture(scope="session")
def sim4() -> ap.Simulator:
    """A 4-env simulator; tests reset it and set what they need."""
    return ap.Simulator(4)


@pytest.fixture()
def sim(sim4: ap.Simulator) -> ap.Simulator:
    sim4.reset()
    sim4.set_friction(0.5)
    sim4.set_object_force(torch.zeros(3))
    sim4.command_velocity(torch.zeros(3))
    return sim4


@pytest.fixture(scope="module")
def ray_local():
    """A local Ray instance (2 CPUs) for one test module, shut down after it."""
    from ray_support import init_local_ray

    ray = init_local_ray(num_cpus=2)
    try:
        yield ray
    finally:
        ray.shutdown()
