"""aerialpush: a caged quadrotor with an arm pushes a cube to goals on a table of unknown friction.

Batched Taichi physics (`Simulator`), the push task (`PushEnv`) and a DreamerV3 agent.
"""

from aerialpush.config import EnvConfig, RewardConfig, SimConfig
from aerialpush.env import PushEnv
from aerialpush.simulator import BodyState, Simulator

__all__ = ["PushEnv", "BodyState", "EnvConfig", "RewardConfig", "SimConfig", "Simulator"]
__version__ = "0.1.0"
