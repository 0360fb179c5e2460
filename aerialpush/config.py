"""Frozen configuration dataclasses (SI units in field comments), the training friction spread,
and the named domain-randomisation profiles (`RANDOMIZATION_PROFILES`, `apply_randomization`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

TASKS = ("alternating", "random")
FRICTION_MIN = 0.0
FRICTION_MAX = 2.0
# the evaluation protocol (docs/spec.md section 9)
EVAL_FRICTIONS = (0.2, 0.3, 0.4, 0.5, 0.6)
EVAL_SEED = 12345  # distinct from the training seeds (0, 1, ...)
EVAL_ENVS = 100  # per friction value
EVAL_SECONDS = 100.0  # s, episode length


@dataclass(frozen=True)
class SimConfig:
    """Physics integration and the Taichi backend."""

    substep: float = 0.005  # s, physics step; the controller runs every substep
    solver_iterations: int = 4  # Gauss-Seidel sweeps of the contact solver per substep
    baumgarte: float = 0.2  # fraction of the penetration removed per substep
    penetration_slop: float = 0.0005  # m, penetration left uncorrected at rest
    max_depenetration_speed: float = 1.0  # m/s, cap on the velocity that removes penetration
    contact_margin: float = 0.002  # m, gaps below this become speculative contacts
    max_contacts: int = 48  # per env
    arch: str = "cpu"  # "cpu" | "cuda" (Taichi backend; torch tensors follow it)
    cpu_threads: int = 0  # 0: all cores
    precision: str = "f32"  # "f32" | "f64"
    # Taichi's IR optimiser makes the fused substep kernel ~8 % faster but takes ~55 s (vs ~4 s)
    # to compile it on a 2-core CPU, once per batch size and process; off by default.
    optimize_kernels: bool = False

    def __post_init__(self):
        if not 0.0 < self.substep <= 0.005:
            raise ValueError(f"substep must be in (0, 0.005] s, got {self.substep!r}")
        if self.solver_iterations < 1:
            raise ValueError(f"solver_iterations must be >= 1, got {self.solver_iterations!r}")
        if self.arch not in ("cpu", "cuda"):
            raise ValueError(f"arch must be 'cpu' or 'cuda', got {self.arch!r}")
        if self.precision not in ("f32", "f64"):
            raise ValueError(f"precision must be 'f32' or 'f64', got {self.precision!r}")


@dataclass(frozen=True)
class RewardConfig:
    """Paper eq. 5-9 and 14: magnitudes gamma and thresholds tau of each reward term."""

    approach_xy_gain: float = 2.0  # f-(d_mo^xy, 2, 0.125)
    approach_xy_threshold: float = 0.125  # m, half the exposed arm
    tilt_gain: float = 1.0  # f+(d_q, 1) multiplies the xy approach term
    approach_z_gain: float = 2.0  # f-(d_mo^z, 2, 0.05)
    approach_z_threshold: float = 0.05  # m, half the object's height
    progress_gain: float = 1000.0  # fD(delta d_og^xy, 1000), per m of progress
    completion_gain: float = 1500.0  # f|(d_og^xy, 1500, 0.025)


# the observation vector's entries (docs/spec.md section 5) by named group, for per-group noise
STATE_GROUPS = {
    "attitude": (0, 1),  # rad, roll and pitch
    "velocity": (2, 3, 4),  # m/s, body velocity in B
    "angular_velocity": (5, 6, 7),  # rad/s, in B
    "object_distance": (8,),  # m, d_mo
    "object_direction": (9, 10, 11),  # unit vector u_mo
    "goal_distance": (12,),  # m, d_og^xy
    "goal_progress": (13,),  # m, delta d_og^xy
    "goal_direction": (14, 15),  # unit vector u_mg^xy
}
STATE_SIZE = 16
# the action that holds the vehicle still (speed 0, climb 0, yaw rate 0): latency queues start with it
HOVER_ACTION = (-1.0, 0.0, 0.0, 0.0)


def _number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def _check_range(name: str, value, positive: bool):
    """None, or (low, high) as floats with low <= high, finite (and > 0 if positive)."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise ValueError(f"randomization.{name} must be None or (low, high), got {value!r}")
    low, high = value
    if not (_number(low) and _number(high)) or low > high or (positive and low <= 0):
        bound = "0 < low <= high" if positive else "low <= high"
        raise ValueError(
            f"randomization.{name} must be finite numbers with {bound}, got {tuple(value)!r}"
        )
    return (float(low), float(high))


def _check_fraction(name: str, value, high: float, closed: bool = False) -> float:
    """A finite number in [0, high) (or [0, high] if closed)."""
    inside = _number(value) and 0.0 <= value and (value <= high if closed else value < high)
    if not inside:
        interval = f"[0, {high:g}]" if closed else f"[0, {high:g})"
        raise ValueError(f"randomization.{name} must be a number in {interval}, got {value!r}")
    return float(value)


def state_noise_std(value) -> tuple[float, ...]:
    """Per-entry observation noise from a float (every entry), STATE_SIZE numbers, or a mapping
    of STATE_GROUPS names to numbers (the rest 0); () or 0 everywhere: off."""
    name = "randomization.obs_noise_std"
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(STATE_GROUPS))
        if unknown:
            raise ValueError(
                f"{name}: unknown group(s) {', '.join(map(repr, unknown))}; choose from "
                f"{', '.join(STATE_GROUPS)}"
            )
        out = [0.0] * STATE_SIZE
        for group, std in value.items():
            for k in STATE_GROUPS[group]:
                out[k] = std
        value = out
    elif _number(value):
        value = [value] * STATE_SIZE
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a number, {STATE_SIZE} numbers or a group mapping")
    values = tuple(value)
    if len(values) not in (0, STATE_SIZE) or not all(_number(v) and v >= 0 for v in values):
        raise ValueError(
            f"{name} must be {STATE_SIZE} finite numbers >= 0 (or empty), got {value!r}"
        )
    return tuple(float(v) for v in values) if any(v > 0 for v in values) else ()


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation of the push task, each part off by default (docs/spec.md section 7).

    A range (low, high) is drawn uniformly per env at every reset of that env, from the env's own
    random stream (purpose "randomization", keyed as the goals' are: independent of the batch);
    low == high fixes the value (a shifted evaluation env); None keeps the assets' value. The
    start offsets are drawn the same way, uniformly within +-the given half-width.
    """

    object_mass: tuple[float, float] | None = None  # kg (nominal 0.5); inertia scales with it
    # m, the cube's edge (nominal 0.1): its collision box, rendered box, inertia (solid cube) and
    # start height on the table follow; the vehicle's start height follows too (arm at mid-height)
    object_edge: tuple[float, float] | None = None
    vehicle_mass: tuple[float, float] | None = None  # kg (nominal 1.0); inertia scales with it,
    # the controller is given it
    thrust_scale: tuple[float, float] | None = None  # produced / commanded thrust (nominal 1); the
    # controller does not know it
    motor_time_constant: tuple[float, float] | None = None  # s (nominal 0.04)
    # control steps, whole numbers, both ends included: the env applies the action given k steps
    # earlier; a new episode's queue holds HOVER_ACTION (speed 0: the vehicle holds still)
    action_latency: tuple[int, int] = (0, 0)
    # Gaussian noise on the policy's `state` only (not on rewards or terminations): the standard
    # deviation of each of its 16 entries, in that entry's units; a float (every entry) or a
    # mapping of STATE_GROUPS names is accepted and stored as 16 numbers; () off
    obs_noise_std: tuple[float, ...] = ()
    depth_dropout: float = 0.0  # fraction of depth pixels set to 0 (no return), in [0, 1)
    depth_noise_std: float = 0.0  # m, Gaussian noise on each pixel's z-depth
    vehicle_start_xy: float = 0.0  # m, offset of the vehicle's start in x and y, within +-this
    vehicle_start_yaw: float = 0.0  # rad, of its start heading, within +-this (<= pi)
    object_start_xy: float = 0.0  # m, of the cube's start in x and y
    object_start_yaw: float = 0.0  # rad, of the cube's start yaw (<= pi)

    PHYSICAL: ClassVar[tuple[str, ...]] = (
        "object_mass",
        "object_edge",
        "vehicle_mass",
        "thrust_scale",
        "motor_time_constant",
    )

    def __post_init__(self):
        for name in self.PHYSICAL:
            object.__setattr__(self, name, _check_range(name, getattr(self, name), True))
        latency = self.action_latency
        if (
            isinstance(latency, (str, bytes))
            or not isinstance(latency, Sequence)
            or len(latency) != 2
            or not all(isinstance(k, int) and not isinstance(k, bool) for k in latency)
            or not 0 <= latency[0] <= latency[1]
        ):
            raise ValueError(
                "randomization.action_latency must be two whole numbers 0 <= low <= high "
                f"(control steps), got {latency!r}"
            )
        object.__setattr__(self, "action_latency", (int(latency[0]), int(latency[1])))
        object.__setattr__(self, "obs_noise_std", state_noise_std(self.obs_noise_std))
        object.__setattr__(
            self, "depth_dropout", _check_fraction("depth_dropout", self.depth_dropout, 1.0)
        )
        object.__setattr__(
            self,
            "depth_noise_std",
            _check_fraction("depth_noise_std", self.depth_noise_std, math.inf),
        )
        for name in ("vehicle_start_xy", "object_start_xy"):
            object.__setattr__(self, name, _check_fraction(name, getattr(self, name), math.inf))
        for name in ("vehicle_start_yaw", "object_start_yaw"):
            value = _check_fraction(name, getattr(self, name), math.pi, closed=True)
            object.__setattr__(self, name, value)

    @property
    def physical(self) -> bool:
        """Whether any physical parameter (PHYSICAL) is drawn per env."""
        return any(getattr(self, name) is not None for name in self.PHYSICAL)

    @property
    def start_offsets(self) -> bool:
        """Whether any start offset is drawn."""
        return any(
            getattr(self, name) > 0
            for name in (
                "vehicle_start_xy",
                "vehicle_start_yaw",
                "object_start_xy",
                "object_start_yaw",
            )
        )

    @property
    def per_reset(self) -> bool:
        """Whether anything is drawn at a reset (physical parameters, latency, start offsets)."""
        return self.physical or self.action_latency[1] > 0 or self.start_offsets


@dataclass(frozen=True)
class EnvConfig:
    """The push task: batch size, goals, friction, observation, episode and termination rules."""

    # fields of earlier versions, still read from saved configs when they hold the one value
    # left: task_logic ("kernel"; the torch task logic is now the tests' reference)
    RETIRED_FIELDS: ClassVar[dict[str, object]] = {"task_logic": "kernel"}

    num_envs: int = 32
    task: str = "alternating"  # "alternating" | "random"
    friction: float | tuple[float, ...] | None = None  # object-table mu: None = training spread
    depth: bool = True  # render the vehicle camera's depth image into obs["depth"]
    depth_size: int = 64  # px, square depth image
    seed: int = 0
    # per env: its index among the envs of its friction, which keys its random streams with
    # (seed, task, friction) (aerialpush.random_streams); None: 0..N-1. An evaluation chunk of
    # envs a..b-1 of one friction passes (a, ..., b-1) and plays the same episodes as those envs
    # in a batch of all frictions.
    env_ids: tuple[int, ...] | None = None
    eval_mode: bool = False  # table contact does not end an episode
    control_dt: float = 0.1  # s, one env step
    episode_seconds: float = 100.0  # s, time limit (1000 steps)
    completion_radius: float = 0.025  # m, object centre to goal (xy)
    alternating_goal_x: float = 0.25  # m, goals at (+-x, 0)
    random_goal_edge_margin: float = 0.075  # m, from the table's edges
    random_goal_min_separation: float = 0.15  # m, from the previous goal and the object
    contact_timeout: float = 2.0  # s of continuous vehicle contact with anything but the object
    object_off_table_timeout: float = 2.0  # s without object-table contact
    max_distance: float = 5.0  # m, vehicle to table centre
    train_friction_low: tuple[float, float] = (0.05, 0.3)
    train_friction_high: tuple[float, float] = (0.55, 0.8)
    # rad; > 0: each episode the vehicle starts on the circle about the cube's start, at its usual
    # distance (0.65 m) and height, facing the cube, at a bearing drawn uniformly within +-spread
    # of the usual one (behind the cube, on -x), from the env's own stream. 0: the fixed start.
    # A training-env option (evaluation builds its envs with the fixed start).
    start_bearing_spread: float = 0.0
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self):
        if (
            isinstance(self.num_envs, bool)
            or not isinstance(self.num_envs, int)
            or self.num_envs < 1
        ):
            raise ValueError(f"num_envs must be an integer >= 1, got {self.num_envs!r}")
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(TASKS)}")
        if self.depth_size < 4:
            raise ValueError(f"depth_size must be >= 4 px, got {self.depth_size!r}")
        steps = self.control_dt / self.sim.substep
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(
                f"control_dt {self.control_dt} s is not a whole number of substeps of {self.sim.substep} s"
            )
        if self.friction is not None and not isinstance(self.friction, (int, float)):
            object.__setattr__(self, "friction", tuple(float(v) for v in self.friction))
        friction_values(self)  # validates
        if self.env_ids is not None:
            ids = tuple(self.env_ids)
            if len(ids) != self.num_envs or not all(
                isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids
            ):
                raise ValueError(
                    f"env_ids must be {self.num_envs} whole numbers >= 0, got {self.env_ids!r}"
                )
            object.__setattr__(self, "env_ids", ids)
        spread = self.start_bearing_spread
        if isinstance(spread, bool) or not (
            isinstance(spread, (int, float)) and 0.0 <= spread <= math.pi
        ):
            raise ValueError(f"start_bearing_spread must be in [0, pi] rad, got {spread!r}")
        if not isinstance(self.randomization, RandomizationConfig):
            raise ValueError(
                f"randomization must be a RandomizationConfig, got {type(self.randomization).__name__}"
            )
        if not (math.isfinite(self.episode_seconds) and self.episode_seconds >= self.control_dt):
            raise ValueError(
                f"seconds must be at least one step ({self.control_dt:g} s), got {self.episode_seconds}"
            )

    @property
    def substeps_per_step(self) -> int:
        return round(self.control_dt / self.sim.substep)

    @property
    def episode_steps(self) -> int:
        return round(self.episode_seconds / self.control_dt)

    def replace(self, **changes) -> EnvConfig:
        return dataclasses.replace(self, **changes)


def training_friction(num_envs: int, low: Sequence[float], high: Sequence[float]) -> list[float]:
    """docs/spec.md section 7: N envs split evenly over two ranges (the first gets the odd one out)."""
    n_low = (num_envs + 1) // 2
    n_high = num_envs - n_low

    def spread(lo: float, hi: float, n: int) -> list[float]:
        if n == 1:
            return [lo]
        return [lo + (hi - lo) * k / (n - 1) for k in range(n)]

    return spread(*low, n_low) + spread(*high, n_high)


def env_ids(config: EnvConfig) -> list[int]:
    """Per-env index keying its random streams (`EnvConfig.env_ids`, default 0..N-1)."""
    return list(config.env_ids) if config.env_ids is not None else list(range(config.num_envs))


def friction_values(config: EnvConfig) -> list[float]:
    """Per-env object-table mu for a config, validated to lie in [0, 2]."""
    f = config.friction
    if f is None:
        values = training_friction(
            config.num_envs, config.train_friction_low, config.train_friction_high
        )
    elif isinstance(f, (int, float)):
        values = [float(f)] * config.num_envs
    else:
        values = list(f)
        if len(values) != config.num_envs:
            raise ValueError(f"friction has {len(values)} values for {config.num_envs} envs")
    for v in values:
        if not (FRICTION_MIN <= v <= FRICTION_MAX):  # also rejects NaN
            raise ValueError(f"friction {v!r} is outside [{FRICTION_MIN:g}, {FRICTION_MAX:g}]")
    return values


# ---------------------------------------------------------------------- randomisation profiles
# Values are absolute, chosen about the assets' nominal ones (cube 0.5 kg, edge 0.1 m; vehicle
# 1.0 kg; motor time constant 0.04 s; tests/task/test_randomization.py checks they stay inside).
_NOISY_STATE = {
    "attitude": 0.003,  # rad
    "velocity": 0.005,  # m/s
    "angular_velocity": 0.01,  # rad/s
    "object_distance": 0.003,  # m
    "object_direction": 0.01,
    "goal_distance": 0.003,  # m
    "goal_progress": 0.001,  # m
    "goal_direction": 0.005,
}
RANDOMIZATION_PROFILES: dict[str, RandomizationConfig] = {
    "none": RandomizationConfig(),
    # training: wide ranges about the nominal values
    "wide": RandomizationConfig(
        object_mass=(0.2, 1.0),
        object_edge=(0.08, 0.12),  # +-20 %
        vehicle_mass=(0.85, 1.15),  # +-15 %
        thrust_scale=(0.85, 1.1),
        motor_time_constant=(0.028, 0.052),  # +-30 %
        action_latency=(0, 2),
        obs_noise_std=_NOISY_STATE,
        depth_dropout=0.02,
        depth_noise_std=0.005,  # m
    ),
    # evaluation: every env starts differently (the alternating task's fixed start otherwise
    # makes all envs of one friction play the same episode)
    "perturbed-start": RandomizationConfig(
        vehicle_start_xy=0.03,
        vehicle_start_yaw=math.radians(5.0),
        object_start_xy=0.03,
        object_start_yaw=math.radians(5.0),
    ),
    # shifted evaluation envs: one property fixed away from the nominal
    "light-cube": RandomizationConfig(object_mass=(0.3, 0.3)),
    "heavy-cube": RandomizationConfig(object_mass=(0.8, 0.8)),
    "weak-thrust": RandomizationConfig(thrust_scale=(0.9, 0.9)),
    "latency-2": RandomizationConfig(action_latency=(2, 2)),
    "noisy-obs": RandomizationConfig(obs_noise_std=_NOISY_STATE),
}


def randomization_profile(name: str) -> RandomizationConfig:
    """The named profile of RANDOMIZATION_PROFILES; an unknown name is a ValueError listing the
    known ones."""
    if name not in RANDOMIZATION_PROFILES:
        raise ValueError(
            f"unknown randomization profile {name!r}; choose one of "
            f"{', '.join(RANDOMIZATION_PROFILES)}"
        )
    return RANDOMIZATION_PROFILES[name]


def apply_randomization(config: EnvConfig, profile: str) -> EnvConfig:
    """`config` with the randomisation of the named profile (RANDOMIZATION_PROFILES) in place of
    its own; everything else unchanged. An unknown name is a ValueError listing the known ones."""
    return config.replace(randomization=randomization_profile(profile))
