"""Time-indexed kernels for reverse-mode differentiation: state `x[t + 1, i_b] = f(x[t, i_b])`,
one substep per launch, over the forward step's laws (`dynamics`, `scene`, `collide`).

push.py runs the vehicle, its arm and the cube with contacts (the cube alone with the vehicle
left out); vehicle.py the vehicle in free flight; solver.py is their contact solver, whose
sweeps' adjoint is written by hand; topology.py the object-table contact points as closed-form
functions of the poses.
"""
