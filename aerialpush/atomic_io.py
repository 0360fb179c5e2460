"""Output files that are either complete or absent: atomic writes through a temporary file and a
rename, and an early check that an output path can be written."""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path


def check_writable(path: Path) -> None:
    """Raise ValueError naming the problem if `path` cannot be written (checked before a run)."""
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"directory {parent} is not writable")
    if path.is_dir():
        raise ValueError(f"{path} is a directory")


def write_atomic(path: Path, data: bytes) -> None:
    """Write through a temporary file in the same directory and a rename: a reader never sees
    half a file, and a failed write leaves nothing behind."""
    fd, tmp = tempfile.mkstemp(
        dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp"
    )
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: Path, payload: dict) -> None:
    write_atomic(path, json.dumps(payload, indent=2).encode())


def figure_png(fig, dpi: int = 90) -> bytes:
    """A matplotlib figure rendered to PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    return buffer.getvalue()


def write_figure_png(path: Path, fig, dpi: int = 90) -> None:
    """Render a matplotlib figure to PNG, close it and write the file atomically."""
    write_atomic(Path(path), figure_png(fig, dpi))
