"""The command line through typer's CliRunner."""

import json

import cv2
import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

runner = CliRunner()


def test_demo_runs_and_writes_a_video(tmp_path):
    out = tmp_path / "depth.mp4"
    result = runner.invoke(app, ["demo", "--envs", "2", "--seconds", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "friction" in result.output
    video = cv2.VideoCapture(str(out))
    frames = 0
    while video.read()[0]:
        frames += 1
    assert frames == 10  # 1 s at 10 frames per simulated second
    assert video.get(cv2.CAP_PROP_FRAME_WIDTH) == 128  # two 64 px depth images side by side


def _text(output: str) -> str:
    """The output without rich's box drawing and line wrapping."""
    return " ".join(output.replace("│", " ").split())


def test_demo_rejects_bad_input(tmp_path):
    result = runner.invoke(app, ["demo", "--envs", "0"])
    assert result.exit_code == 2 and "envs must be >= 1" in _text(result.output)
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "missing" / "x.mp4")])
    assert result.exit_code == 2 and "does not exist" in _text(result.output)
    assert "Traceback" not in result.output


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
            "completions",
        }
        assert row["envs"] == 3 and len(row["completions"]) == 3
        assert all(isinstance(c, int) for c in row["completions"])
        assert row["completions_mean"] == pytest.approx(sum(row["completions"]) / 3)
    assert payload["config"]["seed"] == 12345 and payload["config"]["policy"] == "zero"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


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
    ],
)
def test_eval_rejects_bad_input_in_one_line(args, message):
    result = runner.invoke(app, ["eval", *args])
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output
    assert len([line for line in result.output.splitlines() if line.startswith("error:")]) == 1
