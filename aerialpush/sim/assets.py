"""Read the scene and vehicle parameters from `assets/` into a `WorldParams`."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import trimesh

from aerialpush.config import SimConfig
from aerialpush.kernels.params import ActionScale, ControllerGains, SolverParams, WorldParams


@dataclass(frozen=True)
class SceneAssets:
    """The raw asset tables plus quantities derived from them."""

    scene: dict
    vehicle: dict
    object_inertia: tuple[float, float, float]  # kg m^2, from the object mesh at uniform density

    @property
    def object_start(self) -> tuple[float, float, float]:
        return tuple(self.scene["object"]["start"])

    @property
    def vehicle_start(self) -> tuple[float, float, float]:
        return tuple(self.vehicle["body"]["start"])

    @property
    def manipulator_origin(self) -> tuple[float, float, float]:
        return tuple(self.vehicle["manipulator"]["origin"])

    @property
    def table_top_z(self) -> float:
        return float(self.scene["table"]["height"])

    @property
    def table_top_size(self) -> tuple[float, float]:
        return tuple(self.scene["table"]["top_size"])


def assets_dir() -> Path:
    return Path(str(resources.files("aerialpush.assets")))


def load_assets(directory: Path | None = None) -> SceneAssets:
    """Load scene.toml, vehicle.toml and the object mesh (its inertia via trimesh)."""
    directory = Path(directory) if directory is not None else assets_dir()
    scene = tomllib.loads((directory / "scene.toml").read_text())
    vehicle = tomllib.loads((directory / "vehicle.toml").read_text())
    restitution = scene["friction"].get("restitution", 0.0)
    if restitution != 0.0:
        raise ValueError(
            f"scene.toml: restitution must be 0 (the contact solver is perfectly inelastic), "
            f"got {restitution}"
        )
    obj = scene["object"]
    mesh = trimesh.load(directory / obj["mesh"], force="mesh")
    extents = mesh.bounding_box.extents
    if not np.allclose(extents, obj["edge"], rtol=1e-6):
        raise ValueError(f"object mesh extents {extents} do not match edge {obj['edge']} m")
    mesh.density = obj["mass"] / mesh.volume
    inertia = np.diag(mesh.moment_inertia)
    return SceneAssets(scene, vehicle, tuple(float(v) for v in inertia))


def allocation_matrix(vehicle: dict) -> np.ndarray:
    """4x4 map from rotor thrusts (N) to (collective thrust N, body torque N m)."""
    rotors = vehicle["rotors"]
    alloc = np.zeros((4, 4))
    for i, (pos, spin) in enumerate(zip(rotors["positions"], rotors["spin"], strict=True)):
        alloc[0, i] = 1.0
        alloc[1, i] = pos[1]
        alloc[2, i] = -pos[0]
        alloc[3, i] = spin * rotors["yaw_moment_per_thrust"]
    return alloc


def world_params(assets: SceneAssets, sim: SimConfig, per_env_bodies: bool = False) -> WorldParams:
    """Everything the kernels are compiled with; per_env_bodies: see WorldParams."""
    s, v = assets.scene, assets.vehicle
    alloc = allocation_matrix(v)
    half_edge = s["object"]["edge"] / 2
    table_x, table_y = s["table"]["top_size"]
    table_h = s["table"]["height"]
    col, ctl, act, cam, fr = (
        v["collision"],
        v["controller"],
        v["action"],
        v["camera"],
        s["friction"],
    )

    def tup(x):
        return tuple(float(e) for e in x)

    return WorldParams(
        room_half_size=s["room"]["half_size"],
        ceiling=s["room"]["ceiling"],
        gravity=s["room"]["gravity"],
        table_half=(table_x / 2, table_y / 2, table_h / 2),
        object_half=(half_edge,) * 3,
        object_mass=s["object"]["mass"],
        object_inertia=assets.object_inertia,
        vehicle_mass=v["body"]["mass"],
        vehicle_inertia=tup(v["body"]["inertia"]),
        cage_half=tup(col["cage"]["half_extents"]),
        arm_start=tup(col["arm"]["start"]),
        arm_end=tup(col["arm"]["end"]),
        arm_radius=col["arm"]["radius"],
        feet=tuple(tup(f) for f in col["feet"]["positions"]),
        foot_radius=col["feet"]["radius"],
        alloc=tuple(tup(r) for r in alloc),
        alloc_inv=tuple(tup(r) for r in np.linalg.inv(alloc)),
        motor_time_constant=v["rotors"]["time_constant"],
        thrust_min=v["rotors"]["thrust_min"],
        thrust_max=v["rotors"]["thrust_max"],
        controller=ControllerGains(
            k_vel=tup(ctl["k_vel"]),
            k_rot=tup(ctl["k_rot"]),
            k_omega=tup(ctl["k_omega"]),
            max_tilt=math.radians(ctl["max_tilt"]),
        ),
        action=ActionScale(
            speed_xy=act["speed_xy"],
            speed_z=act["speed_z"],
            heading_max=act["heading_max"],
            yaw_rate_max=act["yaw_rate_max"],
        ),
        camera_position=tup(cam["position"]),
        camera_pitch_down=math.radians(cam["pitch_down"]),
        camera_hfov=math.radians(cam["horizontal_fov"]),
        camera_near=cam["near"],
        camera_far=cam["far"],
        mu_vehicle_object=fr["vehicle_object"],
        mu_vehicle_static=fr["vehicle_static"],
        mu_object_static=fr["object_static"],
        solver=SolverParams(
            substep=sim.substep,
            iterations=sim.solver_iterations,
            baumgarte=sim.baumgarte,
            penetration_slop=sim.penetration_slop,
            max_depenetration_speed=sim.max_depenetration_speed,
            contact_margin=sim.contact_margin,
            max_contacts=sim.max_contacts,
        ),
        per_env_bodies=per_env_bodies,
    )
