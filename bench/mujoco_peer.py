"""MuJoCo peer benchmark for the caged-quadrotor cube-pushing scene.

Builds, in MuJoCo, the same scene as our batched Taichi simulator (floor, four walls, a static
table, a free 0.5 kg cube resting on it and a free 1 kg caged quadrotor with an arm and four
feet, driven by four rotor-thrust motors) and measures CPU throughput with
``mujoco.rollout.Rollout(nthread=threads).rollout(...)``: ``num_envs`` identical initial states
are rolled out open-loop for ``round(sim_seconds / substep_s)`` steps under a constant
hover-thrust control. One warm-up call precedes the timed call.

Reported numbers are summed over environments:
``physics_steps_per_s = num_envs * steps / wall`` and
``sim_seconds_per_wall_s = num_envs * steps * substep_s / wall``.

Self-contained (no project imports). Run ``python bench/mujoco_peer.py``.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco import rollout

GRAVITY = 9.81
VEHICLE_MASS = 1.0
HOVER_THRUST = VEHICLE_MASS * GRAVITY / 4.0  # ~2.45 N per rotor

# contype/conaffinity: vehicle parts (type 2) collide with the environment (type 1) but not with
# each other; environment geoms (object, table, floor, walls) collide with everything.
_ENV = 'contype="1" conaffinity="3"'
_VEH = 'contype="2" conaffinity="1"'

_XML = f"""
<mujoco model="aerialpush_peer">
  <compiler angle="radian"/>
  <option timestep="{{dt}}" gravity="0 0 -{GRAVITY}"/>
  <default>
    <geom condim="3" friction="0.5 0.005 0.0001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2.5 2.5 0.1" {_ENV}/>
    <geom name="wall_px" type="plane" pos="2.5 0 1" zaxis="-1 0 0" size="2.5 2.5 0.1" {_ENV}/>
    <geom name="wall_nx" type="plane" pos="-2.5 0 1" zaxis="1 0 0" size="2.5 2.5 0.1" {_ENV}/>
    <geom name="wall_py" type="plane" pos="0 2.5 1" zaxis="0 -1 0" size="2.5 2.5 0.1" {_ENV}/>
    <geom name="wall_ny" type="plane" pos="0 -2.5 1" zaxis="0 1 0" size="2.5 2.5 0.1" {_ENV}/>
    <geom name="table" type="box" pos="0 0 0.375" size="0.4 0.25 0.375" {_ENV}/>

    <body name="object" pos="-0.25 0 0.80">
      <freejoint name="object_free"/>
      <geom name="cube" type="box" size="0.05 0.05 0.05" mass="0.5" {_ENV}/>
    </body>

    <body name="vehicle" pos="-0.90 0 0.88">
      <freejoint name="vehicle_free"/>
      <inertial pos="0 0 0" mass="{VEHICLE_MASS}" diaginertia="0.011 0.011 0.020"/>
      <geom name="cage" type="box" size="0.18 0.18 0.06" {_VEH}/>
      <geom name="arm" type="capsule" size="0.012" fromto="0.18 0 -0.08 0.43 0 -0.08" {_VEH}/>
      <geom name="foot0" type="sphere" size="0.015" pos="0.10 0.10 -0.10" {_VEH}/>
      <geom name="foot1" type="sphere" size="0.015" pos="-0.10 0.10 -0.10" {_VEH}/>
      <geom name="foot2" type="sphere" size="0.015" pos="-0.10 -0.10 -0.10" {_VEH}/>
      <geom name="foot3" type="sphere" size="0.015" pos="0.10 -0.10 -0.10" {_VEH}/>
      <site name="rotor0" pos="0.13 0.13 0"/>
      <site name="rotor1" pos="-0.13 0.13 0"/>
      <site name="rotor2" pos="-0.13 -0.13 0"/>
      <site name="rotor3" pos="0.13 -0.13 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- body-z thrust with yaw reaction torque 0.01 N m per N; diagonal pairs share spin -->
    <motor name="m0" site="rotor0" gear="0 0 1 0 0 0.01" ctrllimited="true" ctrlrange="0 6"/>
    <motor name="m1" site="rotor1" gear="0 0 1 0 0 -0.01" ctrllimited="true" ctrlrange="0 6"/>
    <motor name="m2" site="rotor2" gear="0 0 1 0 0 0.01" ctrllimited="true" ctrlrange="0 6"/>
    <motor name="m3" site="rotor3" gear="0 0 1 0 0 -0.01" ctrllimited="true" ctrlrange="0 6"/>
  </actuator>
</mujoco>
"""


def build_model(substep_s: float) -> mujoco.MjModel:
    """Compile the scene with ``timestep = substep_s``."""
    return mujoco.MjModel.from_xml_string(_XML.replace("{dt}", repr(float(substep_s))))


def _initial_state(model: mujoco.MjModel) -> np.ndarray:
    """Full-physics state at the keyframe-free default pose (cube resting on the table)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state


def measure_mujoco(
    num_envs: int, substep_s: float, sim_seconds: float = 2.0, threads: int = 2
) -> dict:
    """Time ``num_envs`` hover rollouts of ``sim_seconds`` each on ``threads`` threads.

    Returns {"num_envs", "substep_s", "physics_steps_per_s", "sim_seconds_per_wall_s", "wall_s"}
    """
    model = build_model(substep_s)
    nstep = max(1, round(sim_seconds / substep_s))
    state0 = _initial_state(model)
    init = np.tile(state0, (num_envs, 1))
    # Constant hover control, broadcast to (num_envs, nstep, nu).
    ctrl = np.full((num_envs, nstep, model.nu), HOVER_THRUST)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    out_state = np.empty((num_envs, nstep, state0.size))
    out_sens = np.empty((num_envs, nstep, model.nsensordata))

    with rollout.Rollout(nthread=threads) as pool:

        def run() -> None:
            pool.rollout(
                model,
                datas,
                init,
                ctrl,
                nstep=nstep,
                state=out_state,
                sensordata=out_sens,
                skip_checks=False,
            )

        run()  # warm-up (thread pool spin-up, page faults on output buffers)
        t0 = time.perf_counter()
        run()
        wall = time.perf_counter() - t0

    return {
        "num_envs": num_envs,
        "substep_s": substep_s,
        "physics_steps_per_s": num_envs * nstep / wall,
        "sim_seconds_per_wall_s": num_envs * nstep * substep_s / wall,
        "wall_s": wall,
    }


def _sanity(substep_s: float = 0.002, seconds: float = 2.0) -> str:
    """One serial env: report vehicle/cube drift under hover control (should be small)."""
    model = build_model(substep_s)
    data = mujoco.MjData(model)
    data.ctrl[:] = HOVER_THRUST
    for _ in range(round(seconds / substep_s)):
        mujoco.mj_step(model, data)
    veh = data.body("vehicle").xpos
    obj = data.body("object").xpos
    return f"after {seconds:.1f}s: vehicle at {np.round(veh, 4)}, cube at {np.round(obj, 4)}"


if __name__ == "__main__":
    print(_sanity())
    for dt in (0.005, 0.002):
        for n in (64, 256, 1024):
            r = measure_mujoco(n, dt)
            print(
                f"mujoco {mujoco.__version__} dt={dt:.3f} envs={n:5d}: "
                f"{r['physics_steps_per_s']:12.0f} steps/s  "
                f"{r['sim_seconds_per_wall_s']:10.1f} sim-s/wall-s  wall={r['wall_s']:.3f}s"
            )
