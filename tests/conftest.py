"""Shared fixtures: one Taichi runtime per test process (CPU, f32) and reusable simulators.

Tests run torch on one thread (and so do the processes they start, through OMP_NUM_THREADS):
the models under test are tiny, and on a loaded 2-core machine torch's thread pool made a
60-step world-model fit take 174 s instead of 5 s.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

import aerialpush as ap  # noqa: E402

torch.set_num_threads(1)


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


@pytest.fixture(scope="session")
def _ray_shutdown_at_exit():
    yield
    import sys

    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        ray.shutdown()


@pytest.fixture()
def ray_local(_ray_shutdown_at_exit):
    """A local Ray instance (2 CPUs), started on first use and kept for the rest of the session:
    its workers, once they have imported the package and loaded the kernels, serve the later
    tests. A test that connects to another cluster shuts it down first (`ray.shutdown()`); the
    next test that asks for it starts a new one."""
    import ray

    from tests.cluster.ray_support import init_local_ray

    if not ray.is_initialized():
        init_local_ray(num_cpus=2)
    return ray
