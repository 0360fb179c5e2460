"""Trained policies as files for a controller outside this package: a checkpoint's greedy acting
step (the observation normaliser included, the recurrent state of DreamerV3 explicit) traced into
ONNX or TorchScript (`aerialpush export`, docs/deploy.md).

policy_graph: the acting step as a torch module; onnx_file, torchscript_file: the two formats;
writer: `export_policy`, from a checkpoint to a checked file.
"""
