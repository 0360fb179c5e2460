"""Differentiable simulation: rollouts whose trajectories are torch tensors connected to autograd.

`rollout_cube(initial_state, object_force, friction, object_mass)` simulates the object alone on
the table (no vehicle) and returns its [S + 1, N, 13] trajectory; `loss.backward()` gives the
gradients with respect to the initial state, every substep's external force, the friction and the
mass, through Taichi's reverse-mode kernels over time-indexed state (kernels/diff_cube.py).
`rollout_vehicle(initial_state, rotor_thrust, command, mode)` simulates the vehicle in free flight
(no contacts) and returns its states and rotor thrusts, differentiable in the initial state and
every substep's command (kernels/diff_vehicle.py). `rollout_push(vehicle_state, rotor_thrust,
object_state, command, friction, object_mass, object_force, mode)` simulates both, the arm pushing
the object on the table, and returns a `PushTrajectory` (vehicle [S + 1, N, 13], rotor thrusts
[S + 1, N, 4], object [S + 1, N, 13]) differentiable in every input (kernels/diff_push.py).
Gradients are checked against central differences in float64 (tests/diff_gradcheck.py); in
float32 the forward pass agrees with the simulator (1e-5 m over 200 substeps), but through the
arm contact Taichi 1.7.4's reverse mode gives some float32 adjoints as exactly zero (the object's
angular velocity), so gradient-based work (`aerialpush identify`) runs in float64.

What the gradient is where the dynamics is not smooth
----------------------------------------------------
The gradient is that of the discrete simulator (4 Gauss-Seidel sweeps per substep, as in the
forward solver), taken with the contact topology of each substep held fixed: which points box_box
produced, of which kind, in which order. Between topology changes the discrete map is piecewise
smooth and the gradient is exact (it matches central finite differences; tests/test_diff_rollouts.py).

- Stick / slip: the friction impulse is the Coulomb-disc projection of the sticking impulse.
  While sliding (the unprojected impulse outside the disc) it is mu * lambda_n along the slip
  direction, so d/d mu is lambda_n times that direction; while sticking it is the impulse that
  stops the contact and does not depend on mu (d/d mu = 0). At the boundary (|lambda_t| = mu
  lambda_n exactly) the one-sided derivatives differ; the branch taken by the forward pass gives
  the gradient (the `if` of the projection), a one-sided derivative. A cube sliding to rest stops
  inside one substep: the stopping distance is smooth in mu except when that substep changes.
- Contact onset: a point enters the manifold when its gap falls below the contact margin (a
  speculative contact with bias = depth / dt) and carries impulse once the normal impulse
  max(., 0) turns positive. Neither the margin test nor the topology is differentiated: the
  gradient ignores the effect of a point appearing or vanishing (a jump in the trajectory's
  derivative, not in the trajectory), and is exact on either side.
- The normal impulse clamp max(lambda, 0) and the torsion clamp give one-sided derivatives at
  equality, like the friction projection.

Smoothing (off by default, not yet implemented): the place for it is the friction projection
(`kernels/diff_topology.project_to_cone`) and the normal clamp in `CubeRollout._solve`, where a
temperature would replace the hard projection by a soft one (e.g. lambda_t * limit /
softmax_T(|lambda_t|, limit)) and max(., 0) by a softplus; at temperature 0 they are the forward
laws, so the simulator's physics is unchanged unless smoothing is asked for.
"""

from aerialpush.diff.cube import cube_rollout_kernels, rollout_cube
from aerialpush.diff.push import PushTrajectory, push_rollout_kernels, rollout_push
from aerialpush.diff.vehicle import rollout_vehicle, vehicle_rollout_kernels

__all__ = [
    "PushTrajectory",
    "cube_rollout_kernels",
    "push_rollout_kernels",
    "rollout_cube",
    "rollout_push",
    "rollout_vehicle",
    "vehicle_rollout_kernels",
]
