"""Scene, vehicle and camera parameters (SI units), read at start-up by `aerialpush.sim.assets`."""
