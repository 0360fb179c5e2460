"""aerialpush: a caged quadrotor with an arm pushes a cube to goals on a table of unknown friction.

The package by layers, each a folder that imports only the ones before it: the ground floor here
(configs, their I/O, argument checks, atomic files, per-env random streams), `sim` (the Taichi
runtime and `Simulator`), `diff` (differentiable rollouts) and `identify` (friction from a push),
`task` (the push task and `PushEnv`), the learners `agent` (DreamerV3) and `ppo` (each sees
specs and tensors only), `runs` (configs, checkpoints and logs of a training run), `evaluation`
(policies, the rollout loop, the paper's protocol, sweeps, videos, curves), `training` and
`cluster` (Ray). The public names below are re-exported from where they live.
"""

from aerialpush.config import EnvConfig, RewardConfig, SimConfig
from aerialpush.evaluation.evaluate import EvalConfig, evaluate
from aerialpush.evaluation.policies import ScriptedPolicy
from aerialpush.evaluation.rollout import rollout
from aerialpush.sim.body_views import BodyView, BodyViews
from aerialpush.sim.simulator import BodyState, Simulator, Touch
from aerialpush.task.env import PushEnv

__all__ = [
    "BodyState",
    "BodyView",
    "BodyViews",
    "EnvConfig",
    "EvalConfig",
    "PushEnv",
    "RewardConfig",
    "ScriptedPolicy",
    "SimConfig",
    "Simulator",
    "Touch",
    "evaluate",
    "rollout",
]
__version__ = "0.1.0"
