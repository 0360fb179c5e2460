"""ONNX files of a `PolicyGraph`: the trace (torch's TorchScript-based exporter, which needs
neither onnxscript nor torch.export), the graph's description as metadata, and a runner on
onnxruntime's CPU provider. Needs the `export` extra (onnx, onnxruntime)."""

from __future__ import annotations

import io
import json
import warnings

import numpy as np
import torch

from aerialpush.export.policy_graph import PolicyGraph, tracing_context

OPSET = 17  # LayerNormalization is an ONNX op from 17 on
METADATA_KEY = "aerialpush"  # metadata_props entry: the graph's description as JSON
BATCH_AXIS = "N"


def onnx_bytes(graph: PolicyGraph, example_inputs: tuple[torch.Tensor, ...]) -> bytes:
    """The serialised ONNX model of `graph`, traced on `example_inputs`, the batch axis free,
    its `file_metadata()` as the `aerialpush` metadata entry; checked by onnx's checker."""
    import onnx

    names = (*graph.input_names, *graph.output_names)
    buffer = io.BytesIO()
    with warnings.catch_warnings(), tracing_context(), torch.no_grad():
        # the exporter is chosen on purpose (dynamo=False); its deprecation notice and the
        # tracer's notes on constants (the normaliser's statistics, shapes) are not news here
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(
            graph.module,
            example_inputs,
            buffer,
            dynamo=False,
            opset_version=OPSET,
            input_names=list(graph.input_names),
            output_names=list(graph.output_names),
            dynamic_axes={name: {0: BATCH_AXIS} for name in names},
        )
    model = onnx.load_from_string(buffer.getvalue())
    model.producer_name = "aerialpush"
    model.doc_string = f"aerialpush {graph.algo} policy step (docs/deploy.md)"
    entry = model.metadata_props.add()
    entry.key = METADATA_KEY
    entry.value = json.dumps(graph.file_metadata())
    onnx.checker.check_model(model)
    return model.SerializeToString()


def onnx_session(model: bytes | str, threads: int = 1):
    """An onnxruntime InferenceSession on the CPU with `threads` intra-op threads, from a
    serialised model or a file path."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])


def onnx_metadata(session) -> dict:
    """The graph description an exported file carries (`PolicyGraph.file_metadata()`)."""
    return json.loads(session.get_modelmeta().custom_metadata_map[METADATA_KEY])


def run_onnx(session, inputs: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    """The session's outputs on torch inputs (in the graph's input order), as torch tensors."""
    feed = {
        meta.name: np.ascontiguousarray(value.detach().cpu().numpy())
        for meta, value in zip(session.get_inputs(), inputs, strict=True)
    }
    return tuple(torch.from_numpy(out) for out in session.run(None, feed))
