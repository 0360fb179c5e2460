"""What the machine's processor offers that a config's "auto" settings depend on."""

from __future__ import annotations

from pathlib import Path

NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")  # x86 instructions with bfloat16 dot products


def native_bf16(device: str) -> bool:
    """Whether `device` ("cpu" or "cuda") multiplies bfloat16 matrices natively: on the CPU, an
    x86 processor with AVX-512 BF16 or AMX (elsewhere torch emulates bfloat16, slower than
    float32); on CUDA, a GPU that torch reports as supporting bfloat16."""
    if device == "cuda":
        import torch

        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:  # not Linux: no way to tell here, so not assumed
        return False
    flags = next((line for line in text.splitlines() if line.startswith("flags")), "")
    return any(flag in flags.split() for flag in NATIVE_BF16_FLAGS)
