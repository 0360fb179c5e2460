"""Reading assets/: values the simulator cannot honour are rejected, not silently ignored."""

import shutil

import pytest

from aerialpush.config import SimConfig
from aerialpush.sim.assets import assets_dir, load_assets, world_params


def _copy_with(tmp_path, old: str, new: str):
    target = tmp_path / "assets"
    shutil.copytree(assets_dir(), target)
    scene = target / "scene.toml"
    text = scene.read_text()
    assert old in text
    scene.write_text(text.replace(old, new))
    return target


def test_shipped_assets_load():
    params = world_params(load_assets(), SimConfig())
    assert params.object_mass == 0.5
    assert params.object_half == (0.05, 0.05, 0.05)
    assert params.solver.substep == SimConfig().substep


def test_nonzero_restitution_is_rejected(tmp_path):
    directory = _copy_with(tmp_path, "restitution = 0.0", "restitution = 0.5")
    with pytest.raises(ValueError, match="restitution must be 0"):
        load_assets(directory)


def test_mesh_that_does_not_match_the_edge_is_rejected(tmp_path):
    directory = _copy_with(tmp_path, "edge = 0.1 ", "edge = 0.2 ")
    with pytest.raises(ValueError, match="do not match edge"):
        load_assets(directory)
