"""`Simulator`: the documented low-level Python API over N batched worlds (torch in, torch out).

Example::

    import aerialpush as ap
    sim = ap.Simulator(num_envs=4)
    sim.reset()
    sim.set_friction(0.3)
    sim.command_velocity(torch.tensor([[0.5, 0.0, 0.0]] * 4), yaw_rate=torch.zeros(4))
    sim.advance(seconds=1.0)
    state = sim.state()          # BodyState of [N, ...] tensors
    depth = sim.render_depth()   # [N, 1, 64, 64] in [0, 1]

Frames: W is the world (z up); velocities and angular velocities in `BodyState` are in W;
quaternions are (w, x, y, z) and rotate body to world.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum

import torch

from aerialpush.arguments import finite_real, per_env, real_tensor, unit_quaternions, whole_number
from aerialpush.config import FRICTION_MAX, FRICTION_MIN, SimConfig
from aerialpush.kernels import camera as kcamera
from aerialpush.kernels import constants as kc
from aerialpush.kernels.shaded import render_shaded
from aerialpush.sim.assets import SceneAssets, load_assets, world_params
from aerialpush.sim.body_views import BODY_FIELDS, BODY_NAMES, BodyViews, body_index, field_columns
from aerialpush.sim.physical_params import (
    PHYSICAL_PARAMS,
    checked_physical_value,
    nominal_physical_params,
    pack_body_params,
)
from aerialpush.sim.runtime import init_taichi, torch_dtype
from aerialpush.sim.world_pool import lease_world


@dataclass(frozen=True)
class BodyState:
    """A snapshot of all envs (tensors are copies, batch first; SI units, frame W)."""

    vehicle_pos: torch.Tensor  # [N, 3] m
    vehicle_quat: torch.Tensor  # [N, 4] (w, x, y, z)
    vehicle_vel: torch.Tensor  # [N, 3] m/s
    vehicle_omega: torch.Tensor  # [N, 3] rad/s
    object_pos: torch.Tensor  # [N, 3] m
    object_quat: torch.Tensor  # [N, 4]
    object_vel: torch.Tensor  # [N, 3] m/s
    object_omega: torch.Tensor  # [N, 3] rad/s
    rotor_thrust: torch.Tensor  # [N, 4] N
    touch: torch.Tensor  # [N, 5] bool: vehicle-object, vehicle-table, vehicle-room, object-table,
    # object-room contact at any substep of the last advance call


class Touch(IntEnum):
    """Columns of the contact flags (`Simulator.state_touch()`, `BodyState.touch`)."""

    VEHICLE_OBJECT = kc.TOUCH_VEHICLE_OBJECT
    VEHICLE_TABLE = kc.TOUCH_VEHICLE_TABLE
    VEHICLE_ROOM = kc.TOUCH_VEHICLE_ROOM  # floor, walls, ceiling
    OBJECT_TABLE = kc.TOUCH_OBJECT_TABLE
    OBJECT_ROOM = kc.TOUCH_OBJECT_ROOM


TOUCH_NAMES = tuple(flag.name.lower() for flag in sorted(Touch))
MAX_IMAGE_SIZE = 4096  # px, per side of a rendered image


class Simulator:
    """N independent copies of the scene: a caged quadrotor with an arm, a cube and a table.

    Args:
        num_envs: number of worlds N (>= 1).
        sim: physics and backend settings (substep, solver, arch, precision).
        assets: scene and vehicle parameters; default: the packaged `assets/`.
        per_env_bodies: compile the kernels with per-env physical parameters
            (`set_physical_params`) from the start. Without it the masses, inertias, object size,
            motor lag and thrust scale are compile-time constants, and the first call of
            `set_physical_params` with other values compiles a world that reads them per env
            (once per process and size), carrying the state over.
    """

    def __init__(
        self,
        num_envs: int,
        sim: SimConfig | None = None,
        assets: SceneAssets | None = None,
        per_env_bodies: bool = False,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if sim is not None and not isinstance(sim, SimConfig):
            raise TypeError(f"sim must be a SimConfig, got {type(sim).__name__}")
        self.sim_config = sim or SimConfig()
        self.assets = assets or load_assets()
        self.device = init_taichi(
            self.sim_config.arch,
            self.sim_config.cpu_threads,
            self.sim_config.precision,
            self.sim_config.optimize_kernels,
        )
        self.dtype = torch_dtype(self.sim_config.precision)
        self.num_envs = num_envs
        self.params = world_params(self.assets, self.sim_config, bool(per_env_bodies))
        self.world = lease_world(self, num_envs, self.params)  # compiled once per process
        n, opts = num_envs, dict(device=self.device, dtype=self.dtype)
        self._state = torch.zeros(n, 2, kc.STATE_WIDTH, **opts)
        self._views = BodyViews.of(self._state)  # named views of the mirror, built once
        self._thrust = torch.zeros(n, 4, **opts)
        self._touch = torch.zeros(n, kc.NUM_TOUCH_FLAGS, device=self.device, dtype=torch.int32)
        self._mu = torch.full((n,), 0.5, **opts)
        # per-env physical parameters (PHYSICAL_PARAMS), float64, nominal until set
        self._nominal = nominal_physical_params(self.params)
        self._physical = {
            name: torch.full((n,), value, device=self.device, dtype=torch.float64)
            for name, value in self._nominal.items()
        }
        self._object_force = torch.zeros(n, 3, **opts)
        self._command = torch.zeros(n, 4, **opts)
        self._no_camera_pose = torch.zeros(n, 7, **opts)  # unused with the vehicle camera
        self._self_views: dict[tuple[int, int], torch.Tensor] = {}
        self._images: dict[tuple, torch.Tensor] = {}  # render_rgb's output buffers
        self._mode = kc.MODE_VELOCITY
        self._fresh = False
        self.hover_thrust = self.params.vehicle_mass * self.params.gravity / 4  # N, nominal
        self._upload_env_params()
        self._upload_physical_params(torch.ones(n, dtype=torch.bool, device=self.device))
        self.reset()

    # ------------------------------------------------------------------ properties
    @property
    def substep(self) -> float:
        """Physics step in s."""
        return self.params.solver.substep

    @property
    def gravity(self) -> float:
        return self.params.gravity

    # ------------------------------------------------------------------ state
    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Put the vehicle and the object at their start poses, at rest, rotors at hover thrust.

        Per env: the object rests on the table at its own edge's half height, the vehicle is
        raised or lowered by as much (its arm stays at the object's mid-height), and each rotor
        holds the thrust that balances the env's vehicle mass (m g / (4 thrust_scale))."""
        state = self.raw_state().clone()
        state[:] = self.start_state()
        lift = (self._physical["object_edge"] - self._nominal["object_edge"]) / 2.0
        lift = lift.to(self.dtype)
        state[:, body_index("object"), 2] += lift
        state[:, body_index("vehicle"), 2] += lift
        physical = self._physical
        hover = physical["vehicle_mass"] * self.params.gravity / 4 / physical["thrust_scale"]
        thrust = hover.to(self.dtype)[:, None].expand_as(self._thrust).contiguous()
        self._write(state, thrust, mask)

    def start_state(self) -> torch.Tensor:
        """The [2, 13] start state (vehicle, object) from the assets (the nominal object's)."""
        s = torch.zeros(2, kc.STATE_WIDTH, device=self.device, dtype=self.dtype)
        start = BodyViews.of(s)
        start.vehicle.pos[:] = torch.tensor(self.assets.vehicle_start)
        start.object.pos[:] = torch.tensor(self.assets.object_start)
        start.vehicle.quat[0] = start.object.quat[0] = 1.0  # w: identity rotation
        return s

    def start_bodies(self) -> BodyViews:
        """The start poses as named [..] views of `start_state()` (e.g. `.object.pos` [3])."""
        return BodyViews.of(self.start_state())

    def bodies(self) -> BodyViews:
        """Named views of the current state (`.vehicle.pos` [N, 3], `.object.quat` [N, 4], ...),
        shared with the simulator's buffer: read-only, valid until the next advance or reset
        (call again to read the new state; the views are the same objects, refreshed in place)."""
        self._refresh()
        return self._views

    def raw_state(self) -> torch.Tensor:
        """The [N, 2, 13] state buffer (bodies vehicle, object; pos, quat, vel, omega). Read-only view."""
        self._refresh()
        return self._state

    def state(self) -> BodyState:
        """A copy of every env's body states, rotor thrusts and contact flags."""
        views = self.bodies().clone()
        parts = {
            f"{body}_{name}": getattr(getattr(views, body), name)
            for body in BODY_NAMES
            for name in BODY_FIELDS
        }
        return BodyState(**parts, rotor_thrust=self._thrust.clone(), touch=self._touch.bool())

    def state_touch(self) -> torch.Tensor:
        """[N, 5] int32 contact flags of the last advance call (see BodyState.touch). A view."""
        self._refresh()
        return self._touch

    def set_state(self, mask: torch.Tensor | None = None, **values: torch.Tensor) -> None:
        """Overwrite parts of the state, e.g. `set_state(object_pos=p, object_vel=v)`.

        Keys are BodyState field names (not `touch`); each value is [k] (every env) or [N, k]
        (k = 3 for positions and velocities, 4 for quaternions and rotor thrusts). Quaternions are
        normalised (a zero one is an error). `mask` [N] bool limits the change to some envs.
        Every value is checked before anything changes.
        """
        state = self.raw_state().clone()
        thrust = self._thrust.clone()
        for key, value in values.items():
            if key == "rotor_thrust":
                thrust[:] = per_env(key, self._as_tensor(key, value), self.num_envs, (4,))
                continue
            body, _, name = key.partition("_")
            if body not in BODY_NAMES or name not in BODY_FIELDS:
                fields = [f"{b}_{n}" for b in BODY_NAMES for n in BODY_FIELDS]
                raise ValueError(
                    f"unknown state field {key!r}; choose from {', '.join(fields)}, rotor_thrust"
                )
            sl = field_columns(name)
            value = per_env(key, self._as_tensor(key, value), self.num_envs, (sl.stop - sl.start,))
            if name == "quat":
                unit_quaternions(key, value)  # the kernel normalises; a zero one cannot be
            state[:, body_index(body), sl] = value
        self._write(state, thrust, mask)

    def state_dict(self) -> dict[str, torch.Tensor | int]:
        """Everything the next step depends on, copied: the bodies [N, 2, 13], rotor thrusts
        [N, 4], contact flags [N, 5], friction [N], the external object force [N, 3], the
        physical parameters (`physical_params()`) and the current command [N, 4] with its mode.
        `load_state_dict` restores it bit for bit."""
        self._refresh()
        return {
            "bodies": self._state.clone(),
            "rotor_thrust": self._thrust.clone(),
            "touch": self._touch.clone(),
            "friction": self._mu.clone(),
            "object_force": self._object_force.clone(),
            "physical": self.physical_params(),
            "command": self._command.clone(),
            "command_mode": int(self._mode),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a `state_dict()` of a simulator with the same number of envs and precision."""
        bodies = state["bodies"]
        if tuple(bodies.shape) != tuple(self._state.shape) or bodies.dtype != self.dtype:
            raise ValueError(
                f"a saved simulator state of shape {tuple(bodies.shape)} ({bodies.dtype}) does "
                f"not fit this simulator's {tuple(self._state.shape)} ({self.dtype})"
            )

        def on_device(key: str, like: torch.Tensor) -> torch.Tensor:
            return state[key].to(device=self.device, dtype=like.dtype).contiguous()

        self.world.load_state(
            on_device("bodies", self._state),
            on_device("rotor_thrust", self._thrust),
            on_device("touch", self._touch),
        )
        self._fresh = False
        self._mu = on_device("friction", self._mu)
        self._object_force = on_device("object_force", self._object_force)
        self._upload_env_params()
        saved = state.get("physical", self._nominal)  # nominal in states saved before it existed
        self.set_physical_params(**saved)
        self._command = on_device("command", self._command)
        self._mode = int(state["command_mode"])

    def _write(self, state: torch.Tensor, thrust: torch.Tensor, mask: torch.Tensor | None) -> None:
        if mask is None:
            mask_i = torch.ones(self.num_envs, dtype=torch.int32, device=self.device)
        else:
            mask_i = self.env_mask(mask).to(torch.int32)
        self.world.set_state(state.contiguous(), thrust.contiguous(), mask_i.contiguous())
        self._fresh = False

    def _refresh(self) -> None:
        if not self._fresh:
            self.world.get_state(self._state, self._thrust, self._touch)
            self._fresh = True

    def env_mask(self, mask) -> torch.Tensor:
        """A [N] bool mask of envs, checked (bool, or integers 0/1)."""
        if isinstance(mask, torch.Tensor) and (mask.is_complex() or mask.is_floating_point()):
            raise TypeError(f"mask must be a [{self.num_envs}] bool tensor, got {mask.dtype}")
        mask = torch.as_tensor(mask, device=self.device)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"mask must have shape [{self.num_envs}], got {list(mask.shape)}")
        if mask.dtype != torch.bool:
            if (
                mask.is_floating_point()
                or mask.is_complex()
                or not torch.all((mask == 0) | (mask == 1))
            ):
                raise TypeError(f"mask must be a [{self.num_envs}] bool tensor, got {mask.dtype}")
            mask = mask.bool()
        return mask

    def _as_tensor(self, name: str, value) -> torch.Tensor:
        return real_tensor(name, value, self.dtype, self.device)

    # ------------------------------------------------------------------ environment parameters
    def set_friction(self, mu) -> None:
        """Object-table Coulomb friction: a float for all envs or a [N] tensor, each in
        [FRICTION_MIN, FRICTION_MAX] = [0, 2]."""
        mu = per_env("friction", self._as_tensor("friction", mu), self.num_envs, ())
        if not torch.all((mu >= FRICTION_MIN) & (mu <= FRICTION_MAX)):
            raise ValueError(
                f"friction must lie in [{FRICTION_MIN:g}, {FRICTION_MAX:g}], got {mu.tolist()}"
            )
        self._mu = mu.clone()
        self._upload_env_params()

    @property
    def friction(self) -> torch.Tensor:
        """[N] object-table mu."""
        return self._mu.clone()

    def set_object_force(self, force) -> None:
        """Constant external force on the object's centre, [N, 3] or [3] in N (W), until changed."""
        force = per_env("object force", self._as_tensor("object force", force), self.num_envs, (3,))
        self._object_force = force.clone()
        self._upload_env_params()

    def _upload_env_params(self) -> None:
        self.world.set_env_params(self._mu.contiguous(), self._object_force.contiguous())

    def set_physical_params(self, mask: torch.Tensor | None = None, **values) -> None:
        """Per-env physical parameters, e.g. `set_physical_params(object_mass=0.8)`.

        Keys (PHYSICAL_PARAMS): object_mass (kg; the inertia scales with it), object_edge (m, the
        cube's edge: its collision box, its rendered box and its inertia (a solid cube) at once,
        and its start height at the next reset), vehicle_mass (kg; its inertia scales with it,
        the controller is given it), thrust_scale (the rotors produce this times their thrust
        state: 0.9 is 10 % less thrust than the controller commands; it does not know it),
        motor_time_constant (s, the motors' first-order lag). Each value is a float or [N],
        finite and > 0; `mask` [N] bool limits the change to some envs. They act from the next
        step on (no recompilation); every value is checked before anything changes.
        """
        mask = (
            torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
            if mask is None
            else self.env_mask(mask)
        )
        new = {name: value.clone() for name, value in self._physical.items()}
        for name, value in values.items():
            if name not in PHYSICAL_PARAMS:
                raise ValueError(
                    f"unknown physical parameter {name!r}; choose from {', '.join(PHYSICAL_PARAMS)}"
                )
            value = real_tensor(name, value, torch.float64, self.device)
            value = checked_physical_value(name, per_env(name, value, self.num_envs, ()))
            new[name] = torch.where(mask, value, new[name])
        nominal = all(bool((new[k] == v).all()) for k, v in self._nominal.items())
        if not nominal and not self.params.per_env_bodies:
            self._lease_per_env_world()
        self._physical = new
        self._upload_physical_params(mask)

    def _lease_per_env_world(self) -> None:
        """Move to a world compiled with per-env bodies, with this one's state."""
        self._refresh()
        state, thrust, touch = self._state.clone(), self._thrust.clone(), self._touch.clone()
        self.params = dataclasses.replace(self.params, per_env_bodies=True)
        self.world = lease_world(self, self.num_envs, self.params)
        self.world.load_state(state, thrust, touch)
        self._fresh = False
        self._self_views.clear()
        self._upload_env_params()
        self._upload_physical_params(
            torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        )

    def physical_params(self) -> dict[str, torch.Tensor]:
        """Each env's physical parameters (PHYSICAL_PARAMS): name -> [N] float64, copies."""
        return {name: value.clone() for name, value in self._physical.items()}

    def _upload_physical_params(self, mask: torch.Tensor) -> None:
        rows = pack_body_params(self._physical, self.params, self.dtype)
        self.world.body_params.load(rows.contiguous(), mask.to(torch.int32).contiguous())

    # ------------------------------------------------------------------ commands
    def command_action(self, action) -> None:
        """Paper action a [N, 4] in [-1, 1] (clipped): speed, heading, climb, yaw rate (docs/spec.md section 4)."""
        self._set_command("action", action, kc.MODE_ACTION)

    def command_velocity(self, velocity, yaw_rate=None) -> None:
        """Velocity controller set point: velocity [N, 3] m/s in the yaw frame, yaw_rate [N] rad/s."""
        velocity = per_env("velocity", self._as_tensor("velocity", velocity), self.num_envs, (3,))
        yaw_rate = torch.zeros(self.num_envs) if yaw_rate is None else yaw_rate
        yaw_rate = per_env("yaw_rate", self._as_tensor("yaw_rate", yaw_rate), self.num_envs, ())
        self._set_command("velocity", torch.cat([velocity, yaw_rate[:, None]], 1), kc.MODE_VELOCITY)

    def command_thrust(self, thrust) -> None:
        """Rotor thrust set points [N, 4] in N (clamped to the motor limits; the motor lag applies)."""
        self._set_command("thrust", thrust, kc.MODE_THRUST)

    def _set_command(self, name: str, value, mode: int) -> None:
        value = per_env(name, self._as_tensor(name, value), self.num_envs, (4,))
        self._command = value.contiguous().clone()
        self._mode = mode

    # ------------------------------------------------------------------ time
    def step(self, n_substeps: int = 1) -> None:
        """Advance every env by n_substeps (a whole number >= 1) physics steps under the current
        command."""
        n_substeps = whole_number("n_substeps", n_substeps, 1, 2**31 - 1)
        self.world.advance(self._command, self._mode, n_substeps)
        self._fresh = False

    def advance(self, seconds: float) -> None:
        """Advance by `seconds` (finite, rounded to whole substeps, at least one)."""
        seconds = finite_real("seconds", seconds)
        n = round(seconds / self.substep)
        if n < 1 or n > 2**31 - 1:
            raise ValueError(
                f"seconds must be at least one substep ({self.substep} s) and at most "
                f"{(2**31 - 1) * self.substep:.3g} s, got {seconds}"
            )
        self.step(n)

    # ------------------------------------------------------------------ camera
    def _self_view(self, height: int, width: int) -> torch.Tensor:
        """The vehicle camera's view of the vehicle's own parts, [H, W] distances, per resolution."""
        key = (height, width)
        if key not in self._self_views:
            view = torch.empty(height, width, device=self.device, dtype=self.dtype)
            kcamera.render_self_view(self.world, view)
            self._self_views[key] = view
        return self._self_views[key]

    def render_depth(
        self, size: int | tuple[int, int] = 64, camera_pose=None, out=None
    ) -> torch.Tensor:
        """Depth images [N, 1, H, W] in [0, 1]: z-depth / far (0 nearer than near, 1 beyond far).

        size: pixels per side (an int, or (height, width)), each in [1, 4096].
        camera_pose None: the vehicle camera. Otherwise [N, 7] or [7] (position m, quaternion w x y z,
        normalised here; a zero one is an error) of a camera looking along its +x axis with +z up
        (the vehicle's cage is then drawn too).
        out: optional [N, 1, H, W] contiguous tensor of the simulator's dtype and device to fill.
        """
        h, w = self._image_size(size)
        poses = None
        if camera_pose is not None:
            poses = per_env(
                "camera_pose", self._as_tensor("camera_pose", camera_pose), self.num_envs, (7,)
            )
            poses = torch.cat([poses[:, :3], unit_quaternions("camera_pose", poses[:, 3:])], 1)
        if out is not None and (
            not isinstance(out, torch.Tensor)
            or tuple(out.shape) != (self.num_envs, 1, h, w)
            or out.dtype != self.dtype
            or out.device != self.device
            or not out.is_contiguous()
        ):
            raise ValueError(
                f"out must be a contiguous {self.dtype} tensor of shape "
                f"[{self.num_envs}, 1, {h}, {w}] on {self.device}"
            )
        if out is None:
            out = torch.empty(self.num_envs, 1, h, w, device=self.device, dtype=self.dtype)
        if camera_pose is None:
            kcamera.render_depth(
                self.world,
                out.view(self.num_envs, h, w),
                self._no_camera_pose,
                1,
                self._self_view(h, w),
            )
        else:
            kcamera.render_depth(
                self.world,
                out.view(self.num_envs, h, w),
                poses.contiguous(),
                0,
                self._self_view(h, w),
            )
        return out

    def render_rgb(
        self,
        camera_pose,
        size: int | tuple[int, int] = (360, 640),
        hfov_deg: float = 70.0,
        env: int = 0,
    ) -> torch.Tensor:
        """A shaded colour image [H, W, 3] in [0, 1] of env `env` (the whole vehicle drawn).

        camera_pose: [7] position (m, W) and quaternion (w x y z, normalised here) of a camera
        looking along its +x axis with +z up; hfov_deg: horizontal field of view in (0, 180).
        The returned tensor is reused by the next call with the same size (copy it to keep it).
        """
        h, w = self._image_size(size)
        env = whole_number("env", env, 0, self.num_envs - 1)
        hfov_deg = finite_real("hfov_deg", hfov_deg)
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must lie in (0, 180), got {hfov_deg}")
        pose = self._as_tensor("camera_pose", camera_pose)
        if tuple(pose.shape) != (7,):
            raise ValueError(f"camera_pose must have shape [7], got {list(pose.shape)}")
        poses = torch.zeros(self.num_envs, 7, device=self.device, dtype=self.dtype)
        poses[env] = torch.cat([pose[:3], unit_quaternions("camera_pose", pose[3:])])
        key = ("rgb", h, w)
        if key not in self._images:
            self._images[key] = torch.zeros(h, w, 3, device=self.device, dtype=self.dtype)
        out = self._images[key]
        render_shaded(self.world, out, poses, env, math.tan(math.radians(hfov_deg) / 2))
        return out

    @staticmethod
    def _image_size(size) -> tuple[int, int]:
        """(height, width) from an int or a pair, each a whole number in [1, MAX_IMAGE_SIZE]."""
        if isinstance(size, (tuple, list)):
            if len(size) != 2:
                raise ValueError(f"size must be an int or (height, width), got {size!r}")
            h, w = size
        else:
            h = w = size
        return (
            whole_number("size (height)", h, 1, MAX_IMAGE_SIZE),
            whole_number("size (width)", w, 1, MAX_IMAGE_SIZE),
        )
