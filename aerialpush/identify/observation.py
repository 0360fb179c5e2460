"""An observed push: the cube's pose over time and the vehicle's velocity commands, read from and
written to CSV or NPZ files, with the checks that make a bad file a one-line error."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

COLUMNS = ("time", "cube_x", "cube_y", "cube_yaw", "cmd_vx", "cmd_vy", "cmd_vz", "cmd_yaw_rate")
UNITS = ("s", "m", "m", "rad", "m/s", "m/s", "m/s", "rad/s")


class ObservationError(ValueError):
    """An observation that cannot be used; the message is one line naming the problem."""


@dataclass(frozen=True)
class PushObservation:
    """T samples of a push, in W (float64 tensors).

    time: [T] s, strictly increasing, from >= 0; the rollout starts at t = 0 with the cube at
        rest at the first sample's pose.
    cube: [T, 3] the cube's centre x, y (m) and yaw (rad).
    command: [T, 4] the vehicle's velocity set point (v_x, v_y, v_z m/s in the yaw frame, yaw
        rate rad/s, as `Simulator.command_velocity`), held from each sample's time to the next.
    """

    time: torch.Tensor
    cube: torch.Tensor
    command: torch.Tensor

    def __post_init__(self):
        check(self.time, self.cube, self.command)

    @classmethod
    def from_columns(cls, columns: dict[str, np.ndarray], source: str) -> PushObservation:
        missing = [name for name in COLUMNS if name not in columns]
        if missing:
            raise ObservationError(f"{source}: missing column(s) {', '.join(missing)}")
        try:
            data = {
                name: np.asarray(columns[name], dtype=np.float64).reshape(-1) for name in COLUMNS
            }
        except (TypeError, ValueError) as error:
            raise ObservationError(f"{source}: a column is not numeric ({error})") from None
        lengths = {len(v) for v in data.values()}
        if len(lengths) != 1:
            raise ObservationError(f"{source}: columns of different lengths {sorted(lengths)}")
        for name, values in data.items():
            if not np.isfinite(values).all():
                raise ObservationError(f"{source}: column {name} has non-finite values")
        table = torch.from_numpy(np.stack([data[name] for name in COLUMNS], 1))
        try:
            # contiguous columns (a strided time column slows torch.searchsorted, with a warning)
            return cls(
                table[:, 0].contiguous(), table[:, 1:4].contiguous(), table[:, 4:8].contiguous()
            )
        except ObservationError as error:
            raise ObservationError(f"{source}: {error}") from None

    def columns(self) -> dict[str, np.ndarray]:
        table = torch.cat([self.time[:, None], self.cube, self.command], 1).numpy()
        return {name: table[:, i] for i, name in enumerate(COLUMNS)}

    def displacement(self) -> float:
        """m, the largest distance of the cube's centre from its first position."""
        return float((self.cube[:, :2] - self.cube[:1, :2]).norm(dim=1).max())


def check(time: torch.Tensor, cube: torch.Tensor, command: torch.Tensor) -> None:
    """Raise ObservationError unless the shapes, values and times are usable."""
    if time.dim() != 1 or cube.shape != (len(time), 3) or command.shape != (len(time), 4):
        raise ObservationError(
            f"expected time [T], cube [T, 3], command [T, 4]; got {list(time.shape)}, "
            f"{list(cube.shape)}, {list(command.shape)}"
        )
    if len(time) < 2:
        raise ObservationError(f"needs at least 2 samples, got {len(time)}")
    for name, x in (("time", time), ("cube", cube), ("command", command)):
        if not torch.isfinite(x).all():
            raise ObservationError(f"{name} has non-finite values")
    if time[0] < 0 or not bool((time[1:] > time[:-1]).all()):
        raise ObservationError("time must start at >= 0 s and increase strictly")


def load_observation(path: Path) -> PushObservation:
    """Read a CSV (a header row naming `COLUMNS`, any order, extra columns ignored) or an NPZ
    (one array per name in `COLUMNS`)."""
    path = Path(path)
    if not path.is_file():
        raise ObservationError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as archive:
                columns = {name: archive[name] for name in archive.files}
        except (OSError, ValueError) as error:
            raise ObservationError(f"{path}: not a readable NPZ file ({error})") from None
    elif suffix == ".csv":
        with path.open(newline="") as handle:
            rows = list(csv.reader(row for row in handle if not row.startswith("#")))
        if not rows:
            raise ObservationError(f"{path}: empty file")
        header = [name.strip() for name in rows[0]]
        body = rows[1:]
        if any(len(row) != len(header) for row in body):
            raise ObservationError(
                f"{path}: rows with a different number of fields than the header"
            )
        columns = {}
        for i, name in enumerate(header):
            try:
                columns[name] = np.array([float(row[i]) for row in body], dtype=np.float64)
            except ValueError:
                if name in COLUMNS:
                    raise ObservationError(f"{path}: column {name} is not numeric") from None
    else:
        raise ObservationError(f"{path}: expected a .csv or .npz file")
    return PushObservation.from_columns(columns, str(path))


def save_observation(observation: PushObservation, path: Path) -> None:
    """Write `observation` as CSV (with a units comment line) or NPZ, by the path's suffix."""
    path = Path(path)
    columns = observation.columns()
    if path.suffix.lower() == ".npz":
        np.savez(path, **columns)
        return
    if path.suffix.lower() != ".csv":
        raise ObservationError(f"{path}: expected a .csv or .npz file")
    with path.open("w", newline="") as handle:
        handle.write(
            "# units: " + ", ".join(f"{c} {u}" for c, u in zip(COLUMNS, UNITS, strict=True)) + "\n"
        )
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        table = np.stack([columns[name] for name in COLUMNS], 1)
        writer.writerows([[repr(float(v)) for v in row] for row in table])
