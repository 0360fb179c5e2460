"""The layering, checked over the source of every module (its `ast`, nothing is imported).

The package's folders are its layers; each folder may import the folders named for it in
`MAY_IMPORT` (and itself), nothing above:

    kernels  <-  ground  <-  sim  <-  diff, task  <-  identify, runs  <-  evaluation
             <-  training  <-  cluster  <-  cli

The ground floor is the package's own top-level modules (configs, their I/O, argument checks,
atomic files, random streams); the learners (agent, ppo) import only themselves and torch;
the kernels import neither torch nor the package; nothing imports another module's `_private`
names. The package's `__init__` re-exports the public API and may import any folder.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

GROUND = "ground"  # the package's top-level modules
LEARNERS = ("agent", "ppo")
# folder -> the folders its modules may import, besides itself
MAY_IMPORT = {
    "kernels": set(),
    GROUND: set(),
    "agent": set(),
    "ppo": set(),
    "sim": {GROUND, "kernels"},
    "diff": {GROUND, "kernels", "sim"},
    "task": {GROUND, "kernels", "sim"},  # the task's own kernels (kernels/task_logic.py)
    "identify": {GROUND, "sim", "diff"},
    "runs": {GROUND, "agent", "ppo"},
    "export": {GROUND, "runs", "agent", "ppo"},  # a trained policy as a file for a vehicle
    "evaluation": {GROUND, "sim", "task", "runs", "agent", "ppo"},
    "training": {GROUND, "sim", "task", "runs", "agent", "ppo", "evaluation"},
    "cluster": {GROUND, "sim", "task", "runs", "agent", "ppo", "evaluation", "training"},
}
TOP = ("aerialpush", "aerialpush.cli")  # the package's __init__ and the command line: anything
KERNELS = "aerialpush.kernels"


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for the package as installed (kernels/ is aerialpush.kernels)."""
    found = {}
    for tree, package in (("aerialpush", "aerialpush"), ("kernels", KERNELS)):
        for path in sorted((ROOT / tree).rglob("*.py")):
            parts = list(path.relative_to(ROOT / tree).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([package, *parts])] = path
    found["aerialpush.cli"] = ROOT / "cli.py"
    return found


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, imported names, line) of every import statement, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, [], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                module = ".".join([*base, module]) if module else ".".join(base)
            names = []
            for alias in node.names:  # `from package import module` imports that module
                if f"{module}.{alias.name}" in MODULES:
                    out.append((f"{module}.{alias.name}", [], node.lineno))
                else:
                    names.append(alias.name)
            if names:
                out.append((module, names, node.lineno))
    return out


def _folder(module: str) -> str:
    """The layer of a module of the package: its folder below `aerialpush` (or `kernels`), or
    the ground floor for a top-level module."""
    if _is_within(module, KERNELS):
        return "kernels"
    parts = module.split(".")
    if len(parts) >= 3 or (len(parts) == 2 and parts[1] in MAY_IMPORT):
        return parts[1]
    return GROUND


def _is_within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_every_folder_has_a_rule():
    folders = {_folder(name) for name in MODULES if name not in TOP}
    assert folders <= set(MAY_IMPORT), f"give these folders a rule: {folders - set(MAY_IMPORT)}"
    assert set(MAY_IMPORT) <= folders, (
        f"rules for folders that do not exist: {set(MAY_IMPORT) - folders}"
    )


def test_the_ground_floor_is_small():
    """New modules go into a folder: the top level holds what every layer shares."""
    ground = sorted(n for n in MODULES if n not in TOP and _folder(n) == GROUND)
    assert ground == [
        "aerialpush.arguments",
        "aerialpush.atomic_io",
        "aerialpush.config",
        "aerialpush.config_io",
        "aerialpush.random_streams",
    ]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_follow_the_layers(name):
    path = MODULES[name]
    problems = []
    for module, names, line in _imports(name, path):
        where = f"{path.relative_to(ROOT)}:{line} imports {module}"
        internal = _is_within(module, "aerialpush")
        if _folder(name) == "kernels" and module.split(".")[0] == "torch":
            problems.append(f"{where}: kernels use Taichi only")
        if not internal:
            continue
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        if private and module != name:
            problems.append(f"{where}: private names {private}")
        if name in TOP:
            continue
        if module == "aerialpush":
            problems.append(f"{where}: import a name from the module that defines it")
            continue
        mine, theirs = _folder(name), _folder(module)
        if theirs != mine and theirs not in MAY_IMPORT[mine]:
            why = {
                "kernels": "kernels use Taichi only",
                "agent": "a learner sees specs and tensors only",
                "ppo": "a learner sees specs and tensors only",
            }.get(mine, f"{mine} may import {sorted(MAY_IMPORT[mine]) or 'nothing else'}")
            problems.append(f"{where}: {why}")
    assert not problems, "\n".join(problems)


def test_privileged_keys_stay_out_of_the_learners_view():
    import aerialpush as ap

    env = ap.PushEnv(ap.EnvConfig(num_envs=2, depth=False))
    obs = env.reset()
    privileged = [k for k in obs if k.startswith("priv/")]
    assert "priv/goal_xy" in privileged and "priv/object_pos" in privileged
    assert not [k for k in env.obs_space if k.startswith(("priv/", "log/"))]


def test_the_tests_mirror_the_folders():
    """A folder of tests per layer folder (the kernels and the command line included), and none
    for a folder that does not exist."""
    tests = ROOT / "tests"
    test_folders = {p.name for p in tests.iterdir() if (p / "__init__.py").is_file()}
    layers = set(MAY_IMPORT) - {GROUND} | {"cli"}
    assert test_folders == layers, (
        f"missing: {sorted(layers - test_folders)}, extra: {sorted(test_folders - layers)}"
    )
