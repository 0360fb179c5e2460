"""The PNG of `aerialpush identify`: the observed cube trajectory beside the fitted one."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from aerialpush.atomic_io import write_figure_png  # noqa: E402
from aerialpush.identify.fit import IdentifyResult  # noqa: E402
from aerialpush.identify.observation import PushObservation  # noqa: E402


def plot_fit(
    observation: PushObservation, result: IdentifyResult, out: Path, truth: float | None = None
) -> None:
    """x(t) and y(t) of the cube (m) and the residuals (mm), observed (dots) and fitted (line)."""
    t = observation.time.numpy()
    seen = observation.cube.numpy()
    fit = result.fitted.numpy()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    title = f"mu = {result.friction:.4f} +- {result.friction_sigma:.4f}"
    if truth is not None:
        title += f" (true {truth:g})"
    for k, name in enumerate(("x", "y")):
        axes[0].plot(t, seen[:, k], ".", ms=2, alpha=0.5, label=f"observed {name}")
        axes[0].plot(t, fit[:, k], lw=1.2, label=f"fitted {name}")
        axes[1].plot(t, 1000 * (seen[:, k] - fit[:, k]), ".", ms=2, label=name)
    axes[0].set(xlabel="time (s)", ylabel="cube position (m, W)", title=title)
    axes[1].set(
        xlabel="time (s)",
        ylabel="observed - fitted (mm)",
        title=f"rms {1000 * result.rms_error:.2f} mm",
    )
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    write_figure_png(Path(out), fig)
