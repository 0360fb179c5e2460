"""TorchScript files of a `PolicyGraph` (`torch.jit.trace`): loadable with `torch.jit.load` in
Python or libtorch's `torch::jit::load` in C++, the graph's description as the extra file
`aerialpush.json`. torch marks TorchScript deprecated; the file format still loads in 2.13."""

from __future__ import annotations

import io
import json
import warnings

import torch

from aerialpush.export.policy_graph import PolicyGraph, tracing_context

EXTRA_FILE = "aerialpush.json"


def torchscript_bytes(graph: PolicyGraph, example_inputs: tuple[torch.Tensor, ...]) -> bytes:
    """The saved TorchScript module of `graph`, traced on `example_inputs` (the batch free)."""
    buffer = io.BytesIO()
    with warnings.catch_warnings(), tracing_context(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # check_trace would re-run and compare the trace; the file is checked by the caller
        traced = torch.jit.trace(graph.module, example_inputs, check_trace=False)
        torch.jit.save(traced, buffer, _extra_files={EXTRA_FILE: json.dumps(graph.file_metadata())})
    return buffer.getvalue()


def load_torchscript(data: bytes | str) -> tuple[torch.jit.ScriptModule, dict]:
    """(the module, its graph description) from a saved file's bytes or path."""
    extra = {EXTRA_FILE: ""}
    source = io.BytesIO(data) if isinstance(data, bytes) else data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(source, map_location="cpu", _extra_files=extra)
    return module, json.loads(extra[EXTRA_FILE])


def run_torchscript(module, inputs: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    """The module's outputs on `inputs`, always a tuple."""
    with torch.no_grad():
        out = module(*inputs)
    return out if isinstance(out, tuple) else (out,)
