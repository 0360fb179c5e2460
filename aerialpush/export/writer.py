"""`export_policy`: a checkpoint's greedy acting step written as an ONNX or TorchScript file,
checked against the agent it came from before it is written.

    result = export_policy(Path("runs/push"), Path("policy.onnx"))              # ONNX
    result = export_policy(Path("runs/push"), Path("policy.pt"), "torchscript")

The checkpoint is loaded as `aerialpush eval` loads it (`aerialpush.runs.checkpoint.load_agent`),
so the same files are accepted and the same errors raised. What the file computes:
aerialpush/export/policy_graph.py; what it expects at each control step: docs/deploy.md.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from aerialpush.atomic_io import check_writable, write_atomic
from aerialpush.export.policy_graph import PolicyGraph, policy_graph, sample_inputs
from aerialpush.runs.checkpoint import LATEST, load_agent, load_checkpoint, space_from_json

FORMATS = ("onnx", "torchscript")
ONNX_PACKAGES = ("onnx", "onnxruntime")
CHECK_ROWS = 3  # rows of the check inputs (the trace has 2: a free batch axis is checked too)
CHECK_TOLERANCE = 1e-4  # largest |file - agent| accepted on the check inputs


class ExportError(ValueError):
    """A policy that cannot be exported as asked (missing packages, an unsupported graph, a file
    that disagrees with its agent)."""


@dataclass(frozen=True)
class ExportResult:
    """What was written: the file, its format, the algorithm, the inputs' and outputs' shapes
    ("N" for the batch), the largest difference between the file and the agent on the check
    inputs, and the checkpoint's env steps."""

    path: Path
    format: str
    algo: str
    input_shapes: dict[str, list]
    output_shapes: dict[str, list]
    max_error: float
    env_steps: int


def require_onnx() -> None:
    """ExportError naming what to install where onnx or onnxruntime is missing."""
    missing = []
    for name in ONNX_PACKAGES:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise ExportError(
            f"ONNX export needs {' and '.join(missing)}, not installed: "
            "pip install 'aerialpush[export]' (or use --format torchscript)"
        )


def check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")


def load_policy_graph(checkpoint: Path) -> tuple[PolicyGraph, int]:
    """(the greedy acting step of a checkpoint file or run directory, its env steps);
    CheckpointError (a ValueError) for a file that is not a readable aerialpush checkpoint."""
    checkpoint = Path(checkpoint)
    payload = load_checkpoint(checkpoint)
    agent, config = load_agent(checkpoint)
    env_steps = int(payload.get("counters", {}).get("env_steps", 0))
    source = checkpoint / LATEST if checkpoint.is_dir() else checkpoint
    metadata = {
        "checkpoint": source.name,
        "env_steps": env_steps,
        "preset": config.preset,
        "control_dt": config.env.control_dt,
        "action_low": -1.0,
        "action_high": 1.0,
    }
    return policy_graph(agent, space_from_json(payload["obs_space"]), metadata), env_steps


def export_policy(checkpoint: Path, out: Path, fmt: str = "onnx") -> ExportResult:
    """Write the greedy acting step of `checkpoint` (a file or run directory) to `out` as `fmt`
    ("onnx" or "torchscript"), after running the file on check inputs and comparing it with
    the loaded agent. ValueError (CheckpointError, ExportError) naming any problem; nothing is
    written then."""
    check_format(fmt)
    if fmt == "onnx":
        require_onnx()
    out = Path(out)
    check_writable(out)
    graph, env_steps = load_policy_graph(checkpoint)
    try:
        if fmt == "onnx":
            from aerialpush.export.onnx_file import onnx_bytes

            data = onnx_bytes(graph, sample_inputs(graph, 2))
        else:
            from aerialpush.export.torchscript_file import torchscript_bytes

            data = torchscript_bytes(graph, sample_inputs(graph, 2))
    except Exception as e:  # the exporters raise many types; one message names the failure
        first_line = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ExportError(
            f"the {graph.algo} policy cannot be exported to {fmt}: {first_line}"
        ) from None
    max_error = check_file(graph, data, fmt)
    write_atomic(out, data)
    return ExportResult(
        out, fmt, graph.algo, graph.input_shapes, graph.output_shapes, max_error, env_steps
    )


def check_file(graph: PolicyGraph, data: bytes, fmt: str) -> float:
    """The largest |file - agent| over every output on `CHECK_ROWS` rows of sample inputs;
    ExportError above `CHECK_TOLERANCE` (or for outputs of other shapes)."""
    inputs = sample_inputs(graph, CHECK_ROWS, seed=1)
    expected = graph.run(inputs)
    if fmt == "onnx":
        from aerialpush.export.onnx_file import onnx_session, run_onnx

        got = run_onnx(onnx_session(data), inputs)
    else:
        from aerialpush.export.torchscript_file import load_torchscript, run_torchscript

        got = run_torchscript(load_torchscript(data)[0], inputs)
    max_error = 0.0
    for name, want, have in zip(graph.output_names, expected, got, strict=True):
        if tuple(want.shape) != tuple(have.shape):
            raise ExportError(
                f"the exported {name} has shape {tuple(have.shape)}, the agent's {tuple(want.shape)}"
            )
        max_error = max(max_error, float((want.float() - have.float()).abs().max()))
    if not max_error <= CHECK_TOLERANCE:
        raise ExportError(
            f"the exported file disagrees with the agent by {max_error:.3g} (> {CHECK_TOLERANCE:g})"
        )
    return max_error
