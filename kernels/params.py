"""The numbers a `World` is compiled with (SI units), built by `aerialpush` from assets/config."""

from dataclasses import dataclass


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
    k_vel: tuple[float, float, float]  # 1/s
    k_rot: tuple[float, float, float]  # N m / rad
    k_omega: tuple[float, float, float]  # N m s / rad
    max_tilt: float  # rad
    speed_xy: float  # m/s
    speed_z: float  # m/s
    heading_max: float  # rad
    yaw_rate_max: float  # rad/s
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
    # solver
    substep: float  # s
    solver_iterations: int
    baumgarte: float  # fraction of the penetration removed per substep
    penetration_slop: float  # m, allowed resting penetration
    max_depenetration_speed: float  # m/s, cap on the push-out velocity
    contact_margin: float  # m, gaps below this become speculative contacts
    max_contacts: int  # per env
