"""The command line through typer's CliRunner."""

import json
import math

import cv2
import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

runner = CliRunner()


def _assert_usage_error(result, message: str) -> None:
    """Bad input: exit code 2 and the message in the output."""
    assert result.exit_code == 2
    assert message in result.output


def test_eval_writes_results_of_the_documented_shape(tmp_path):
    out = tmp_path / "eval.json"
    args = ["eval", "--policy", "zero", "--friction", "0.2,0.5", "--envs", "3", "--seconds", "2"]
    result = runner.invoke(app, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "alternating" in result.output and "random" in result.output
    payload = json.loads(out.read_text())
    assert set(payload) == {"results", "config"}
    rows = payload["results"]
    assert [(r["task"], r["friction"]) for r in rows] == [
        ("alternating", 0.2),
        ("alternating", 0.5),
        ("random", 0.2),
        ("random", 0.5),
    ]
    for row in rows:
        assert set(row) == {
            "task",
            "friction",
            "envs",
            "completions_mean",
            "completions_std",
            "return_mean",
            "return_std",
            "completions",
            "returns",
        }
        assert row["envs"] == 3 and len(row["completions"]) == len(row["returns"]) == 3
        assert all(isinstance(c, int) for c in row["completions"])
        assert row["completions_mean"] == pytest.approx(sum(row["completions"]) / 3)
        assert row["return_mean"] == pytest.approx(sum(row["returns"]) / 3)
        assert all(math.isfinite(r) and r != 0.0 for r in row["returns"])
    assert payload["config"]["seed"] == 12345 and payload["config"]["policy"] == "zero"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


def test_eval_under_a_randomization_profile_gives_each_env_its_own_episode(tmp_path):
    """The alternating task starts every env alike: without randomisation the envs of one
    friction play one episode; `--randomize perturbed-start` gives each its own start."""
    returns = {}
    for profile in ("none", "perturbed-start"):
        out = tmp_path / f"{profile}.json"
        args = ["eval", "--task", "alternating", "--friction", "0.4", "--envs", "3"]
        args += ["--seconds", "3", "--randomize", profile, "--out", str(out)]
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
        payload = json.loads(out.read_text())
        returns[profile] = payload["results"][0]["returns"]
        recorded = payload["config"]["randomization"]
        assert (recorded["object_start_xy"] > 0) == (profile == "perturbed-start")
    assert len(set(returns["none"])) == 1
    assert len(set(returns["perturbed-start"])) == 3


def test_eval_scripted_completes_goals(tmp_path):
    out = tmp_path / "eval.json"
    args = ["eval", "--task", "alternating", "--friction", "0.2", "--envs", "2", "--seconds", "20"]
    result = runner.invoke(app, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["results"][0]["completions_mean"] >= 1


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "magic"], "unknown policy 'magic'"),
        (["--task", "circle"], "unknown task 'circle'"),
        (["--friction", "0.2,abc"], "friction 'abc' is not a number"),
        (["--friction", "2.5"], "outside [0, 2]"),
        (["--envs", "0"], "envs must be >= 1"),
        (["--seconds", "0"], "seconds must be at least one step"),
        (["--out", "/nonexistent-dir/x.json"], "does not exist"),
        (["--policy", "scripted", "--sample"], "--sample applies to a trained agent"),
        (["--randomize", "bogus"], "unknown randomization profile 'bogus'"),
    ],
)
def test_eval_rejects_bad_input_in_one_line(args, message):
    result = runner.invoke(app, ["eval", *args])
    _assert_usage_error(result, message)
    assert "Traceback" not in result.output
    assert len([line for line in result.output.splitlines() if line.startswith("error:")]) == 1


def test_sweep_writes_csv_json_and_png(tmp_path):
    out = tmp_path / "sweep"
    args = ["sweep", "--friction", "0.2:0.4:0.2", "--policy", "zero", "--policy", "random"]
    result = runner.invoke(app, [*args, "--envs", "2", "--seconds", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0] == (
        "policy,task,friction,envs,completions_mean,completions_std,return_mean,return_std"
    )
    assert len(lines) == 1 + 2 * 2 * 2  # policies x tasks x frictions
    cells = json.loads((out / "sweep.json").read_text())["results"]
    assert {(c["policy"], c["task"], c["friction"]) for c in cells} == {
        (p, t, f) for p in ("zero", "random") for t in ("alternating", "random") for f in (0.2, 0.4)
    }
    image = cv2.imread(str(out / "sweep.png"))
    assert image is not None and image.shape[1] > image.shape[0] > 200  # two panels side by side


@pytest.mark.parametrize(
    "spec, message",
    [
        ("0.6:0.2:0.1", "reversed"),
        ("0.2:0.6:0", "positive step"),
        ("0.2:x:0.1", "not a number"),
        ("0.2:0.6", "lo:hi:step"),
        ("0.2:2.6:1.2", "outside [0, 2]"),
    ],
)
def test_sweep_rejects_bad_ranges(spec, message, tmp_path):
    result = runner.invoke(app, ["sweep", "--friction", spec, "--out", str(tmp_path / "s")])
    _assert_usage_error(result, message)
    assert not (tmp_path / "s").exists()  # nothing half-written


def test_friction_range_is_inclusive():
    from aerialpush.evaluation.sweep import parse_friction_spec

    assert parse_friction_spec("0.2:0.6:0.1") == (0.2, 0.3, 0.4, 0.5, 0.6)
    assert parse_friction_spec("0.3") == (0.3,)


def _result_file(path, rows, policy=None):
    config = {"seconds": 100.0} | ({"policy": policy} if policy else {})
    path.write_text(json.dumps({"results": rows, "config": config}))
    return path


def _row(task, mu, mean, **extra):
    return {"task": task, "friction": mu, "completions_mean": mean, "completions_std": 0.5} | extra


def test_figure_draws_saved_evaluations_and_sweeps_as_named_series(tmp_path):
    from aerialpush.evaluation.sweep import result_cells

    rows = [_row(t, mu, 1.0 + mu) for t in ("alternating", "random") for mu in (0.2, 0.4)]
    seed0 = _result_file(tmp_path / "s0.json", rows, policy="runs/a")
    seed1 = _result_file(tmp_path / "s1.json", rows, policy="runs/b")
    sweep_rows = [r | {"policy": p} for r in rows for p in ("scripted", "random")]
    sweep = _result_file(tmp_path / "sweep.json", sweep_rows)
    out = tmp_path / "figure.png"
    args = ["figure", f"{seed0}=DreamerV3 seed 0", str(seed1), str(sweep), "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "16 cells" in result.output  # 4 + 4 + 2 policies x 4
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] > image.shape[0] > 200  # two panels
    names = {c["policy"] for c in result_cells(seed0, "DreamerV3 seed 0")[0]}
    assert names == {"DreamerV3 seed 0"}
    assert {c["policy"] for c in result_cells(seed1)[0]} == {"runs/b"}
    assert {c["policy"] for c in result_cells(sweep)[0]} == {"scripted", "random"}
    assert {c["policy"] for c in result_cells(sweep, "day 2")[0]} == {
        "day 2: scripted",
        "day 2: random",
    }


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "no such file"),
        ("{not json", "not a readable JSON"),
        ('{"results": []}', "no 'results' rows"),
        ('{"results": [{"task": "random", "friction": 0.2}]}', "lacks completions_mean"),
        (
            '{"results": [{"task": "random", "friction": 0.2, "completions_mean": NaN, '
            '"completions_std": 0}]}',
            "non-finite",
        ),
    ],
)
def test_figure_rejects_bad_files_in_one_line(tmp_path, content, message):
    path = tmp_path / "result.json"
    if content is not None:
        path.write_text(content)
    result = runner.invoke(app, ["figure", str(path), "--out", str(tmp_path / "f.png")])
    _assert_usage_error(result, message)
    assert not (tmp_path / "f.png").exists()


def test_figure_rejects_episodes_of_different_lengths(tmp_path):
    a = _result_file(tmp_path / "a.json", [_row("random", 0.2, 1.0)])
    b = tmp_path / "b.json"
    b.write_text(json.dumps({"results": [_row("random", 0.2, 1.0)], "config": {"seconds": 30}}))
    result = runner.invoke(app, ["figure", str(a), str(b), "--out", str(tmp_path / "f.png")])
    _assert_usage_error(result, "differ in length")


def test_render_writes_a_video_that_reads_back(tmp_path):
    out = tmp_path / "episode.mp4"
    result = runner.invoke(
        app, ["render", "--seconds", "1.5", "--friction", "0.3", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    video = cv2.VideoCapture(str(out))
    assert (
        video.get(cv2.CAP_PROP_FRAME_WIDTH) == 640 and video.get(cv2.CAP_PROP_FRAME_HEIGHT) == 360
    )
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    frames = []
    while True:
        ok, frame = video.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 15  # 10 frames per simulated second
    last = frames[-1]
    assert last.std() > 10  # a shaded scene, not a blank frame
    assert (last[8:136, -136:-8] != last[8:136, -136:-8].mean()).any()  # depth inset present
    assert not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "magic"], "unknown policy"),
        (["--task", "circle"], "unknown task"),
        (["--friction", "3"], "outside [0, 2]"),
        (["--width", "320"], "at least 640x360"),
        (["--out", "/nonexistent-dir/e.mp4"], "does not exist"),
        (["--out", "episode.avi"], "must be an .mp4"),
        (["--camera", "orbit"], "camera must be one of fixed, follow"),
        (["--randomize", "bogus"], "unknown randomization profile"),
    ],
)
def test_render_rejects_bad_input(args, message):
    _assert_usage_error(runner.invoke(app, ["render", *args]), message)


def test_follow_camera_keeps_vehicle_and_cube_in_view():
    import numpy as np

    from aerialpush.evaluation.video import FollowCamera, Projector, ViewConfig, look_at_pose

    view = ViewConfig(camera="follow", follow_smoothing=1.0)
    camera = FollowCamera(view)
    cube = np.array([-0.25, 0.0, 0.8])
    for vehicle in ([3.0, 2.5, 2.8], [-4.0, 0.5, 1.0], [0.0, -3.0, 0.2]):
        vehicle = np.array(vehicle)
        project = Projector(camera.pose(vehicle, cube), view.width, view.height, view.hfov_deg)
        pixels = project(np.stack([vehicle, cube]))
        assert len(pixels) == 2  # both in front of the camera
        assert ((pixels >= 0) & (pixels < [view.width, view.height])).all(), pixels
    assert ViewConfig().camera == "follow"  # the default
    fixed = ViewConfig(camera="fixed")
    project = Projector(
        look_at_pose(fixed.camera_position, fixed.look_at),
        fixed.width,
        fixed.height,
        fixed.hfov_deg,
    )
    far = project(np.array([[3.0, 2.5, 2.8]]))  # the fixed camera loses a vehicle flown off
    assert len(far) == 0 or not ((far >= 0) & (far < [fixed.width, fixed.height])).all()


def test_table_places_each_evaluation_by_row_and_column(tmp_path):
    """Two policies x two envs from four eval files: each cell is the mean over the file's
    frictions, per task; a file without a row and column label is one clear error."""
    files = {}
    for policy in ("zero", "scripted"):
        for profile in ("none", "heavy-cube"):
            out = tmp_path / f"{policy}_{profile}.json"
            args = ["eval", "--policy", policy, "--task", "alternating", "--friction", "0.2,0.4"]
            args += ["--envs", "2", "--seconds", "12", "--randomize", profile, "--out", str(out)]
            assert runner.invoke(app, args).exit_code == 0
            files[(policy, profile)] = out
    entries = [f"{path}={policy}|{profile}" for (policy, profile), path in files.items()]
    stem = tmp_path / "robust"
    result = runner.invoke(app, ["table", *entries, "--out", str(stem)])
    assert result.exit_code == 0, result.output
    lines = stem.with_suffix(".md").read_text().splitlines()
    assert lines[0] == "| policy | task | none | heavy-cube |"
    for (policy, profile), path in files.items():
        saved = json.loads(path.read_text())["results"]
        assert [r["friction"] for r in saved] == [0.2, 0.4]
        mean = sum(r["completions_mean"] for r in saved) / 2
        spread = sum(r["completions_std"] for r in saved) / 2
        line = next(line for line in lines if line.startswith(f"| {policy} | alternating"))
        value = line.split(" | ")[2 + ("none", "heavy-cube").index(profile)].strip(" |")
        assert value == f"{mean:.2f} (+- {spread:.2f})", (policy, profile)
    assert stem.with_suffix(".png").stat().st_size > 0
    assert len(stem.with_suffix(".csv").read_text().splitlines()) == 1 + 4
    bad = runner.invoke(app, ["table", str(files[("zero", "none")]), "--out", str(stem)])
    _assert_usage_error(bad, "PATH=ROW|COLUMN")
