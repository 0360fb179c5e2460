"""`aerialpush identify`'s observation files and bad input: each problem is a one-line error and,
through the CLI, exit code 2 (no simulation needed)."""

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from aerialpush.cli import app
from aerialpush.identify import (
    COLUMNS,
    ObservationError,
    PushObservation,
    PushProfile,
    load_observation,
    save_observation,
)


def _observation(samples: int = 20, moved: float = 0.1) -> PushObservation:
    profile = PushProfile()
    time = torch.arange(samples, dtype=torch.float64) * 0.01
    cube = torch.zeros(samples, 3, dtype=torch.float64)
    cube[:, 0] = -0.25 + moved * time / time[-1]
    return PushObservation(time, cube, profile.command_at(time))


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_an_observation_round_trips_through_its_file(tmp_path, suffix):
    observation = _observation()
    path = tmp_path / f"push{suffix}"
    save_observation(observation, path)
    loaded = load_observation(path)
    for name in ("time", "cube", "command"):
        assert torch.equal(getattr(loaded, name), getattr(observation, name))


def _write_csv(path, columns: dict):
    names = list(columns)
    rows = zip(*columns.values(), strict=True)
    path.write_text(",".join(names) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))


def _columns(samples: int = 5) -> dict:
    return {name: [0.01 * i for i in range(samples)] for name in COLUMNS}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda c: c.pop("cube_yaw"), "missing column"),
        (lambda c: c["cube_x"].__setitem__(2, float("nan")), "cube_x has non-finite"),
        (lambda c: c["time"].__setitem__(3, 0.0), "increase strictly"),
        (lambda c: [v.__delitem__(slice(1, None)) for v in c.values()], "at least 2 samples"),
    ],
)
def test_a_bad_csv_is_a_one_line_error(tmp_path, change, message):
    columns = _columns()
    change(columns)
    path = tmp_path / "bad.csv"
    _write_csv(path, columns)
    with pytest.raises(ObservationError, match=message) as error:
        load_observation(path)
    assert "\n" not in str(error.value)


def test_a_missing_file_and_a_wrong_suffix_are_errors(tmp_path):
    with pytest.raises(ObservationError, match="no such file"):
        load_observation(tmp_path / "absent.csv")
    path = tmp_path / "push.txt"
    path.write_text("time\n0\n")
    with pytest.raises(ObservationError, match=r"\.csv or \.npz"):
        load_observation(path)


def test_a_npz_with_missing_arrays_is_an_error(tmp_path):
    path = tmp_path / "push.npz"
    np.savez(path, time=np.arange(3.0), cube_x=np.zeros(3))
    with pytest.raises(ObservationError, match="missing column"):
        load_observation(path)


def test_a_cube_that_never_moves_is_unidentifiable():
    from aerialpush.identify import identify

    with pytest.raises(ObservationError, match="unidentifiable"):
        identify(_observation(moved=0.0005))


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "one of them"),
        (["absent.csv"], "no such file"),
        (["--simulate", "0.3", "x.csv"], "one of them"),
        (["--simulate", "-0.1"], "--simulate must be"),
        (["--simulate", "0.3", "--noise", "-1"], "--noise must be"),
        (["--simulate", "0.3", "--noise", "nan"], "--noise must be"),
        (["--simulate", "0.3", "--simulate-mass", "0"], "--simulate-mass"),
        (["x.csv", "--trials", "3"], "--trials"),
    ],
)
def test_cli_bad_input_exits_2(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["identify", *args])
    assert result.exit_code == 2, result.output
    assert message in result.output


def test_cli_an_unidentifiable_file_exits_2(tmp_path):
    path = tmp_path / "still.csv"
    save_observation(_observation(moved=0.0), path)
    result = CliRunner().invoke(app, ["identify", str(path)])
    assert result.exit_code == 2
    assert "unidentifiable" in result.output


def test_the_fit_plot_is_a_png_of_the_observed_and_fitted_cube(tmp_path):
    from types import SimpleNamespace

    from aerialpush.identify.plot import plot_fit

    observation = _observation()
    fitted = observation.cube + 1e-3
    result = SimpleNamespace(friction=0.31, friction_sigma=0.004, fitted=fitted, rms_error=1e-3)
    out = tmp_path / "fit.png"
    plot_fit(observation, result, out, truth=0.3)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, no temporary left


@pytest.mark.slow
def test_identify_recovers_a_simulated_friction_and_start_yaw(tmp_path):
    """`aerialpush identify --simulate 0.4 --noise 0.001` end to end, in its own process (the fit
    runs in float64, fixed per process). Slow: a cold kernel cache compiles the reverse-mode push
    kernels (214 s measured)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "fit.json"
    cmd = [sys.executable, "-m", "aerialpush.cli", "identify", "--simulate", "0.4"]
    cmd += ["--noise", "0.001", "--seed", "3", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=1800)
    payload = json.loads(out.read_text())
    result = payload["result"]
    assert abs(payload["friction"] - 0.4) < 0.02  # the accuracy at 1 mm
    assert abs(payload["friction"] - 0.4) < 5 * result["friction_sigma"]
    assert 0 < result["friction_sigma"] < 0.005
    assert abs(result["start_yaw"]) < 0.01  # rad: fitted towards the true 0
    assert 0.0005 < result["noise_estimate"] < 0.0015  # m: the 1 mm noise, from the residuals


@pytest.mark.slow
def test_identify_finds_the_truths_basin_at_mu_0_6(tmp_path):
    """Noise-free at mu 0.6, contact events split the loss into basins: the descents end at 0.5962
    (loss 3.5e-3 mm^2) beside the truth's basin (0); the scan after them (`scan_width`) finds it.
    In its own process, as above (float64)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "fit.json"
    cmd = [sys.executable, "-m", "aerialpush.cli", "identify", "--simulate", "0.6"]
    subprocess.run(cmd + ["--out", str(out)], check=True, capture_output=True, timeout=1800)
    assert abs(json.loads(out.read_text())["friction"] - 0.6) < 0.001  # was 0.0038 off
