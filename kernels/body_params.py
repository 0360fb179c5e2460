"""`BodyParams`: the physical parameters that may differ between envs, in per-env fields.

The inverse masses and inverse principal inertias of the vehicle and the object, their masses as
ratios to the nominal ones, the object's half extents, the rotors' first-order lag per substep and
the rotors' thrust scale. `WorldParams` keeps their nominal values: a new `BodyParams` holds those
in every env (`load_nominal`), and `load` writes new ones for some envs from one packed array,
laid out as `COLUMNS` says, without recompiling anything.
"""

from .backend import ti
from .bodies import OBJECT, VEHICLE
from .geometry import vec3
from .params import WorldParams

# the packed per-env row [.., WIDTH]: name -> (first, end) column
COLUMNS = {
    "inv_mass": (0, 2),  # 1/kg, (vehicle, object)
    "vehicle_inv_inertia": (2, 5),  # 1/(kg m^2), principal, about B
    "object_inv_inertia": (5, 8),  # 1/(kg m^2), principal
    "vehicle_mass_ratio": (8, 9),  # m / m_0 (the inertia scales with it)
    "vehicle_inv_mass_ratio": (9, 10),  # m_0 / m
    "object_inv_mass_ratio": (10, 11),  # m_0 / m
    "object_half": (11, 14),  # m, the object box's half extents
    "motor_alpha": (14, 15),  # 1 - exp(-substep / motor time constant)
    "thrust_scale": (15, 16),  # produced thrust / the motors' thrust state (1: nominal)
}
WIDTH = 16


@ti.data_oriented
class BodyParams:
    """Per-env body parameters of `num_envs` worlds; nominal (`params`) until `load`ed.

    Fields: inv_mass [N, 2] (body VEHICLE or OBJECT; 1/kg) and inv_inertia [N, 2] vec3 (the
    inverse principal inertia, 1/(kg m^2)), read by the contact solver; vehicle_mass_ratio,
    vehicle_inv_mass_ratio, object_inv_mass_ratio [N] (mass over nominal mass and its inverse);
    object_half [N] vec3 (m); motor_alpha [N] (1 - exp(-dt / tau) per substep); thrust_scale [N]
    (the rotors' thrust is this times the motors' state).

    The kernels read them through the functions below, and only in a world compiled with
    `WorldParams.per_env_bodies`; otherwise those give the compile-time constants, so that a
    world without per-env bodies computes exactly what it did before they existed (under fast
    math the compiler folds and reorders arithmetic with constants, and the same expressions on
    values read from fields round differently in the last bits).
    """

    def __init__(self, num_envs: int, params: WorldParams):
        n = num_envs
        self.num_envs = n
        self.p = params
        self.nominal_motor_alpha = params.motor_alpha()
        self.inv_mass = ti.field(float, shape=(n, 2))
        self.inv_inertia = ti.Vector.field(3, float, shape=(n, 2))
        self.vehicle_mass_ratio = ti.field(float, shape=n)
        self.vehicle_inv_mass_ratio = ti.field(float, shape=n)
        self.object_inv_mass_ratio = ti.field(float, shape=n)
        self.object_half = ti.Vector.field(3, float, shape=n)
        self.motor_alpha = ti.field(float, shape=n)
        self.thrust_scale = ti.field(float, shape=n)
        self.load_nominal()

    @ti.kernel
    def load_nominal(self):
        """WorldParams' values in every env."""
        alpha = ti.static(self.nominal_motor_alpha)
        for i_b in range(self.num_envs):
            self.inv_mass[i_b, VEHICLE] = 1.0 / self.p.vehicle_mass
            self.inv_mass[i_b, OBJECT] = 1.0 / self.p.object_mass
            self.inv_inertia[i_b, VEHICLE] = 1.0 / ti.Vector(self.p.vehicle_inertia)
            self.inv_inertia[i_b, OBJECT] = 1.0 / ti.Vector(self.p.object_inertia)
            self.vehicle_mass_ratio[i_b] = 1.0
            self.vehicle_inv_mass_ratio[i_b] = 1.0
            self.object_inv_mass_ratio[i_b] = 1.0
            self.object_half[i_b] = ti.Vector(self.p.object_half)
            self.motor_alpha[i_b] = alpha
            self.thrust_scale[i_b] = 1.0

    @ti.kernel
    def load(self, values: ti.types.ndarray(), mask: ti.types.ndarray()):
        """Rows of values [N, WIDTH] (laid out as COLUMNS) where mask [N] != 0."""
        for i_b in range(self.num_envs):
            if mask[i_b] != 0:
                for k in ti.static(range(2)):
                    self.inv_mass[i_b, k] = values[i_b, k]
                self.inv_inertia[i_b, VEHICLE] = _vec3(values, i_b, 2)
                self.inv_inertia[i_b, OBJECT] = _vec3(values, i_b, 5)
                self.vehicle_mass_ratio[i_b] = values[i_b, 8]
                self.vehicle_inv_mass_ratio[i_b] = values[i_b, 9]
                self.object_inv_mass_ratio[i_b] = values[i_b, 10]
                self.object_half[i_b] = _vec3(values, i_b, 11)
                self.motor_alpha[i_b] = values[i_b, 14]
                self.thrust_scale[i_b] = values[i_b, 15]


@ti.func
def _vec3(values: ti.template(), i_b, first: ti.template()):
    return vec3(values[i_b, first], values[i_b, first + 1], values[i_b, first + 2])


# ---------------------------------------------------------------------- what the kernels read
# `world`: a World (or anything with its `p` and `body_params`); each returns the compile-time
# constant unless the world was compiled with per-env bodies.


@ti.func
def object_half(world: ti.template(), i_b):
    """Env i_b's object half extents (m)."""
    half = ti.Vector(world.p.object_half)
    if ti.static(world.p.per_env_bodies):
        half = world.body_params.object_half[i_b]
    return half


@ti.func
def inv_mass(world: ti.template(), i_b, body: ti.template()):
    """1 / mass (1/kg) of env i_b's body (VEHICLE or OBJECT)."""
    inv = 1.0 / (world.p.vehicle_mass if ti.static(body == VEHICLE) else world.p.object_mass)
    if ti.static(world.p.per_env_bodies):
        inv = world.body_params.inv_mass[i_b, body]
    return inv


@ti.func
def inv_inertia(world: ti.template(), i_b, body: ti.template()):
    """Inverse principal inertia (1/(kg m^2)) of env i_b's body (VEHICLE or OBJECT)."""
    nominal = world.p.vehicle_inertia if ti.static(body == VEHICLE) else world.p.object_inertia
    inv = 1.0 / ti.Vector(nominal)
    if ti.static(world.p.per_env_bodies):
        inv = world.body_params.inv_inertia[i_b, body]
    return inv


@ti.func
def vehicle_factors(world: ti.template(), i_b):
    """Env i_b's (motor_alpha, vehicle mass / nominal, its inverse, thrust scale)."""
    alpha, ratio, inv_ratio, scale = ti.static(world.p.motor_alpha()), 1.0, 1.0, 1.0
    if ti.static(world.p.per_env_bodies):
        bp = world.body_params
        alpha, ratio = bp.motor_alpha[i_b], bp.vehicle_mass_ratio[i_b]
        inv_ratio, scale = bp.vehicle_inv_mass_ratio[i_b], bp.thrust_scale[i_b]
    return alpha, ratio, inv_ratio, scale


@ti.func
def object_inv_mass_ratio(world: ti.template(), i_b):
    """Env i_b's nominal object mass / its mass."""
    ratio = 1.0
    if ti.static(world.p.per_env_bodies):
        ratio = world.body_params.object_inv_mass_ratio[i_b]
    return ratio
