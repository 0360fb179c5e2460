"""The built wheel: every module and asset of the tree under the one `aerialpush/` top level, and an
install of it alone (no source tree in sight) that runs `aerialpush train` and `aerialpush eval`.

The editable install imports from the tree and so hides a package missing from
`[tool.setuptools] packages` in pyproject.toml; these tests build a real wheel to catch that.
"""

import importlib.util
import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# source folder -> its folder in the wheel ([tool.setuptools.package-dir] in pyproject.toml)
TREES = {"aerialpush": "aerialpush", "kernels": "aerialpush/kernels", "assets": "aerialpush/assets"}
TIMEOUT = 300  # s per subprocess; the module takes ~1 min on 2 cores (~2 min with no Taichi cache)


def _run(args, **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT, **kwargs)
    assert result.returncode == 0, f"{args}\n{result.stdout}\n{result.stderr}"
    return result


def _copy_tree(dest: Path) -> None:
    """The tree's files (tracked and untracked, not ignored), symlinks kept, so that the build
    neither writes build/ and *.egg-info into the shared tree nor picks up a stale build/lib."""
    if (ROOT / ".git").exists() and shutil.which("git"):
        listed = _run(
            ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT
        ).stdout
        for name in filter(None, listed.split("\0")):
            src = ROOT / name
            if not os.path.lexists(src):  # deleted, not yet staged
                continue
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name, follow_symlinks=False)
    else:
        ignore = shutil.ignore_patterns(
            ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "*.pyc", "runs"
        )
        shutil.copytree(ROOT, dest, symlinks=True, ignore=ignore, dirs_exist_ok=True)


def _tree_files(tree: Path) -> dict[str, Path]:
    """Wheel path -> source file, for every file of the package folders (caches excluded)."""
    files = {}
    for src, dest in TREES.items():
        for path in (tree / src).rglob("*"):
            if "__pycache__" in path.parts or path.suffix == ".pyc" or not path.is_file():
                continue
            files[f"{dest}/{path.relative_to(tree / src).as_posix()}"] = path
    return files


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path]:
    """(the wheel, the copy of the tree it was built from), built without build isolation: an
    isolated build downloads setuptools, which needs a package index."""
    # requirements.txt pins setuptools, so CI always builds; elsewhere a missing builder skips
    missing = None
    if importlib.util.find_spec("setuptools") is None:
        missing = "setuptools is not installed: no offline wheel build"
    elif (
        importlib.util.find_spec("setuptools.command.bdist_wheel") is None
        and importlib.util.find_spec("wheel") is None
    ):
        missing = "setuptools < 70.1 needs the `wheel` package, which is not installed"
    if missing:
        if os.environ.get("CI"):
            pytest.fail(missing)
        pytest.skip(missing)
    tree = tmp_path_factory.mktemp("tree")
    _copy_tree(tree)
    out = tmp_path_factory.mktemp("wheelhouse")
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index"]
        + ["-w", str(out), "."],
        cwd=tree,
    )
    (wheel,) = out.glob("aerialpush-*.whl")
    return wheel, tree


def test_wheel_holds_every_module_and_asset_under_one_top_level(built):
    wheel, tree = built
    with zipfile.ZipFile(wheel) as z:
        names = {n for n in z.namelist() if not n.endswith("/")}
        contents = {n: z.read(n) for n in names if n.startswith("aerialpush/")}
    top = {n.split("/", 1)[0] for n in names}
    (dist_info,) = top - {"aerialpush"}
    assert top == {"aerialpush", dist_info} and dist_info.startswith("aerialpush-")
    assert dist_info.endswith(".dist-info")
    source = _tree_files(tree)
    required = {n for n, p in source.items() if p.suffix == ".py" or n.startswith(TREES["assets"])}
    assert required >= {"aerialpush/cli.py", "aerialpush/agent/__init__.py"}
    assert {"aerialpush/assets/scene.toml", "aerialpush/assets/object.obj"} <= required
    missing = sorted(required - names)
    assert not missing, f"in the tree, not in the wheel (pyproject.toml packages?): {missing}"
    unknown = sorted(set(contents) - set(source))
    assert not unknown, f"in the wheel, not in the tree: {unknown}"
    differ = sorted(n for n, data in contents.items() if data != source[n].read_bytes())
    assert not differ, f"differ from the tree: {differ}"
    assert contents["aerialpush/cli.py"] == (tree / "cli.py").read_bytes()  # the top-level CLI
    with zipfile.ZipFile(wheel) as z:
        entry_points = z.read(f"{dist_info}/entry_points.txt").decode()
    assert "aerialpush = aerialpush.cli:main" in entry_points


def test_installed_wheel_trains_and_evaluates_away_from_the_tree(built, tmp_path):
    wheel, _ = built
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    bin_dir = venv / ("Scripts" if os.name == "nt" else "bin")
    python = bin_dir / ("python.exe" if os.name == "nt" else "python")
    # the wheel alone; torch & co. come from this environment's site-packages below
    _run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps"]
        + ["--no-index", str(wheel)]
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONNOUSERSITE"] = "1"
    work = tmp_path / "work"
    work.mkdir()
    purelib = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
        cwd=work,
        env=env,
    ).stdout.strip()
    # The dependencies: this environment's site-packages as plain path lines. A folder named in a
    # .pth file goes on sys.path without its own .pth files being read, so the editable install
    # of aerialpush there (an __editable__*.pth that installs a finder onto the tree) stays off.
    deps = [d for d in site.getsitepackages() if Path(d).is_dir()]
    assert deps and all(not (Path(d) / "aerialpush").exists() for d in deps)
    Path(purelib, "_aerialpush_test_deps.pth").write_text("".join(f"{d}\n" for d in deps))

    probe = (
        "import json, sys\n"
        "from importlib import resources\n"
        "import aerialpush, aerialpush.agent, aerialpush.cli, aerialpush.kernels\n"
        "files = [m.__file__ for m in (aerialpush, aerialpush.agent, aerialpush.cli,"
        " aerialpush.kernels)]\n"
        "files.append(str(resources.files('aerialpush.assets') / 'scene.toml'))\n"
        "editable = [m for m in sys.modules if m.startswith('__editable__')]\n"
        "print(json.dumps({'files': files, 'editable': editable, 'path': sys.path}))\n"
    )
    seen = json.loads(_run([str(python), "-c", probe], cwd=work, env=env).stdout.splitlines()[-1])
    where = Path(purelib).resolve()
    for file in seen["files"]:
        assert Path(file).resolve().is_relative_to(where), (file, purelib)
    assert not seen["editable"]
    assert str(ROOT) not in {str(Path(p).resolve()) for p in seen["path"] if p}

    aerialpush = str(bin_dir / "aerialpush")
    steps = ["--steps", "128"]  # the debug preset's 64 prefill steps, then a few updates
    _run([aerialpush, "train", "--preset", "debug", "--logdir", "run", *steps], cwd=work, env=env)
    assert (work / "run" / "latest.pt").is_file()
    args = ["eval", "--checkpoint", "run", "--envs", "1", "--seconds", "2", "--friction", "0.4"]
    _run([aerialpush, *args, "--out", "eval.json"], cwd=work, env=env)
    rows = json.loads((work / "eval.json").read_text())["results"]
    assert [(r["task"], r["friction"], r["envs"]) for r in rows] == [
        ("alternating", 0.4, 1),
        ("random", 0.4, 1),
    ]
    assert all(len(r["completions"]) == 1 for r in rows)
