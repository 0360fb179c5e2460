"""Checkpointed reverse mode over a segmented rollout kernel (torch autograd).

A rollout of S substeps runs as segments of K = `kernels.segment` substeps: the forward pass keeps
only the packed state at every substep (the returned trajectory, which is also the set of
checkpoints); the backward pass reruns each segment forward from its first state, last segment
first, and then Taichi's reverse-mode kernels through it. The time-indexed Taichi fields are
therefore K + 1 substeps long whatever S is (memory bounded, and one compilation per (N, K)), at
the price of rerunning every segment but the last: the last one's fields still hold what the
forward pass left there unless another rollout of the same kernels ran in between (a version
count on the kernels object tells), so a rollout of S <= K substeps is not rerun at all.

The kernels object (e.g. `kernels.diff.push.PushRollout`) provides `num_envs`, `segment`,
`unsupported` (a per-env count of substeps outside what it differentiates) and the kernels
`load(state, inputs, params, steps)`, `run(steps, mode)` (the segment forward), `substep_grad(t,
mode)`, `trajectory(out, steps, grad)`, `seed(g, steps)` and `input_grads(inputs, params, steps)`.
"""

from __future__ import annotations

import torch

from aerialpush.diff.field_version import bump_version


def _segments(num_substeps: int, segment: int) -> list[tuple[int, int]]:
    return [(j, min(segment, num_substeps - j)) for j in range(0, num_substeps, segment)]


def _run_segment(kernels, states, inputs, params, start, steps, mode) -> int:
    """Load the segment's first state and run it forward; returns the envs' unsupported count."""
    kernels.load(
        states[start].contiguous(), inputs[start : start + steps].contiguous(), params, steps
    )
    kernels.run(steps, mode)
    return kernels.unsupported.to_torch()


class SegmentedRollout(torch.autograd.Function):
    """(state [N, D], inputs [S, N, C], params [N, P]) -> states [S + 1, N, D]."""

    @staticmethod
    def forward(ctx, state, inputs, params, kernels, mode: int, on_unsupported):
        state, inputs, params = (x.detach().contiguous() for x in (state, inputs, params))
        num_substeps = inputs.shape[0]
        states = torch.empty(num_substeps + 1, *state.shape, dtype=state.dtype)
        states[0] = state
        unsupported = torch.zeros(state.shape[0], dtype=torch.int64)
        for start, steps in _segments(num_substeps, kernels.segment):
            unsupported += _run_segment(kernels, states, inputs, params, start, steps, mode)
            segment = torch.empty(steps + 1, *state.shape, dtype=state.dtype)
            kernels.trajectory(segment, steps, 0)
            states[start + 1 : start + steps + 1] = segment[1:]
        if bool((unsupported > 0).any()):
            on_unsupported(unsupported)
        ctx.save_for_backward(states, inputs, params)
        ctx.kernels = kernels
        ctx.mode = mode
        ctx.version = bump_version(kernels)  # the fields now hold this rollout's last segment
        return states

    @staticmethod
    def backward(ctx, grad_states):
        states, inputs, params = ctx.saved_tensors
        kernels, mode = ctx.kernels, ctx.mode
        grad_states = grad_states.contiguous()
        grad_inputs = torch.zeros_like(inputs)
        grad_params = torch.zeros_like(params)
        carry = torch.zeros_like(states[0])  # adjoint of the next segment's first state
        for start, steps in reversed(_segments(inputs.shape[0], kernels.segment)):
            if start + steps < inputs.shape[0] or kernels.version != ctx.version:
                _run_segment(kernels, states, inputs, params, start, steps, mode)
                bump_version(kernels)  # the fields no longer hold the last segment
            seed = grad_states[start : start + steps + 1].clone()
            seed[0] = 0.0
            seed[steps] += carry
            kernels.seed(seed, steps)
            for t in reversed(range(steps)):
                kernels.substep_grad(t, mode)
            adjoint = torch.empty_like(seed)
            kernels.trajectory(adjoint, steps, 1)
            carry = adjoint[0]
            segment_inputs = torch.empty_like(inputs[start : start + steps])
            segment_params = torch.empty_like(params)
            kernels.input_grads(segment_inputs, segment_params, steps)
            grad_inputs[start : start + steps] = segment_inputs
            grad_params += segment_params
        return grad_states[0] + carry, grad_inputs, grad_params, None, None, None
