"""Integer codes shared by the kernels and the simulator layer (one definition each).

Body indices (VEHICLE, OBJECT, STATIC) live with the body struct in `bodies.py`.
"""

STATE_WIDTH = 13  # position 3, quaternion (w, x, y, z) 4, velocity 3, angular velocity 3 (all in W)
# the packed per-body state [.., 13]: name -> (first, end) column (the one definition of the layout)
STATE_FIELDS = {"pos": (0, 3), "quat": (3, 7), "vel": (7, 10), "omega": (10, 13)}

# contact flags, OR-ed over the substeps of one `advance` call
TOUCH_VEHICLE_OBJECT = 0
TOUCH_VEHICLE_TABLE = 1
TOUCH_VEHICLE_ROOM = 2  # floor, walls, ceiling
TOUCH_OBJECT_TABLE = 3
TOUCH_OBJECT_ROOM = 4
NUM_TOUCH_FLAGS = 5

# the shapes of one env that contacts are generated between (see scene.py)
BOX_TABLE = 0
BOX_OBJECT = 1
BOX_CAGE = 2
ROOM = 3
NUM_PLANES = 6  # floor, four walls, ceiling

# what a camera ray hit (render_shaded colours by it)
HIT_ROOM = 0
HIT_TABLE = 1
HIT_OBJECT = 2
HIT_CAGE = 3
HIT_CAPSULE = 4  # + capsule index: 4 arm, 5.. feet

# what the command of `World.advance` means
MODE_ACTION = 0  # command = paper action in [-1, 1]^4
MODE_VELOCITY = 1  # command = (v_x, v_y, v_z) in the yaw frame (m/s), yaw rate (rad/s)
MODE_THRUST = 2  # command = rotor thrusts (N)
