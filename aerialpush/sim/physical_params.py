"""The per-env physical parameters of a `Simulator` (`PHYSICAL_PARAMS`, SI units), their nominal
values (the assets', as compiled into `WorldParams`), and the packed rows of
`kernels/body_params.py` derived from them: inverse masses, inertias, half extents, motor lag.

The object is a solid cube: its inertia scales as m a^2 (the assets' inertia, computed from the
mesh, times (m / m_0) (a / a_0)^2). The vehicle's inertia scales with its mass (a heavier airframe
of the same shape). The derived numbers are computed in the simulator's precision with the same
operations the kernels apply to the compile-time constants, so nominal values give the nominal
fields bit for bit.
"""

from __future__ import annotations

import math

import torch

from aerialpush.kernels.body_params import COLUMNS, WIDTH
from aerialpush.kernels.params import WorldParams

# name -> unit; every one is a finite number > 0 per env
PHYSICAL_PARAMS = {
    "object_mass": "kg",
    "object_edge": "m",  # the cube's edge: its collision box, its rendered box, its start height
    "vehicle_mass": "kg",  # the inertia scales with it; the controller is given it
    "thrust_scale": "1",  # the rotors produce this times their thrust; the controller assumes 1
    "motor_time_constant": "s",
}


def nominal_physical_params(params: WorldParams) -> dict[str, float]:
    """The assets' value of each of PHYSICAL_PARAMS."""
    return {
        "object_mass": params.object_mass,
        "object_edge": 2.0 * params.object_half[0],
        "vehicle_mass": params.vehicle_mass,
        "thrust_scale": 1.0,
        "motor_time_constant": params.motor_time_constant,
    }


def pack_body_params(
    values: dict[str, torch.Tensor], params: WorldParams, dtype: torch.dtype
) -> torch.Tensor:
    """The [N, WIDTH] rows of `BodyParams.load` for per-env values ([N] float64 each, every name
    of PHYSICAL_PARAMS), in `dtype`, on the values' device."""
    object_mass, edge = values["object_mass"], values["object_edge"]
    vehicle_mass, tau = values["vehicle_mass"], values["motor_time_constant"]
    n = object_mass.shape[0]
    out = torch.zeros(n, WIDTH, dtype=dtype, device=object_mass.device)

    def put(name: str, value: torch.Tensor) -> None:
        first, end = COLUMNS[name]
        out[:, first:end] = value.reshape(n, end - first).to(dtype)

    vehicle_ratio = vehicle_mass / params.vehicle_mass
    object_ratio = object_mass / params.object_mass
    put("inv_mass", torch.stack([1.0 / vehicle_mass.to(dtype), 1.0 / object_mass.to(dtype)], 1))
    inertia_v = torch.tensor(params.vehicle_inertia, dtype=torch.float64, device=out.device)
    put("vehicle_inv_inertia", 1.0 / (inertia_v * vehicle_ratio[:, None]).to(dtype))
    edge_0 = 2.0 * params.object_half[0]
    inertia_o = torch.tensor(params.object_inertia, dtype=torch.float64, device=out.device)
    inertia_o = inertia_o * (object_ratio * (edge / edge_0) ** 2)[:, None]
    put("object_inv_inertia", 1.0 / inertia_o.to(dtype))
    put("vehicle_mass_ratio", vehicle_ratio)
    put("vehicle_inv_mass_ratio", 1.0 / vehicle_ratio)
    put("object_inv_mass_ratio", 1.0 / object_ratio)
    put("object_half", (edge / 2.0)[:, None].expand(n, 3))
    dt = params.solver.substep  # as WorldParams.motor_alpha, in Python's float64
    alpha = [1.0 - math.exp(-dt / t) for t in tau.tolist()]
    put("motor_alpha", torch.tensor(alpha, dtype=torch.float64, device=out.device))
    put("thrust_scale", values["thrust_scale"])
    return out


def checked_physical_value(name: str, value: torch.Tensor) -> torch.Tensor:
    """value unchanged if every entry is a finite number > 0, else a ValueError naming `name`."""
    if name not in PHYSICAL_PARAMS:
        raise ValueError(
            f"unknown physical parameter {name!r}; choose from {', '.join(PHYSICAL_PARAMS)}"
        )
    if not bool(torch.all(torch.isfinite(value) & (value > 0))):
        unit = PHYSICAL_PARAMS[name]
        raise ValueError(
            f"{name} must be finite and > 0{'' if unit == '1' else ' ' + unit}, "
            f"got {value.tolist()}"
        )
    return value
