"""The one place Taichi is initialised (backend, threads, precision), and the torch device it implies."""

from __future__ import annotations

import torch

from aerialpush.kernels.backend import ti

_active: tuple | None = None


def init_taichi(
    arch: str = "cpu", cpu_threads: int = 0, precision: str = "f32", optimize: bool = False
) -> torch.device:
    """Initialise Taichi once per process; later calls must ask for the same settings.

    Returns the torch device whose tensors the kernels read and write without copies.
    """
    global _active
    wanted = (arch, cpu_threads, precision, optimize)
    if _active is not None:
        if _active != wanted:
            raise RuntimeError(
                f"Taichi is already running with (arch, threads, precision, optimize) = {_active}; "
                f"a process can use only one setting, got {wanted}"
            )
        return torch_device(arch)
    kwargs = dict(
        arch=ti.cuda if arch == "cuda" else ti.cpu,
        default_fp=ti.f64 if precision == "f64" else ti.f32,
        fast_math=precision != "f64",
        random_seed=0,
        log_level=ti.WARN,
        advanced_optimization=optimize,
    )
    if arch == "cpu" and cpu_threads > 0:
        kwargs["cpu_max_num_threads"] = cpu_threads
    if arch == "cuda":
        kwargs["device_memory_fraction"] = 0.2
    ti.init(**kwargs)
    _active = wanted
    return torch_device(arch)


def torch_device(arch: str) -> torch.device:
    return torch.device("cuda" if arch == "cuda" else "cpu")


def torch_dtype(precision: str) -> torch.dtype:
    return torch.float64 if precision == "f64" else torch.float32
