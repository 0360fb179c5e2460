"""The numbers a `World` is compiled with (SI units), built by `aerialpush` from assets/config.

The groups that one kernel function reads together travel as one object (`ActionScale`,
`ControllerGains`, `SolverParams`), passed to `ti.func`s as a `ti.template()`: their fields are
compile-time constants, exactly as if each had been passed on its own.
"""

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ActionScale:
    """The paper's action mapping (eq. 1-4): a in [-1, 1]^4 -> yaw-frame velocity command."""

    speed_xy: float  # m/s, at a_0 = 1
    speed_z: float  # m/s, at |a_2| = 1
    heading_max: float  # rad, at |a_1| = 1
    yaw_rate_max: float  # rad/s, at |a_3| = 1


@dataclass(frozen=True)
class ControllerGains:
    """Gains and tilt limit of the Lee velocity controller."""

    k_vel: tuple[float, float, float]  # 1/s
    k_rot: tuple[float, float, float]  # N m / rad
    k_omega: tuple[float, float, float]  # N m s / rad
    max_tilt: float  # rad
    tan_max_tilt: float = field(init=False)  # tan(max_tilt), a field so every backend reads it

    def __post_init__(self):
        object.__setattr__(self, "tan_max_tilt", math.tan(self.max_tilt))


@dataclass(frozen=True)
class SolverParams:
    """Time step and sequential-impulse contact solver settings."""

    substep: float  # s
    iterations: int  # solver sweeps per substep
    baumgarte: float  # fraction of the penetration removed per substep
    penetration_slop: float  # m, allowed resting penetration
    max_depenetration_speed: float  # m/s, cap on the push-out velocity
    contact_margin: float  # m, gaps below this become speculative contacts
    max_contacts: int  # per env


@dataclass(frozen=True)
class WorldParams:
    """Geometry, inertia, actuator, controller and solver constants of one batch of worlds."""

    # room and table
    room_half_size: float  # m
    ceiling: float  # m
    gravity: float  # m/s^2
    table_half: tuple[float, float, float]  # m, solid box centred at (0, 0, table_half[2])
    # object
    object_half: tuple[float, float, float]  # m
    object_mass: float  # kg
    object_inertia: tuple[float, float, float]  # kg m^2, principal
    # vehicle
    vehicle_mass: float  # kg
    vehicle_inertia: tuple[float, float, float]  # kg m^2, principal
    cage_half: tuple[float, float, float]  # m
    arm_start: tuple[float, float, float]  # m, in B
    arm_end: tuple[float, float, float]  # m, in B
    arm_radius: float  # m
    feet: tuple[tuple[float, float, float], ...]  # m, in B
    foot_radius: float  # m
    alloc: tuple[tuple[float, ...], ...]  # 4x4: rotor thrusts -> (thrust, torque_x, _y, _z)
    alloc_inv: tuple[tuple[float, ...], ...]  # 4x4 inverse
    motor_time_constant: float  # s
    thrust_min: float  # N per rotor
    thrust_max: float  # N per rotor
    # controller and action
    controller: ControllerGains
    action: ActionScale
    # camera
    camera_position: tuple[float, float, float]  # m, in B
    camera_pitch_down: float  # rad
    camera_hfov: float  # rad
    camera_near: float  # m
    camera_far: float  # m
    # friction of the fixed pairs
    mu_vehicle_object: float
    mu_vehicle_static: float
    mu_object_static: float
    # time step and contact solver
    solver: SolverParams
    # False: the masses, inertias, object size, motor lag and thrust scale above are compile-time
    # constants in every env. True: each env's are read from per-env fields (body_params.py),
    # which start at the values above and change without recompiling.
    per_env_bodies: bool = False

    def room_planes(self) -> tuple[tuple[float, float, float, float], ...]:
        """The room's NUM_PLANES planes (nx, ny, nz, d), n.x + d >= 0 inside: floor, the walls
        at x = +-s and y = +-s, the ceiling."""
        s, top = self.room_half_size, self.ceiling
        return (
            (0.0, 0.0, 1.0, 0.0),
            (1.0, 0.0, 0.0, -s),
            (-1.0, 0.0, 0.0, -s),
            (0.0, 1.0, 0.0, -s),
            (0.0, -1.0, 0.0, -s),
            (0.0, 0.0, -1.0, -top),
        )

    def vehicle_capsules(self) -> tuple[tuple[tuple[float, ...], tuple[float, ...], float], ...]:
        """The vehicle's capsules (end a in B m, end b in B m, radius m): the arm, then the feet
        (spheres: a = b)."""
        arm = ((self.arm_start, self.arm_end, self.arm_radius),)
        return arm + tuple((f, f, self.foot_radius) for f in self.feet)

    def vehicle_radius(self) -> float:
        """m: the bounding sphere about B's origin of every vehicle shape (the cage's corners,
        the capsules' ends plus their radius), the broad phase's bound."""
        corners = [
            (sx * self.cage_half[0], sy * self.cage_half[1], sz * self.cage_half[2])
            for sx in (-1, 1)
            for sy in (-1, 1)
            for sz in (-1, 1)
        ]
        reach = [math.dist((0, 0, 0), c) for c in corners]
        reach += [
            math.dist((0, 0, 0), e) + r for a, b, r in self.vehicle_capsules() for e in (a, b)
        ]
        return max(reach)

    def motor_alpha(self) -> float:
        """The rotors' first-order lag per substep: 1 - exp(-dt / tau)."""
        return 1.0 - math.exp(-self.solver.substep / self.motor_time_constant)
