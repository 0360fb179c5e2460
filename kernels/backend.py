"""The kernel language: Taichi (the default and the tested path), or its fork Quadrants.

Every kernel module imports `ti` from here instead of `taichi`. Quadrants (`pip install
aerialpush[quadrants]`), the fork Genesis maintains, keeps Taichi's Python API; it is chosen by the
environment variable AERIALPUSH_KERNEL_BACKEND=quadrants before the first import of `kernels`, since
a process can hold only one kernel runtime. Anything else than "taichi" or "quadrants" is an error.
"""

import os

BACKENDS = ("taichi", "quadrants")
NAME = os.environ.get("AERIALPUSH_KERNEL_BACKEND", "taichi").strip().lower() or "taichi"

if NAME == "taichi":
    import taichi as ti
elif NAME == "quadrants":
    try:
        import quadrants as ti
    except ImportError as error:
        raise ImportError(
            "AERIALPUSH_KERNEL_BACKEND=quadrants needs the quadrants package: "
            "pip install aerialpush[quadrants]"
        ) from error
else:
    raise ImportError(
        f"AERIALPUSH_KERNEL_BACKEND must be one of {', '.join(BACKENDS)}, got {NAME!r}"
    )

__all__ = ["BACKENDS", "NAME", "ti"]


def params_arg(cls: type):
    """The annotation of a `ti.func` parameter that receives a frozen params dataclass (params.py).

    Taichi takes such an argument as a `ti.template()`; Quadrants flattens dataclass arguments
    into their fields and matches them only against a parameter annotated with the dataclass.
    """
    return cls if NAME == "quadrants" else ti.template()
