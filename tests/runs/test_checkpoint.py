"""Checkpoints: atomic writes, a weights-only load, clear errors for files that are not ours."""

import pickle

import pytest
import torch

from aerialpush.runs.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def test_round_trip_and_no_temporary_files_left(tmp_path):
    path = tmp_path / "latest.pt"
    save_checkpoint(path, {"a": 1}, {"w": torch.arange(3.0)}, {"env_steps": 5}, extra=[1, 2])
    payload = load_checkpoint(tmp_path)  # a run directory finds latest.pt
    assert payload["config"] == {"a": 1} and payload["counters"] == {"env_steps": 5}
    assert torch.equal(payload["agent"]["w"], torch.arange(3.0)) and payload["extra"] == [1, 2]
    assert [p.name for p in tmp_path.iterdir()] == ["latest.pt"]


class Exploit:
    def __reduce__(self):
        return (print, ("arbitrary code ran",))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "not a readable checkpoint"),
        (b"definitely not a torch file", "not a readable checkpoint"),
        ("tensor", "not an aerialpush checkpoint"),
        ("pickle", "not a readable checkpoint"),
    ],
)
def test_foreign_files_give_a_clear_error(tmp_path, content, message):
    path = tmp_path / "bad.pt"
    if content == "tensor":
        torch.save(torch.zeros(2), path)
    elif content == "pickle":
        torch.save({"format": "aerialpush-checkpoint", "x": Exploit()}, path)
    else:
        path.write_bytes(content)
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope.pt")


def test_plain_pickle_is_refused(tmp_path):
    path = tmp_path / "p.pt"
    path.write_bytes(pickle.dumps(Exploit()))
    with pytest.raises(CheckpointError):
        load_checkpoint(path)
