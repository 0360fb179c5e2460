"""Differentiable simulation: rollouts whose trajectories are torch tensors connected to autograd.

`rollout_cube(initial_state, object_force, friction, object_mass)` simulates the object alone on
the table (no vehicle) and returns its [S + 1, N, 13] trajectory; `loss.backward()` gives the
gradients with respect to the initial state, every substep's external force, the friction and the
mass (the push's kernels below, without the vehicle).
`rollout_vehicle(initial_state, rotor_thrust, command, mode)` simulates the vehicle in free flight
(no contacts) and returns its states and rotor thrusts, differentiable in the initial state and
every substep's command (kernels/diff/vehicle.py). `rollout_push(vehicle_state, rotor_thrust,
object_state, command, friction, object_mass, object_force, mode)` simulates both, the arm pushing
the object on the table, and returns a `PushTrajectory` (vehicle [S + 1, N, 13], rotor thrusts
[S + 1, N, 4], object [S + 1, N, 13]) differentiable in every input (kernels/diff/push.py; its
contact solver's adjoint is written by hand, kernels/diff/solver.py, the rest is Taichi's reverse
mode). Gradients are checked against central differences in float64 (tests/diff/gradcheck.py);
in float32 the forward pass agrees with the simulator (1e-5 m over 200 substeps) and the push's
gradients agree with float64's within 1 %. `aerialpush identify` runs in float64.

What the gradient is where the dynamics is not smooth
----------------------------------------------------
The gradient is that of the discrete simulator (4 Gauss-Seidel sweeps per substep, as in the
forward solver), taken with the contact topology of each substep held fixed: which points box_box
produced, of which kind, in which order. Between topology changes the discrete map is piecewise
smooth and the gradient is exact (it matches central finite differences; tests/diff/test_rollouts.py).

- Stick / slip: the friction impulse is the Coulomb-disc projection of the sticking impulse.
  While sliding (the unprojected impulse outside the disc) it is mu * lambda_n along the slip
  direction, so d/d mu is lambda_n times that direction; while sticking it is the impulse that
  stops the contact and does not depend on mu (d/d mu = 0). At the boundary (|lambda_t| = mu
  lambda_n exactly) the one-sided derivatives differ; the branch taken by the forward pass gives
  the gradient (the `if` of the projection), a one-sided derivative. A cube sliding to rest stops
  inside one substep: the stopping distance is smooth in mu except when that substep changes.
- Contact onset and topology: a point enters the manifold when its gap falls below the contact
  margin (a speculative contact with bias = depth / dt) and carries impulse once the normal
  impulse max(., 0) turns positive. Neither the margin test nor the topology is differentiated:
  the gradient ignores the effect of a point appearing, vanishing or changing its place in the
  sweep order, and is exact on either side. Such a change can move the trajectory itself, not
  only its derivative: the 4 Gauss-Seidel sweeps do not converge, so another set or order of
  points ends at other impulses. Measured on the identify push (2.5 s, float64, no smoothing):
  between frictions 1e-6 apart near 0.27 the final cube x changes by 9.4e-7 m per step, and by
  2.3e-6 m more across one such change (mu 0.270046 to 0.270047); with smoothing 0.05 the
  largest departure in the same window was 1.4e-9 m. For finite-difference checks: a central
  difference of step h that straddles a jump J errs by about J / (2 h), so use steps well above
  J / |slope| (here h >= 1e-3 keeps that error near 1e-3 relative) or compare on either side of
  a change, and expect agreement only between changes.
- The normal impulse clamp max(lambda, 0) and the torsion clamp give one-sided derivatives at
  equality, like the friction projection.

Smoothing (`rollout_push(smoothing=tau)`, off by default, so the simulator's physics is
unchanged unless asked for): the normal clamp max(x, 0) becomes s softplus(x / s) with
s = tau m_n g dt, and the friction disc's projection lambda_t / max(r, 1) (r = |lambda_t| /
(mu lambda_n)) becomes lambda_t / smoothmax_tau(r, 1) (kernels/diff/solver.py); the twist clamp
stays hard. `rollout_cube` keeps the forward laws.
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
