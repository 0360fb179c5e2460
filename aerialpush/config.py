"""Frozen configuration dataclasses (SI units in field comments) and the training friction spread."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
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
