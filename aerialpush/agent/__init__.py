"""DreamerV3 in PyTorch (Hafner et al. 2023/2025). Sees observation/action specs and tensors only:
nothing here imports the env, the kernels or the command line."""
