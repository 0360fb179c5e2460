"""Proximal Policy Optimisation (Schulman et al. 2017) in PyTorch, state observations only: GAE,
the clipped surrogate objective with optional value clipping, observation and reward
normalisation, a Gaussian policy whose samples are clamped to the env's [-1, 1] actions. Sees
observation/action specs and tensors only: nothing here imports the env, the kernels or the
command line."""
