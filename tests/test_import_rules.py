"""The layering, checked over the source of every module (its `ast`, nothing is imported):

    kernels  <-  simulator layer  <-  task / env  <-  training / evaluation  <-  cli

A module may import its own layer and the layers below it; the agent (and any other learner
beside it) imports only itself and torch; only the simulator layer imports the kernels; the
kernels import neither torch nor the package; nothing imports another module's `_private` names.
Modules that do not exist yet have their layer named here, so new work lands in the right place.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# layer rank of each module of the package (by dotted name below `aerialpush`)
LAYERS = {
    "kernels": 0,
    "base": 1,  # configs and small helpers every layer may use
    "simulator": 2,  # the only layer that imports the kernels (differentiable rollouts belong here)
    "task": 3,  # task, env, privileged baselines
    "run": 4,  # training, evaluation, rendering, sweeps (cluster execution belongs here)
    "cli": 5,
}
MODULE_LAYER = {
    "aerialpush": "run",  # the package's __init__ re-exports the public API
    "aerialpush.config": "base",
    "aerialpush.config_io": "base",
    "aerialpush.arguments": "base",
    "aerialpush.atomic_io": "base",
    "aerialpush.random_streams": "base",
    "aerialpush.runtime": "simulator",
    "aerialpush.assets_io": "simulator",
    "aerialpush.body_views": "simulator",
    "aerialpush.simulator": "simulator",
    "aerialpush.task_kernels": "simulator",  # launches the task kernels for the env
    "aerialpush.diff": "simulator",
    "aerialpush.diff.cube": "simulator",
    "aerialpush.diff.vehicle": "simulator",
    "aerialpush.diff.push": "simulator",
    "aerialpush.diff.segments": "simulator",
    "aerialpush.diff.field_version": "simulator",
    "aerialpush.task": "task",
    "aerialpush.env": "task",
    "aerialpush.gym_vector": "task",
    "aerialpush.scripted": "task",
    "aerialpush.policies": "run",
    "aerialpush.rollout": "run",
    "aerialpush.evaluate": "run",
    "aerialpush.snapshot_selection": "run",
    "aerialpush.sweep": "run",
    "aerialpush.video": "run",
    "aerialpush.trainer": "run",
    "aerialpush.ppo_trainer": "run",
    "aerialpush.training_run": "run",
    "aerialpush.schedule": "run",
    "aerialpush.train": "run",
    "aerialpush.train_config": "run",
    "aerialpush.checkpoint": "run",
    "aerialpush.ray_cluster": "run",
    "aerialpush.ray_sweep": "run",
    "aerialpush.ray_train": "run",
    "aerialpush.seed_runs": "run",
    "aerialpush.run_log": "run",
    "aerialpush.learning_curve": "run",
    "aerialpush.identify": "run",  # friction identification: an application of aerialpush.diff
    "aerialpush.identify.fit": "run",
    "aerialpush.identify.observation": "run",
    "aerialpush.identify.plot": "run",
    "aerialpush.identify.profile": "run",
    "aerialpush.cluster": "run",
    "aerialpush.cli": "cli",
}
# packages of learners: self-contained, they see observation/action specs and tensors only
LEARNERS = ("aerialpush.agent", "aerialpush.ppo")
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


def _layer(module: str) -> str | None:
    """The layer of a module of the package; None for a learner (any layer above base may use one)."""
    if _is_within(module, KERNELS):
        return "kernels"
    if any(_is_within(module, learner) for learner in LEARNERS):
        return None
    while module:
        if module in MODULE_LAYER:
            return MODULE_LAYER[module]
        module = module.rpartition(".")[0]
    return None


def _is_within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_every_module_has_a_layer():
    unplaced = [
        name
        for name in MODULES
        if not _is_within(name, KERNELS)
        and not any(_is_within(name, learner) for learner in LEARNERS)
        and name not in MODULE_LAYER
    ]
    assert not unplaced, f"give these modules a layer in MODULE_LAYER: {unplaced}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_follow_the_layers(name):
    path = MODULES[name]
    problems = []
    for module, names, line in _imports(name, path):
        where = f"{path.relative_to(ROOT)}:{line} imports {module}"
        internal = _is_within(module, "aerialpush")
        if _is_within(name, KERNELS):
            if module.split(".")[0] == "torch" or (internal and not _is_within(module, KERNELS)):
                problems.append(f"{where}: kernels use Taichi only")
            continue
        learner = next((p for p in LEARNERS if _is_within(name, p)), None)
        if learner is not None:
            if internal and not _is_within(module, learner):
                problems.append(f"{where}: a learner sees specs and tensors only")
            continue
        if not internal:
            continue
        if _is_within(module, KERNELS) and MODULE_LAYER[name] != "simulator":
            problems.append(f"{where}: only the simulator layer imports the kernels")
        target = _layer(module)
        if target is not None and LAYERS[target] > LAYERS[MODULE_LAYER[name]]:
            problems.append(f"{where}: layer {MODULE_LAYER[name]} may not import layer {target}")
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        if private and module != name:
            problems.append(f"{where}: private names {private}")
    assert not problems, "\n".join(problems)


def test_privileged_keys_stay_out_of_the_learners_view():
    import aerialpush as ap

    env = ap.PushEnv(ap.EnvConfig(num_envs=2, depth=False))
    obs = env.reset()
    privileged = [k for k in obs if k.startswith("priv/")]
    assert "priv/goal_xy" in privileged and "priv/object_pos" in privileged
    assert not [k for k in env.obs_space if k.startswith(("priv/", "log/"))]
