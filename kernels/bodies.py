"""The two rigid bodies of one env as a local value (`Bodies`), and access by body index.

Kernels load an env's bodies from the fields once, advance them through all substeps as local
values and store them back once: Taichi fields are global memory, and without its advanced IR
optimisation every field access is a separate load or store, which made the contact solver
several times slower than the arithmetic it does.
"""

from .backend import ti
from .geometry import mat3, vec3, vec4

VEHICLE = 0
OBJECT = 1
STATIC = -1  # the table, floor, walls and ceiling

# position (m), unit quaternion (w, x, y, z), velocity (m/s), angular velocity (rad/s), all in W;
# rot: body to W; inv_inertia: inverse inertia tensor in W
Body = ti.types.struct(pos=vec3, quat=vec4, vel=vec3, omega=vec3, rot=mat3, inv_inertia=mat3)
Bodies = ti.types.struct(vehicle=Body, object=Body)


@ti.func
def body(bodies, k):
    """Body k (VEHICLE or OBJECT)."""
    out = bodies.object
    if k == VEHICLE:
        out = bodies.vehicle
    return out


@ti.func
def velocity(bodies, k):
    """(velocity, angular velocity) of body k; zero for STATIC."""
    v = vec3(0.0, 0.0, 0.0)
    w = vec3(0.0, 0.0, 0.0)
    if k == VEHICLE:
        v, w = bodies.vehicle.vel, bodies.vehicle.omega
    elif k == OBJECT:
        v, w = bodies.object.vel, bodies.object.omega
    return v, w


@ti.func
def add_velocity(bodies, k, dv: vec3, dw: vec3):
    """bodies with (dv, dw) added to body k's velocities (nothing for STATIC)."""
    out = bodies
    if k == VEHICLE:
        out.vehicle.vel += dv
        out.vehicle.omega += dw
    elif k == OBJECT:
        out.object.vel += dv
        out.object.omega += dw
    return out
