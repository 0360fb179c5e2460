"""The command line through typer's CliRunner."""

import cv2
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
    assert result.exit_code != 0 and "envs must be >= 1" in _text(result.output)
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "missing" / "x.mp4")])
    assert result.exit_code != 0 and "does not exist" in _text(result.output)
    assert "Traceback" not in result.output
